"""The root of a robot: how its base moves relative to the world, the one thing a robot file's
``root`` key chooses (``docs/robots.md``).

Two kinds, each one object with the same methods, so that generic code asks the robot's root
instead of branching on the kind:

* :data:`FREE_FLYER` (``root = "free_flyer"``, the default): 6 dof. Pinocchio's
  ``JointModelFreeFlyer`` (q: position, quaternion xyzw; v: twist in the base frame), MuJoCo's
  free joint (qpos: position, quaternion wxyz; qvel: linear velocity in the world frame).
* :data:`PLANAR` (``root = "planar"``, x-z-pitch): 3 dof. In Pinocchio a chain PX -> PZ -> RY
  (``base_x``, ``base_z``, ``base_pitch``) with massless intermediate bodies, not a composite
  joint: Pinocchio's time-variation terms (``dAg v``, frame Jacobian derivatives) are wrong for
  a composite root (``docs/library-notes.md``; ``tests/test_derivatives.py`` checks them against
  finite differences). In MuJoCo the same three joints in the base body, slide x, slide z,
  hinge y, applied in that order: the same kinematics, and q is MuJoCo's qpos.

What differs between the two is physics: the number of root rows of the equations of motion
and what they mean (:meth:`Root.ground_reaction`), how the base's pose is read from q.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from walkgen.geometry import cross, log3, quaternion_matrix, wxyz_to_xyzw

#: plan.csv names of the free-flyer coordinates (Pinocchio order: position, quaternion xyzw).
SPATIAL_BASE = ("base_x", "base_y", "base_z", "base_qx", "base_qy", "base_qz", "base_qw")
#: plan.csv names of the planar root's coordinates, which are also its Pinocchio and MuJoCo joints.
PLANAR_BASE = ("base_x", "base_z", "base_pitch")
#: name of MuJoCo's free joint of a free-flyer robot
FREE_JOINT = "root"


@dataclass(frozen=True)
class JointMapping:
    """Index maps between Pinocchio's (q, v) and MuJoCo's (qpos, qvel) of the joints after the
    root, matched by name (MuJoCo orders them as the URDF's tree, Pinocchio depth first)."""

    root_nq: int  #: root coordinates in q and in qpos (same count on both sides)
    root_nv: int
    qpos_index: np.ndarray  #: MuJoCo qpos address of each Pinocchio joint's coordinate (joints only)
    dof_index: np.ndarray  #: MuJoCo dof address of each Pinocchio joint velocity (joints only)
    joint_names: tuple  #: Pinocchio joint order (after the root)

    @classmethod
    def between(cls, pin_model, mj_model, root: Root) -> JointMapping:
        names = tuple(pin_model.names[1 + root.n_joints:])
        qpos = [mj_model.joint(n).qposadr[0] for n in names]
        dof = [mj_model.joint(n).dofadr[0] for n in names]
        return cls(root.nq, root.nv, np.array(qpos, dtype=int), np.array(dof, dtype=int), names)

    def _joints(self, root_part: np.ndarray, joints: np.ndarray, index: np.ndarray) -> np.ndarray:
        """MuJoCo's vector (..., n) of a root part (..., r) and the joints' values (..., n - r) in
        Pinocchio's order (one state, or a stack of them)."""
        r = root_part.shape[-1]
        out = np.zeros(root_part.shape[:-1] + (r + len(self.joint_names),))
        out[..., :r] = root_part
        out[..., index] = joints
        return out


def _turn(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    """R x (..., 3) of rotations R (..., 3, 3) and vectors x (..., 3) (a stacked matmul: the rounding
    of one ``R @ x``)."""
    return (R @ x[..., None])[..., 0]


class Root:
    """A root kind; subclasses fill in the attributes and the methods."""

    name: str  #: the robot file's ``root`` value
    planar: bool  #: moves in the x-z plane only
    coordinates: tuple  #: plan.csv names of the root's coordinates, in q order
    n_joints: int  #: Pinocchio joints (after the universe) the root takes
    mujoco_joints: tuple  #: names of the root's joints in MuJoCo, in qpos order
    nq: int
    nv: int
    horizontal: tuple  #: the ground axes the robot moves along (ZMP and CoP components)
    rotations: tuple  #: the base's rotations, by name: ("pitch",) in the plane, else roll, pitch and yaw
    base_z_q: int  #: q (= MuJoCo qpos) index of the base height
    base_z_v: int  #: v (= MuJoCo dof) index of the base's vertical translation
    #: plan.csv names of the base orientation's quaternion (x, y, z, w; none for a planar root)
    quaternion_columns: tuple = ()

    @property
    def zmp_columns(self) -> tuple:
        """The plan's ZMP columns."""
        return tuple(f"zmp_{a}" for a in self.horizontal)

    def build_model(self, text: str) -> pin.Model:
        """Pinocchio's model of the URDF ``text`` with this root."""
        raise NotImplementedError

    def add_mujoco_joints(self, body) -> None:
        """Add the root's joints to the base body of a ``mujoco.MjSpec``."""
        raise NotImplementedError

    def to_mujoco(self, mp: JointMapping, q, v, a=None):
        """(qpos, qvel[, qacc]) of Pinocchio (q, v[, a]): one state (nq,), (nv,), or a stack of
        them (T, nq), (T, nv) (the same numbers, row by row)."""
        raise NotImplementedError

    def from_mujoco(self, mp: JointMapping, qpos, qvel):
        """Pinocchio (q, v) of MuJoCo (qpos, qvel)."""
        raise NotImplementedError

    def ground_reaction(self, tau0, R, o, point) -> tuple[np.ndarray, float]:
        """(F, M_z): the root rows of MuJoCo's contact-free inverse dynamics ``tau0`` as the total
        ground force [N] (world) and the free moment about the vertical through ``point`` [N m];
        ``R``, ``o``: the base body's orientation and position in MuJoCo. One sample, or a stack of
        them (T, ·) (then M_z is (T,))."""
        raise NotImplementedError

    def pinocchio_ground_reaction(self, tau0, R, o, point) -> tuple[np.ndarray, float]:
        """:meth:`ground_reaction` of the root rows of Pinocchio's inverse dynamics ``tau0`` (``pin.rnea``,
        whose root rows are in the root joint's own frame); ``R``, ``o``: that joint's placement."""
        raise NotImplementedError

    def root_residual(self, tau, R) -> np.ndarray:
        """The root rows of ``tau`` (MuJoCo dofs) as reported in ``base_residual``."""
        raise NotImplementedError

    def base_position(self, q) -> np.ndarray:
        """(T, 3) base position (x, y, z) [m] of configurations q (T, nq)."""
        raise NotImplementedError

    def base_errors(self, q, q_plan) -> dict:
        """name -> ((T,) error, unit) of the base coordinates, simulated q against planned q."""
        raise NotImplementedError

    def tilt(self, q, q_plan) -> tuple[float, float]:
        """(pitch, roll) [rad] of the base relative to the plan's, one configuration each."""
        raise NotImplementedError

    def normalized(self, q: np.ndarray) -> np.ndarray:
        """Configurations ``q`` (T, nq) with their base orientation normalised."""
        return q

    def set_orientation(self, q: np.ndarray, R: np.ndarray) -> np.ndarray:
        """``q`` with the base turned to ``R`` (world from base)."""
        raise NotImplementedError

    def on_the_ground(self, q: np.ndarray, sole_height: float) -> np.ndarray:
        """``q`` with the base over the world origin and lowered by ``sole_height`` [m]."""
        raise NotImplementedError


class FreeFlyerRoot(Root):
    name, planar = "free_flyer", False
    coordinates, n_joints, nq, nv = SPATIAL_BASE, 1, 7, 6
    quaternion_columns = SPATIAL_BASE[3:]
    mujoco_joints = (FREE_JOINT,)
    horizontal = ("x", "y")
    rotations = ("roll", "pitch", "yaw")
    base_z_q = base_z_v = 2

    def build_model(self, text):
        return pin.buildModelFromXML(text, pin.JointModelFreeFlyer())

    def add_mujoco_joints(self, body):
        body.add_freejoint(name=FREE_JOINT)

    def to_mujoco(self, mp, q, v, a=None):
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        quat = q[..., 3:7]
        # the norm as a matmul: the rounding of the 1-D dot, for one state or a stack alike
        R = quaternion_matrix(quat / np.sqrt((quat[..., None, :] @ quat[..., :, None])[..., 0]))
        qpos = mp._joints(np.concatenate([q[..., :3], q[..., 6:7], q[..., 3:6]], axis=-1), q[..., 7:], mp.qpos_index)
        # MuJoCo's free-joint linear velocity is in the world frame; the angular one in the body
        # frame, as Pinocchio's
        qvel = mp._joints(np.concatenate([_turn(R, v[..., :3]), v[..., 3:6]], axis=-1), v[..., 6:], mp.dof_index)
        if a is None:
            return qpos, qvel
        a = np.asarray(a, dtype=float)
        # Pinocchio's free-flyer acceleration is the derivative of the local twist; MuJoCo's linear
        # part that of the world velocity R v_lin: R (a_lin + omega x v_lin)
        lin = _turn(R, a[..., :3] + cross(v[..., 3:6], v[..., :3]))
        qacc = mp._joints(np.concatenate([lin, a[..., 3:6]], axis=-1), a[..., 6:], mp.dof_index)
        return qpos, qvel, qacc

    def from_mujoco(self, mp, qpos, qvel):
        q = np.concatenate([qpos[:3], qpos[4:7], [qpos[3]], qpos[mp.qpos_index]])
        R = quaternion_matrix(wxyz_to_xyzw(qpos[3:7] / np.linalg.norm(qpos[3:7])))
        v = np.concatenate([R.T @ qvel[:3], qvel[3:6], qvel[mp.dof_index]])
        return q, v

    def ground_reaction(self, tau0, R, o, point):
        # rows 0-2: the world force; rows 3-5: the moment about the base origin in the base
        # frame. Moved to `point`: M_p = R tau_rot + (o - p) x F.
        tau0 = np.asarray(tau0, dtype=float)
        F = tau0[..., :3].copy()
        moment_z = (_turn(R, tau0[..., 3:6]) + cross(o - point, F))[..., 2]
        return F, (float(moment_z) if moment_z.ndim == 0 else moment_z)

    def pinocchio_ground_reaction(self, tau0, R, o, point):
        # Pinocchio's free flyer: the force and the moment about the origin both in the base frame
        tau0 = np.asarray(tau0, dtype=float)
        return self.ground_reaction(np.concatenate([_turn(R, tau0[..., :3]), tau0[..., 3:6]], axis=-1), R, o, point)

    def root_residual(self, tau, R):
        # [F (world), moment about the base origin (world axes)]; with the force rows zero, the
        # moment is the same about any point: (M_x, M_y) = F_z x (ZMP discrepancy).
        return np.concatenate([tau[:3], R @ tau[3:6]])

    def base_position(self, q):
        return np.asarray(q)[:, :3].copy()

    @staticmethod
    def _relative_rotation(q, q_plan):
        """Rotation vectors (T, 3), world axes, of R_sim R_plan^T: (roll, pitch, yaw) for small angles."""
        R, Rp = (quaternion_matrix(x / np.linalg.norm(x, axis=-1, keepdims=True)) for x in (q[:, 3:7], q_plan[:, 3:7]))
        return log3(np.einsum("tij,tkj->tik", R, Rp))

    def base_errors(self, q, q_plan):
        e = q[:, :3] - q_plan[:, :3]
        w = self._relative_rotation(q, q_plan)
        return {"base_x": (e[:, 0], "m"), "base_y": (e[:, 1], "m"), "base_z": (e[:, 2], "m"),
                "base_roll": (w[:, 0], "rad"), "base_pitch": (w[:, 1], "rad"), "base_yaw": (w[:, 2], "rad")}

    def tilt(self, q, q_plan):
        # one configuration each (a replay's fall check, at every sample): Pinocchio's quaternion and
        # log3, 7 µs against 29 for the batched helpers on one configuration (the same to round-off)
        R, Rp = (pin.Quaternion(x / math.sqrt(float(x @ x))).matrix() for x in (q[3:7], q_plan[3:7]))
        w = pin.log3(R @ Rp.T)
        return float(w[1]), float(w[0])

    def normalized(self, q):
        q = q.copy()
        q[:, 3:7] /= np.linalg.norm(q[:, 3:7], axis=1, keepdims=True)
        return q

    def set_orientation(self, q, R):
        q = q.copy()
        q[3:7] = pin.Quaternion(R).coeffs()
        return q

    def on_the_ground(self, q, sole_height):
        q = q.copy()
        q[:2] = 0.0
        q[2] -= sole_height
        return q


class PlanarRoot(Root):
    name, planar = "planar", True
    coordinates, n_joints, nq, nv = PLANAR_BASE, 3, 3, 3
    mujoco_joints = PLANAR_BASE
    horizontal = ("x",)
    rotations = ("pitch",)
    base_z_q = base_z_v = 1

    def build_model(self, text):
        """The URDF's fixed-base model appended to the chain PX -> PZ -> RY: the base link's body
        frame on ``base_pitch``, every joint, body and frame of the URDF after it."""
        fixed = pin.buildModelFromXML(text)
        chain = pin.Model()
        parent = 0
        for name, joint in zip(PLANAR_BASE, (pin.JointModelPX(), pin.JointModelPZ(), pin.JointModelRY())):
            parent = chain.addJoint(parent, joint, pin.SE3.Identity(), name)
        mount = chain.addFrame(pin.Frame("planar_root", parent, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
        model = pin.appendModel(chain, fixed, mount, pin.SE3.Identity())
        model.name = fixed.name
        return model

    def add_mujoco_joints(self, body):
        # lazy: MuJoCo is loaded only by the code that needs it
        import mujoco

        for name, kind, axis in (("base_x", mujoco.mjtJoint.mjJNT_SLIDE, [1, 0, 0]),
                                 ("base_z", mujoco.mjtJoint.mjJNT_SLIDE, [0, 0, 1]),
                                 ("base_pitch", mujoco.mjtJoint.mjJNT_HINGE, [0, 1, 0])):
            body.add_joint(name=name, type=kind, axis=axis)

    def to_mujoco(self, mp, q, v, a=None):
        pairs = [(q, mp.qpos_index), (v, mp.dof_index)] + ([(a, mp.dof_index)] if a is not None else [])
        return tuple(mp._joints(x[..., :3], x[..., 3:], index) for x, index in
                     ((np.asarray(x, dtype=float), index) for x, index in pairs))

    def from_mujoco(self, mp, qpos, qvel):
        return (np.concatenate([qpos[:3], qpos[mp.qpos_index]]), np.concatenate([qvel[:3], qvel[mp.dof_index]]))

    def ground_reaction(self, tau0, R, o, point):
        # root rows of PX -> PZ -> RY: the force along x and z; no free moment in the plane
        tau0 = np.asarray(tau0, dtype=float)
        zero = np.zeros(tau0.shape[:-1])
        return np.stack([tau0[..., 0], zero, tau0[..., 1]], axis=-1), (0.0 if tau0.ndim == 1 else zero)

    def pinocchio_ground_reaction(self, tau0, R, o, point):
        return self.ground_reaction(tau0, R, o, point)  # the same joints, in the same order

    def root_residual(self, tau, R):
        return np.array(tau[:3], dtype=float)  # [F_x, F_z, M_pitch about the base origin]

    def base_position(self, q):
        q = np.asarray(q)
        return np.column_stack([q[:, 0], np.zeros(len(q)), q[:, 1]])

    def base_errors(self, q, q_plan):
        e = q[:, :3] - q_plan[:, :3]
        return {"base_x": (e[:, 0], "m"), "base_z": (e[:, 1], "m"), "base_pitch": (e[:, 2], "rad")}

    def tilt(self, q, q_plan):
        return float(q[2] - q_plan[2]), 0.0

    def set_orientation(self, q, R):
        if not np.allclose(R, np.eye(3), atol=1e-12):  # the robot file reader gives the identity
            raise ValueError("a planar root cannot turn the base out of the x-z plane")
        return q.copy()

    def on_the_ground(self, q, sole_height):
        q = q.copy()
        q[0] = 0.0
        q[1] -= sole_height
        return q


FREE_FLYER = FreeFlyerRoot()
PLANAR = PlanarRoot()
#: the robot file's ``root`` values
ROOTS = {r.name: r for r in (FREE_FLYER, PLANAR)}
