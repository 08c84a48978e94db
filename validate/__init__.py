"""Validation of a plan in MuJoCo (issue 3): the paper's ADAMS check, with foot contact.

The planned joint trajectories are replayed on a MuJoCo model of the same robot
(:mod:`models.mjcf`) by joint PD tracking plus the feed-forward torques of the planned motion
(:mod:`validate.reference`); the replay (:mod:`validate.replay`) says whether the robot walked
or fell, and how closely it followed the plan (:mod:`validate.metrics`).
"""

from models.mjcf import ContactParams
from validate.api import validate_plan_file, validate_plan_table
from validate.options import DEFAULT_ARMATURE, DEFAULT_KD, DEFAULT_KP, DEFAULT_SETTLE, ReplayOptions
from validate.replay import FALL_REASONS, FallEvent, SimTrace
from validate.result import SIM_COLUMNS, ValidationResult, print_validation_table

__all__ = ["ContactParams", "DEFAULT_ARMATURE", "DEFAULT_KD", "DEFAULT_KP", "DEFAULT_SETTLE", "FALL_REASONS",
           "FallEvent", "ReplayOptions", "SIM_COLUMNS", "SimTrace", "ValidationResult", "print_validation_table",
           "validate_plan_file", "validate_plan_table"]
