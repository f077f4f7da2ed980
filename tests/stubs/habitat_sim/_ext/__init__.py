"""Stand-in for habitat_sim._ext (the compiled bindings)."""
from . import habitat_sim_bindings

__all__ = ["habitat_sim_bindings"]
