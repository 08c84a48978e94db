"""The planner: walk description -> gait references -> the paper's DAE, solved -> a Plan."""

from walkgen.planner.api import METHODS, make_dae, plan_walk
from walkgen.planner.gait import GaitReference, Phase, Trajectory
from walkgen.planner.plan import Plan
from walkgen.planner.terrain import Box
from walkgen.planner.walk import Footstep, WalkDescription

__all__ = ["Box", "Footstep", "GaitReference", "METHODS", "Phase", "Plan", "Trajectory", "WalkDescription", "make_dae",
           "plan_walk"]
