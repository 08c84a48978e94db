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

Two robots: the planar paper biped (:class:`PlanarReplayRobot`, plan coordinates are MuJoCo's,
PX -> PZ -> RY root) and Talos (:class:`TalosReplayRobot`, free-flyer root, conversion by
:class:`walkgen.models.talos_mujoco.TalosMapping`). :func:`replay_robot_for` picks one from a plan's
columns.

Talos gains (:func:`talos_default_gains`): every joint has the stiffness at which the PD alone
would reach the joint's URDF effort limit at a 0.05 rad error, ``kp = effort / 0.05 rad``
(legs 2000-6000 N m/rad, torso 1560, arms 20-900, head 80-160), because the actuators are sized
for the loads their joints carry: a stance ankle carries the whole robot though its own inertia is
0.01 kg m^2, so a bandwidth rule ``kp = I w^2`` would make it limp. The damping has a derivative
time of 0.05 s, ``kd = 0.05 s x kp``, so that it damps the whole robot swaying on the stance leg,
not only the joint's own inertia. The reasons and the sweeps: :mod:`walkgen.validation.options`.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from walkgen.planner.discrete import rotation_log
from walkgen.planner.plan import PLANAR_REQUIRED, PlanTable
from walkgen.validation.options import DEFAULT_ARMATURE, DEFAULT_KD, DEFAULT_KP
from walkgen.errors import ConfigError, PlanFileError

SIDE_ORDER = ("left", "right")

#: [rad] Talos: the joint error at which the PD alone reaches the joint's effort limit.
TALOS_SATURATION_ERROR = 0.05
#: [s] Talos: derivative time of each joint's PD, kd = TALOS_DERIVATIVE_TIME kp.
TALOS_DERIVATIVE_TIME = 0.05
#: [kg m^2] Talos: default armature at each leg joint (see validate/options.py).
TALOS_ARMATURE = 0.05


class ReplayRobot:
    """What the replay needs to know about one robot. Subclasses fill in the attributes."""

    name: str  #: registry name
    planar: bool
    coordinate_names: tuple  #: plan q columns, in the Pinocchio model's q order
    actuated: tuple  #: names of the actuated joints (= their MuJoCo actuators), in plan order
    q_index: np.ndarray  #: plan q column of each actuated joint
    v_index: np.ndarray  #: plan v column of each actuated joint
    zmp_columns: tuple  #: the plan's ZMP columns (the planner's multibody ZMP)
    floor_geom: str
    foot_geoms: dict  #: side -> foot geom (the only geoms meant to touch the floor)
    sole_sites: dict  #: side -> site at the sole centre
    base_z_qpos: int  #: MuJoCo qpos address of the base height
    base_z_dof: int  #: MuJoCo dof address of the vertical translation of the base
    n_root: int  #: number of root dofs in MuJoCo (they come first)
    default_armature: float  #: [kg m^2] at each leg joint
    default_kp: float | None  #: [N m/rad] at every actuated joint; None: per joint (default_gains)
    default_kd: float | None  #: [N m s/rad]; None: per joint
    torque_groups: dict  #: label -> joint names, for the printed peak-torque line
    effort_limits: np.ndarray | None = None  #: [N m] per actuated joint, if the model has any

    # ------------------------------------------------------------------ models
    @cached_property
    def robot(self):
        """The planner's :class:`~walkgen.models.robot.Robot` (Pinocchio model)."""
        from walkgen.models.registry import load_robot

        return load_robot(self.name)

    @property
    def model(self):
        return self.robot.model

    def load_model(self, contact, timestep: float, armature: float, terrain=()):
        """The compiled ``mujoco.MjModel``, with the tread boxes ``terrain`` (:mod:`walkgen.models.terrain`)."""
        raise NotImplementedError

    def actuator_ids(self, m) -> np.ndarray:
        return np.array([m.actuator(n).id for n in self.actuated])

    def actuated_dofs(self, m) -> np.ndarray:
        return np.array([m.joint(n).dofadr[0] for n in self.actuated])

    def default_gains(self, m) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) per actuated joint [N m/rad, N m s/rad] for the MuJoCo model ``m``."""
        raise NotImplementedError

    def gains(self, m, kp: float | None = None, kd: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) per actuated joint: the defaults, or the numbers given at every joint."""
        dkp, dkd = self.default_gains(m)
        n = len(self.actuated)
        return (dkp if kp is None else np.full(n, float(kp)), dkd if kd is None else np.full(n, float(kd)))

    # ------------------------------------------------------------------ coordinates
    def plan_q(self, table: PlanTable) -> np.ndarray:
        """(T, nq) configurations from the plan's columns, in the model's q order."""
        return np.column_stack([np.asarray(table.columns[n], dtype=float) for n in self.coordinate_names])

    def plan_zmp(self, table: PlanTable) -> np.ndarray:
        """(T, 2) the plan's ZMP (x, y) [m]."""
        raise NotImplementedError

    def to_mujoco(self, q, v, a=None):
        """(qpos, qvel[, qacc]) of plan (q, v[, a])."""
        raise NotImplementedError

    def from_mujoco(self, qpos, qvel):
        """(q, v) in plan coordinates of MuJoCo (qpos, qvel)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ dynamics
    def ground_reaction(self, d, tau0: np.ndarray, point: np.ndarray) -> tuple[np.ndarray, float]:
        """(F, M_z): the total ground force [N] (world) and free moment about the vertical through
        ``point`` [N m] that the contact-free inverse dynamics ``tau0`` (MuJoCo dofs) asks of the
        ground, i.e. its root rows."""
        raise NotImplementedError

    def root_residual(self, d, tau: np.ndarray) -> np.ndarray:
        """The root rows of ``tau`` (MuJoCo dofs) as reported in ``base_residual``."""
        raise NotImplementedError

    # ------------------------------------------------------------------ base pose
    def base_position(self, q: np.ndarray) -> np.ndarray:
        """(T, 3) base position (x, y, z) [m] of plan configurations q (T, nq)."""
        raise NotImplementedError

    def base_errors(self, q: np.ndarray, q_plan: np.ndarray) -> dict:
        """name -> ((T,) error, unit) of the base coordinates, simulated q against planned q."""
        raise NotImplementedError

    def tilt(self, q: np.ndarray, q_plan: np.ndarray) -> tuple[float, float]:
        """(pitch, roll) [rad] of the trunk relative to the plan's, one configuration each."""
        raise NotImplementedError


# ---------------------------------------------------------------------- planar
class PlanarReplayRobot(ReplayRobot):
    """The planar paper biped: MuJoCo's qpos is the plan's q (root PX -> PZ -> RY)."""

    planar = True
    zmp_columns = ("zmp_x",)
    n_root = 3
    base_z_qpos = 1
    base_z_dof = 1
    effort_limits = None
    default_armature = DEFAULT_ARMATURE
    default_kp = DEFAULT_KP
    default_kd = DEFAULT_KD

    def __init__(self, name: str = "paper_biped"):
        from walkgen.models.mjcf import FLOOR_GEOM, FOOT_GEOMS, LEG_JOINTS, SOLE_SITES
        from walkgen.models.pinocchio_model import PLANAR_COORDINATES

        self.name = name
        self.coordinate_names = PLANAR_COORDINATES
        self.actuated = LEG_JOINTS
        self.q_index = self.v_index = np.arange(3, 3 + len(LEG_JOINTS))
        self.floor_geom, self.foot_geoms, self.sole_sites = FLOOR_GEOM, dict(FOOT_GEOMS), dict(SOLE_SITES)
        self.torque_groups = {j: (f"l_{j}", f"r_{j}") for j in ("hip", "knee", "ankle")}

    def load_model(self, contact, timestep: float, armature: float, terrain=()):
        from walkgen.models.mjcf import build_mjcf, load_mujoco
        from walkgen.models.terrain import add_terrain, tread_boxes

        if self.robot.description is None:
            raise PlanFileError(f"robot {self.name!r} has no planar description for the MuJoCo model")
        if not tread_boxes(terrain):
            return load_mujoco(self.robot.description, contact, timestep=timestep, armature=armature)
        import mujoco

        spec = mujoco.MjSpec.from_string(build_mjcf(self.robot.description, contact, timestep=timestep,
                                                    armature=armature))
        add_terrain(spec, terrain, contact)
        return spec.compile()

    def default_gains(self, m):
        n = len(self.actuated)
        return np.full(n, DEFAULT_KP), np.full(n, DEFAULT_KD)

    def plan_zmp(self, table):
        x = np.asarray(table.columns["zmp_x"], dtype=float)
        return np.column_stack([x, np.zeros_like(x)])

    def to_mujoco(self, q, v, a=None):
        return (q, v) if a is None else (q, v, a)

    def from_mujoco(self, qpos, qvel):
        return qpos.copy(), qvel.copy()

    def ground_reaction(self, d, tau0, point):
        # Root rows of PX -> PZ -> RY: the force along x and z; no free moment in the plane.
        return np.array([tau0[0], 0.0, tau0[1]]), 0.0

    def root_residual(self, d, tau):
        return tau[:3].copy()  # [F_x, F_z, M_pitch about the trunk's centre of mass]

    def base_position(self, q):
        return np.column_stack([q[:, 0], np.zeros(len(q)), q[:, 1]])

    def base_errors(self, q, q_plan):
        e = q - q_plan
        return {"base_x": (e[:, 0], "m"), "base_z": (e[:, 1], "m"), "base_pitch": (e[:, 2], "rad")}

    def tilt(self, q, q_plan):
        return float(q[2] - q_plan[2]), 0.0


# ---------------------------------------------------------------------- Talos
def _quat_xyzw_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) stored (x, y, z, w)."""
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(quat, -1, 0)
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def _relative_rotation(q: np.ndarray, q_plan: np.ndarray) -> np.ndarray:
    """Rotation vectors (T, 3), world axes, of R_sim R_plan^T: (roll, pitch, yaw) for small angles."""
    R, Rp = _quat_xyzw_matrix(q[:, 3:7]), _quat_xyzw_matrix(q_plan[:, 3:7])
    return rotation_log(np.einsum("tij,tkj->tik", R, Rp))


def talos_default_gains(pin_model, joint_names: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kd) per joint: ``kp = effort / TALOS_SATURATION_ERROR``, ``kd = TALOS_DERIVATIVE_TIME kp``
    (module docstring), from the URDF effort limits of ``pin_model``."""
    idx = np.array([pin_model.joints[pin_model.getJointId(n)].idx_v for n in joint_names])
    kp = np.asarray(pin_model.effortLimit)[idx] / TALOS_SATURATION_ERROR
    return kp, TALOS_DERIVATIVE_TIME * kp


class TalosReplayRobot(ReplayRobot):
    """Talos: free-flyer plan coordinates, MuJoCo free joint ``root``; every joint actuated."""

    planar = False
    zmp_columns = ("zmp_x", "zmp_y")
    n_root = 6
    base_z_qpos = 2
    base_z_dof = 2
    name = "talos"
    default_armature = TALOS_ARMATURE
    default_kp = None  # per joint: talos_default_gains
    default_kd = None

    def __init__(self):
        from walkgen.models.talos import LEG_JOINTS
        from walkgen.models.talos_mujoco import FLOOR_GEOM, FOOT_GEOMS

        robot = self.robot
        self.coordinate_names = robot.coordinate_names
        self.actuated = tuple(robot.model.names[2:])  # Pinocchio order: legs, torso, arms, head
        n = len(self.actuated)
        self.q_index = np.arange(7, 7 + n)
        self.v_index = np.arange(6, 6 + n)
        self.floor_geom, self.foot_geoms = FLOOR_GEOM, dict(FOOT_GEOMS)
        self.sole_sites = {s: f"{s}_sole" for s in SIDE_ORDER}
        self.leg_joints = LEG_JOINTS
        model = robot.model
        self.effort_limits = np.array([model.effortLimit[model.joints[model.getJointId(j)].idx_v]
                                       for j in self.actuated])
        self.torque_groups = {
            "hip": tuple(f"leg_{s}_{i}_joint" for s in SIDE_ORDER for i in (1, 2, 3)),
            "knee": tuple(f"leg_{s}_4_joint" for s in SIDE_ORDER),
            "ankle": tuple(f"leg_{s}_{i}_joint" for s in SIDE_ORDER for i in (5, 6)),
            "torso": ("torso_1_joint", "torso_2_joint"),
            "arms": tuple(j for j in self.actuated if j.startswith(("arm_", "gripper_"))),
        }
        self._mapping = None

    def load_model(self, contact, timestep: float, armature: float, terrain=()):
        from walkgen.models.talos_mujoco import TalosMapping, build_talos_spec
        from walkgen.models.terrain import add_terrain

        spec = build_talos_spec(contact, timestep=timestep, armature=armature)
        add_terrain(spec, terrain, contact)
        m = spec.compile()
        self._mapping = TalosMapping.between(self.model, m)
        self._base_body = m.body("base_link").id  # the free joint's body
        return m

    @property
    def mapping(self):
        if self._mapping is None:
            raise RuntimeError("TalosReplayRobot.load_model has not been called")  # a programming error
        return self._mapping

    def default_gains(self, m):
        return talos_default_gains(self.model, self.actuated)

    def plan_q(self, table):
        q = super().plan_q(table)
        q[:, 3:7] /= np.linalg.norm(q[:, 3:7], axis=1, keepdims=True)  # 15 digits in the file
        return q

    def plan_zmp(self, table):
        return np.column_stack([np.asarray(table.columns[c], dtype=float) for c in self.zmp_columns])

    def to_mujoco(self, q, v, a=None):
        mp = self.mapping
        if a is None:
            return mp.qpos(q), mp.qvel(q, v)
        return mp.qpos(q), mp.qvel(q, v), mp.qacc(q, v, a)

    def from_mujoco(self, qpos, qvel):
        return self.mapping.q(qpos), self.mapping.v(qpos, qvel)

    def ground_reaction(self, d, tau0, point):
        # Free joint: rows 0-2 are the world force, rows 3-5 the moment about the base origin in
        # the base frame. Moved to `point`: M_p = R tau_rot + (o - p) x F.
        F = tau0[:3].copy()
        R = d.xmat[self._base_body].reshape(3, 3)
        o = d.xpos[self._base_body]
        moment = R @ tau0[3:6] + np.cross(o - point, F)
        return F, float(moment[2])

    def root_residual(self, d, tau):
        R = d.xmat[self._base_body].reshape(3, 3)
        # [F (world), moment about the base origin (world axes)]; with the force rows zero, the
        # moment is the same about any point: (M_x, M_y) = F_z x (ZMP discrepancy).
        return np.concatenate([tau[:3], R @ tau[3:6]])

    def base_position(self, q):
        return q[:, :3].copy()

    def base_errors(self, q, q_plan):
        e = q[:, :3] - q_plan[:, :3]
        w = _relative_rotation(q, q_plan)
        return {"base_x": (e[:, 0], "m"), "base_y": (e[:, 1], "m"), "base_z": (e[:, 2], "m"),
                "base_roll": (w[:, 0], "rad"), "base_pitch": (w[:, 1], "rad"), "base_yaw": (w[:, 2], "rad")}

    def tilt(self, q, q_plan):
        w = _relative_rotation(q[None], q_plan[None])[0]
        return float(w[1]), float(w[0])


# ---------------------------------------------------------------------- choice
#: registry name -> replay robot class
REPLAY_ROBOTS = {"paper_biped": PlanarReplayRobot, "talos": TalosReplayRobot}


def replay_robot_class(name: str) -> type:
    """The :class:`ReplayRobot` subclass of a registry name; unknown names list the valid ones."""
    if name not in REPLAY_ROBOTS:
        raise ConfigError(f"the MuJoCo check has no model of robot {name!r}; it replays: "
                          f"{', '.join(sorted(REPLAY_ROBOTS))}")
    return REPLAY_ROBOTS[name]


def replay_robot(name: str) -> ReplayRobot:
    """A fresh replay robot by registry name; unknown names list the valid ones."""
    return replay_robot_class(name)()


def replay_robot_for(table: PlanTable, name: str | None = None) -> ReplayRobot:
    """The replay robot of a plan: ``name``, or (None) detected from its columns.

    A plan with ``base_qw`` is 3D (a free-flyer base): Talos, the registry's 3D robot; one with
    ``base_pitch`` is planar: the paper biped. Raises :class:`PlanFileError` if the plan's
    columns are not the robot's.
    """
    spatial = "base_qw" in table.columns
    if name is None:
        name = "talos" if spatial else "paper_biped"
    rr = replay_robot(name)
    if rr.planar == spatial:
        kind = "3D (base_qw)" if spatial else "planar (no base_qw)"
        raise PlanFileError(f"plan {table.path!r} is {kind}; robot {name!r} is "
                            f"{'planar' if rr.planar else '3D'}")
    required = ("t", *rr.coordinate_names, *rr.zmp_columns) if not rr.planar else PLANAR_REQUIRED
    missing = [c for c in required if c not in table.columns]
    if missing:
        what = "" if rr.planar else f" of robot {name!r}"
        raise PlanFileError(f"plan {table.path!r} is missing column{'s' if len(missing) > 1 else ''} "
                            f"{', '.join(missing)}{what} (the MuJoCo check needs the configuration and the ZMP)")
    return rr
