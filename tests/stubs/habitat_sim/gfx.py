"""Stand-in for habitat_sim.gfx."""


class DebugLineRender:
    pass
