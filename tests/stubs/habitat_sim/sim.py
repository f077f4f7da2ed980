"""Stand-in for habitat_sim.sim."""


class SimulatorBackend:
    pass
