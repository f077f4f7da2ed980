"""Stand-in for habitat_sim.geo."""


class Ray:
    pass


def get_transformed_bb(*args, **kwargs):
    raise NotImplementedError("habitat_sim stand-in: no geometry")


UP = (0.0, 1.0, 0.0)
FRONT = (0.0, 0.0, -1.0)
