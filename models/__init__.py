"""Robot models: one description per robot, from which every simulator's model is built."""

from models.description import Link, PlanarBiped
from models.paper_biped import PAPER_BIPED
from models.registry import DEFAULT_ROBOT, ROBOTS, load_robot
from models.robot import Robot, planar_robot

__all__ = ["DEFAULT_ROBOT", "Link", "PAPER_BIPED", "PlanarBiped", "ROBOTS", "Robot", "load_robot", "planar_robot"]
