"""Stand-in for habitat_sim.utils.profiling_utils: profiling hooks as no-ops."""


def configure(*args, **kwargs) -> None:
    return None


def on_start_step() -> None:
    return None


def range_push(name: str) -> None:
    return None


def range_pop() -> None:
    return None
