"""Stand-in for habitat_sim.utils.common: the functions habitat-lab imports by name (none is called here)."""


def _absent(*args, **kwargs):
    raise NotImplementedError("habitat_sim stand-in: not available in the tests")


orthonormalize_rotation_shear = _absent
quat_from_magnum = _absent
random_quaternion = _absent
