"""Stand-in for habitat_sim.agent.agent."""


class AgentConfiguration:
    pass


class AgentState:
    pass


class SixDOFPose:
    pass
