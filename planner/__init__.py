"""The planner: walk description -> gait references -> the paper's DAE, solved -> a Plan."""

from planner.api import METHODS, make_dae, plan_walk
from planner.gait import GaitReference, Phase, Trajectory
from planner.plan import Plan
from planner.walk import WalkDescription

__all__ = ["GaitReference", "METHODS", "Phase", "Plan", "Trajectory", "WalkDescription", "make_dae", "plan_walk"]
