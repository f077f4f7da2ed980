"""Stand-in for habitat_sim.errors."""


class GreedyFollowerError(Exception):
    pass
