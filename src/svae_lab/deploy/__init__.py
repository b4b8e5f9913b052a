"""On the robot: held decisions (`decision`) from a detector's per-step classes."""

from svae_lab.deploy.decision import DecisionSettings, DecisionState, decide

__all__ = ["DecisionSettings", "DecisionState", "decide"]
