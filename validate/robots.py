r"""The robot-specific parts of the replay, behind one small interface (:class:`ReplayRobot`).

The replay loop (:mod:`walkgen.validation.replay`), the reference (:mod:`walkgen.validation.reference`) and the
figures of merit (:mod:`walkgen.validation.metrics`) are written once; what differs between robots is here:

* which MuJoCo model to build (:meth:`ReplayRobot.load_model`);
* how the plan's coordinates (Pinocchio's q, v, a) map to MuJoCo's qpos, qvel, qacc and back;
* which joints are actuated (every joint except the root) and their default PD gains;
* the foot geoms, sole sites and floor;
* what the root rows of the contact-free inverse dynamics mean: the total ground force the
  motion needs and its free moment about the vertical (:meth:`ReplayRobot.ground_reaction`),
  and how what is left of them is reported (:meth:`ReplayRobot.root_residual`);
* the base's pose for the fall checks and the tracking figures (:meth:`ReplayRobot.base_errors`).

One class for every robot: the MuJoCo model is built from the robot's URDF
(:mod:`walkgen.models.urdf_mujoco`), and what depends on the kind of root (free flyer or planar
x-z-pitch: the coordinates, the meaning of the root rows, the base's pose) is asked of the
robot's :class:`~walkgen.models.root.Root`. Everything else comes from the
:class:`~walkgen.models.robot.Robot`: its gains per joint group, armature and contact parameters
(``robot.replay``, :class:`walkgen.models.robot_file.ReplaySettings`, the robot file's
``[replay]`` table). :func:`replay_robot_for` takes the robot a plan names (its ``plan.json``) or
the one given; nothing is inferred from a plan's columns.
"""

from __future__ import annotations

import copy
from collections import OrderedDict

import numpy as np

from walkgen.errors import PlanFileError
from walkgen.models.registry import load_robot, robot_of_plan
from walkgen.models.robot import Robot
from walkgen.models.root import JointMapping
from walkgen.models.terrain import add_terrain, tread_boxes
from walkgen.models.urdf_mujoco import FLOOR_GEOM, build_spec, compile_spec, foot_geoms, sole_sites
from walkgen.planner.plan import PlanTable

SIDE_ORDER = ("left", "right")

#: How many compiled MuJoCo models :meth:`ReplayRobot.load_model` keeps (the most recently used):
#: compiling costs Talos and the G1 about 60 ms a replay (a URDF import and mesh processing), a
#: copy of the compiled model 3-20 ms, and a sweep or a test session replays the same robot on
#: the same terrain many times. Memory: a model holds its meshes (the G1's 34 MB, Talos's 6 MB).
COMPILED_MODELS = 8
_COMPILED: OrderedDict = OrderedDict()


def _model_key(robot: Robot, contact, timestep: float, armature: float, terrain, effort_limits) -> tuple:
    """What a compiled model of :meth:`ReplayRobot.load_model` depends on. The robot by identity:
    robots are frozen, and the registry gives one object per robot file (and file hash)."""
    boxes = tuple(repr(box.to_dict()) for box in tread_boxes(terrain))  # what add_terrain builds
    limits = None if effort_limits is None else tuple(sorted((j, float(e)) for j, e in effort_limits.items()))
    return id(robot), contact, float(timestep), float(armature), boxes, limits


class ReplayRobot:
    """What the replay needs to know about one robot: its MuJoCo model (from its URDF), the
    actuated joints, and, from its root (``robot.root``), the map between plan and MuJoCo
    coordinates and the meaning of the root rows."""

    effort_limits: np.ndarray | None = None  #: [N m] per actuated joint, if the model has any

    def __init__(self, robot):
        self.robot = robot  #: the planner's :class:`~walkgen.models.robot.Robot` (Pinocchio model)
        self.root = robot.root  #: :class:`~walkgen.models.root.Root` (free flyer or planar)
        self.name = robot.name  #: registry name
        self.leg_joints = tuple(robot.planned_joints)  #: the planned joints
        self.coordinate_names = robot.coordinate_names  #: plan q columns, in the Pinocchio model's q order
        #: names of the actuated joints (= their MuJoCo actuators): every joint but the root's, in plan order
        self.actuated = tuple(robot.model.names[1 + self.root.n_joints:])
        self.q_index = np.arange(self.root.nq, self.root.nq + len(self.actuated))  #: plan q column of each
        self.v_index = np.arange(self.root.nv, self.root.nv + len(self.actuated))  #: plan v column of each
        self.zmp_columns = self.root.zmp_columns  #: the plan's ZMP columns (the planner's multibody ZMP)
        self.n_root = self.root.nv  #: number of root dofs in MuJoCo (they come first)
        self.base_z_qpos = self.root.base_z_q  #: MuJoCo qpos address of the base height
        self.base_z_dof = self.root.base_z_v  #: MuJoCo dof address of the vertical translation of the base
        self.floor_geom, self.foot_geoms, self.sole_sites = FLOOR_GEOM, foot_geoms(), sole_sites()
        self.effort_limits = robot.replay.effort_limits(robot.model, self.actuated)
        #: label -> joint names, for the printed peak-torque line
        self.torque_groups = robot.replay.torque_groups(self.actuated)
        self._mapping = None

    @property
    def planar(self) -> bool:
        return self.root.planar

    @property
    def model(self):
        return self.robot.model

    def load_model(self, contact, timestep: float, armature: float, terrain=(), effort_limits: dict | None = None):
        """The compiled ``mujoco.MjModel``, with the tread boxes ``terrain`` (:mod:`walkgen.models.terrain`);
        the actuators of ``effort_limits`` (joint -> [N m], :meth:`saturation`) saturate there."""
        key = _model_key(self.robot, contact, timestep, armature, terrain, effort_limits)
        cached = _COMPILED.get(key)
        if cached is None:
            spec = build_spec(self.robot, contact, timestep=timestep, armature=armature, effort_limits=effort_limits)
            add_terrain(spec, terrain, contact)
            cached = _COMPILED[key] = (self.robot, compile_spec(self.robot, spec))  # the robot held: its id stays
            while len(_COMPILED) > COMPILED_MODELS:
                _COMPILED.popitem(last=False)
        else:
            _COMPILED.move_to_end(key)
        return self.attach(copy.copy(cached[1]))  # a copy: the caller's perturbations change only theirs

    def attach(self, m):
        """Map plan coordinates to those of ``m``, a MuJoCo model of this robot (:meth:`load_model`
        does; a model built elsewhere is attached before use); returns ``m``."""
        self._mapping = JointMapping.between(self.model, m, self.root)
        self._base_body = m.joint(self.root.mujoco_joints[-1]).bodyid[0]  # the root's body
        return m

    @property
    def mapping(self) -> JointMapping:
        if self._mapping is None:
            raise RuntimeError("ReplayRobot.load_model has not been called")  # a programming error
        return self._mapping

    def saturation(self) -> dict:
        """joint -> effort limit [N m] of every actuated joint with a finite limit: where the
        default replay saturates its actuators."""
        if self.effort_limits is None:
            return {}
        return {j: float(e) for j, e in zip(self.actuated, self.effort_limits) if np.isfinite(e) and e > 0}

    def actuator_ids(self, m) -> np.ndarray:
        return np.array([m.actuator(n).id for n in self.actuated])

    def actuated_dofs(self, m) -> np.ndarray:
        return np.array([m.joint(n).dofadr[0] for n in self.actuated])

    def default_gains(self, m) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) per actuated joint [N m/rad, N m s/rad]: the robot's gain groups."""
        return self.robot.replay.gains(self.model, self.actuated)

    def gains(self, m, kp: float | None = None, kd: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) per actuated joint: the defaults, or the numbers given at every joint."""
        dkp, dkd = self.default_gains(m)
        n = len(self.actuated)
        return (dkp if kp is None else np.full(n, float(kp)), dkd if kd is None else np.full(n, float(kd)))

    # ------------------------------------------------------------------ coordinates
    def plan_q(self, table: PlanTable) -> np.ndarray:
        """(T, nq) configurations from the plan's columns, in the model's q order (quaternions
        normalised: the file has 15 digits)."""
        q = np.column_stack([np.asarray(table.columns[n], dtype=float) for n in self.coordinate_names])
        return self.root.normalized(q)

    def plan_zmp(self, table: PlanTable) -> np.ndarray:
        """(T, 2) the plan's ZMP (x, y) [m]; y = 0 for a robot that has no ZMP y column."""
        zmp = np.zeros((len(table.columns["t"]), 2))
        for i, axis in enumerate(("x", "y")):
            if f"zmp_{axis}" in self.zmp_columns:
                zmp[:, i] = np.asarray(table.columns[f"zmp_{axis}"], dtype=float)
        return zmp

    def to_mujoco(self, q, v, a=None):
        """(qpos, qvel[, qacc]) of plan (q, v[, a]): one state or a stack (T, ·)."""
        return self.root.to_mujoco(self.mapping, q, v, a)

    def from_mujoco(self, qpos, qvel):
        """(q, v) in plan coordinates of MuJoCo (qpos, qvel)."""
        return self.root.from_mujoco(self.mapping, qpos, qvel)

    # ------------------------------------------------------------------ dynamics
    def _base_pose(self, d) -> tuple[np.ndarray, np.ndarray]:
        return d.xmat[self._base_body].reshape(3, 3), d.xpos[self._base_body]

    def ground_reaction(self, d, tau0: np.ndarray, point: np.ndarray) -> tuple[np.ndarray, float]:
        """(F, M_z): the total ground force [N] (world) and free moment about the vertical through
        ``point`` [N m] that the contact-free inverse dynamics ``tau0`` (MuJoCo dofs) asks of the
        ground, i.e. its root rows (:meth:`walkgen.models.root.Root.ground_reaction`)."""
        return self.root.ground_reaction(tau0, *self._base_pose(d), point)

    def root_residual(self, d, tau: np.ndarray) -> np.ndarray:
        """The root rows of ``tau`` (MuJoCo dofs) as reported in ``base_residual``."""
        return self.root.root_residual(tau, self._base_pose(d)[0])

    # ------------------------------------------------------------------ base pose
    def base_position(self, q: np.ndarray) -> np.ndarray:
        """(T, 3) base position (x, y, z) [m] of plan configurations q (T, nq)."""
        return self.root.base_position(q)

    def base_errors(self, q: np.ndarray, q_plan: np.ndarray) -> dict:
        """name -> ((T,) error, unit) of the base coordinates, simulated q against planned q."""
        return self.root.base_errors(q, q_plan)

    def tilt(self, q: np.ndarray, q_plan: np.ndarray) -> tuple[float, float]:
        """(pitch, roll) [rad] of the trunk relative to the plan's, one configuration each."""
        return self.root.tilt(q, q_plan)


# ---------------------------------------------------------------------- choice
def replay_robot(robot) -> ReplayRobot:
    """A fresh replay robot of ``robot``: a :class:`~walkgen.models.robot.Robot`, a registered name or a
    robot file (``.toml``)."""
    robot = load_robot(robot) if isinstance(robot, str) else robot
    return ReplayRobot(robot)


def replay_robot_for(table: PlanTable, robot=None) -> ReplayRobot:
    """The replay robot of a plan: ``robot`` (a Robot, a name or a file) if given, else the robot its
    ``plan.json`` records (:func:`walkgen.models.registry.robot_of_plan`).

    Raises :class:`PlanFileError` if neither names a robot, or if the plan lacks one of the
    robot's configuration columns, or some of its ZMP columns (a plan with none has its ZMP
    computed from its motion by its reader).
    """
    if isinstance(robot, Robot):
        r = robot
        missing = [c for c in r.coordinate_names if c not in table.columns]
        if missing:
            raise PlanFileError(f"plan {table.path!r} is missing column{'s' if len(missing) > 1 else ''} "
                                f"{', '.join(missing)} of robot {r.name!r}")
    else:
        r = robot_of_plan(table, robot)
    rr = replay_robot(r)
    zmp = [c for c in (*rr.zmp_columns, *(f"zmp_ref_{a}" for a in rr.root.horizontal)) if c in table.columns]
    # no ZMP column at all: a joint trajectory whose ZMP its reader computes from its motion
    # (walkgen.planner.evaluate.with_motion_zmp); some of them only: the others are missing
    missing = [c for c in ("t", *(rr.zmp_columns if zmp else ())) if c not in table.columns]
    if missing:
        raise PlanFileError(f"plan {table.path!r} is missing column{'s' if len(missing) > 1 else ''} "
                            f"{', '.join(missing)} (the MuJoCo check needs the configuration and the ZMP)")
    return rr
