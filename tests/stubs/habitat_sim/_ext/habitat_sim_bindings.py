"""Stand-in for the compiled bindings: the classes habitat-lab annotates with."""
from ..simulator import Configuration

__all__ = ["Configuration"]
