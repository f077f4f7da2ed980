"""Stand-in for habitat_sim.nav."""


class PathFinder:
    pass


class NavMeshSettings:
    pass


class ShortestPath:
    pass


class MultiGoalShortestPath(ShortestPath):
    pass


class GreedyGeodesicFollower:
    pass
