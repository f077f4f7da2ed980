"""Stand-in for habitat_sim.utils.viz_utils (videos are not made in the tests)."""


def _absent(*args, **kwargs):
    raise NotImplementedError("habitat_sim stand-in: not available in the tests")


make_video = _absent
observation_to_image = _absent
