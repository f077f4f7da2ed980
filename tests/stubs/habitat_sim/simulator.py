"""Stand-in for habitat_sim.simulator: the class habitat-lab's HabitatSim subclasses."""


class Configuration:
    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class Simulator:
    def __init__(self, *args, **kwargs) -> None:
        raise RuntimeError("habitat_sim stand-in: there is no simulator in the tests")


class Agent:
    pass


class Sensor:
    pass
