"""Stand-in for habitat_sim.metadata."""


class MetadataMediator:
    pass
