"""Stand-in for habitat_sim.scene."""


class SemanticRegion:
    pass


class SemanticObject:
    pass


class SemanticScene:
    pass
