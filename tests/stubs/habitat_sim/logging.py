"""Stand-in for habitat_sim.logging: a standard logger."""
import logging as _logging

logger = _logging.getLogger("habitat_sim")
