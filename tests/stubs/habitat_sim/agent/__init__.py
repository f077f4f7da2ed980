"""Stand-in for habitat_sim.agent."""
from .agent import AgentConfiguration, AgentState, SixDOFPose

__all__ = ["AgentConfiguration", "AgentState", "SixDOFPose"]
