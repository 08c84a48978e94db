"""Validation of a plan in MuJoCo: the paper's ADAMS check, with foot contact.

The planned joint trajectories are replayed on a MuJoCo model of the same robot (the planar
every robot from its URDF, :mod:`walkgen.models.urdf_mujoco`),
the robot the plan's ``plan.json`` names or the one given, by joint PD tracking plus the
feed-forward torques of the planned motion
(:mod:`walkgen.validation.reference`); the replay (:mod:`walkgen.validation.replay`) says whether the robot walked
or fell, and how closely it followed the plan (:mod:`walkgen.validation.metrics`). What differs between
the robots is in :mod:`walkgen.validation.robots`.
"""

from walkgen.models.urdf_mujoco import ContactParams
from walkgen.validation.api import validate_plan_file, validate_plan_table
from walkgen.validation.options import DEFAULT_SETTLE, ReplayOptions
from walkgen.validation.replay import FALL_REASONS, FallEvent, SimTrace
from walkgen.validation.result import SIM_COLUMNS, ValidationResult, print_validation_table, sim_columns
from walkgen.validation.robots import ReplayRobot, replay_robot, replay_robot_for

__all__ = ["ContactParams", "DEFAULT_SETTLE", "FALL_REASONS",
           "FallEvent", "ReplayOptions", "ReplayRobot", "SIM_COLUMNS", "SimTrace", "ValidationResult",
           "print_validation_table", "replay_robot", "replay_robot_for", "sim_columns", "validate_plan_file",
           "validate_plan_table"]
