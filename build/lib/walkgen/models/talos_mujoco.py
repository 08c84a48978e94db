"""MuJoCo model of Talos from the same URDF as its Pinocchio model (:mod:`walkgen.models.talos`).

MuJoCo's URDF import (``MjSpec.from_file``) reads the kinematics, masses and inertias; then,
through the spec:

* ``package://`` mesh paths are rewritten to example-robot-data's files;
* a free joint ``root`` is added to ``base_link`` (without it the root link is welded to the
  world and its 13.5 kg vanish);
* each foot's mesh collision is replaced by a box matching the sole, 0.21 m x 0.13 m x 0.02 m
  (the foot collision box of ``talos_reduced_box.urdf``), its bottom face on the sole frame;
* a floor, the contact settings of :class:`walkgen.models.mjcf.ContactParams`, the solver options;
* only robot-floor contacts (robot geoms do not collide with each other), so a link other
  than a foot touching the floor is seen;
* a PD + feed-forward actuator per joint (:func:`walkgen.models.mjcf.pd_actuator_parameters` form);
* optionally an ``armature`` (reflected rotor inertia) at each leg joint, 0 by default (the
  URDF has none).

``tests/test_talos.py`` checks masses and forward kinematics against Pinocchio.

Coordinates differ from Pinocchio's: MuJoCo's free joint is [x y z qw qx qy qz] with the linear
velocity in the world frame (Pinocchio: [x y z qx qy qz qw], local frame), and joints come in
the URDF's tree order. :class:`TalosMapping` converts by name.
"""

from __future__ import annotations

import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from walkgen.models.mjcf import GRAVITY, ContactParams, checked_settings
from walkgen.models.talos import LEG_JOINTS, SOLE_SIZE, talos_files

SOLE_THICKNESS = 0.02  #: [m], the foot box's height (talos_reduced_box.urdf)
SOLE_OFFSET = 0.107  #: [m], sole frame below the ankle-roll joint (leg_*_sole_fix_joint)
FOOT_BODIES = {"left": "leg_left_6_link", "right": "leg_right_6_link"}
FOOT_GEOMS = {"left": "left_sole_box", "right": "right_sole_box"}
FLOOR_GEOM = "floor"


def build_talos_spec(contact: ContactParams | None = None, *, timestep: float = 0.001, armature: float = 0.0):
    """The Talos ``MjSpec``: URDF import plus the changes listed in the module docstring.

    ``armature`` [kg m^2] is added at each of the 12 leg joints (:data:`walkgen.models.talos.LEG_JOINTS`):
    it enters those joints' own diagonal of the mass matrix only, as in :func:`walkgen.models.mjcf.build_mjcf`.
    """
    import mujoco

    c = checked_settings(contact, timestep, armature)
    files = talos_files()
    text = files["urdf"].read_text().replace("package://", str(files["package_dir"]) + "/")
    # MuJoCo cannot read the URDF's <transmission> tags; they carry nothing we use.
    text = re.sub(r"<transmission.*?</transmission>", "", text, flags=re.S)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "talos.urdf"
        path.write_text(text)
        spec = mujoco.MjSpec.from_file(str(path))
    spec.modelname = "talos"
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if c.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    spec.compiler.autolimits = True
    spec.body("base_link").add_freejoint(name="root")
    friction = [c.friction, c.torsional_friction, c.rolling_friction]
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = 2, 1  # robot: collides with the floor only
        geom.condim = c.condim
        geom.friction = friction
    for side, body_name in FOOT_BODIES.items():
        body = spec.body(body_name)
        for geom in list(body.geoms):
            spec.delete(geom)
        box = body.add_geom()
        box.name = FOOT_GEOMS[side]
        box.type = mujoco.mjtGeom.mjGEOM_BOX
        box.size = [SOLE_SIZE[0] / 2, SOLE_SIZE[1] / 2, SOLE_THICKNESS / 2]
        box.pos = [0.0, 0.0, -SOLE_OFFSET + SOLE_THICKNESS / 2]
        box.contype, box.conaffinity, box.condim, box.friction = 2, 1, c.condim, friction
        box.mass = 0.0
        site = body.add_site()
        site.name = f"{side}_sole"
        site.pos = [0.0, 0.0, -SOLE_OFFSET]
    floor = spec.worldbody.add_geom()
    floor.name = FLOOR_GEOM
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [0.0, 0.0, 0.05]
    floor.contype, floor.conaffinity, floor.condim, floor.friction = 1, 1, c.condim, friction
    floor.solref = [c.solref_timeconst, c.solref_dampratio]
    floor.solimp = list(c.solimp) + [0.5, 2.0]
    for joint in spec.joints:
        if joint.name == "root":
            continue
        if joint.name in LEG_JOINTS:
            joint.armature = armature
        act = spec.add_actuator()
        act.name = joint.name
        act.target = joint.name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm = [1.0] + [0.0] * 9
        act.biasprm = [0.0] * 10
    return spec


def load_talos_mujoco(contact: ContactParams | None = None, *, timestep: float = 0.001, armature: float = 0.0):
    """Compiled ``mujoco.MjModel`` of Talos (arguments: :func:`build_talos_spec`)."""
    return build_talos_spec(contact, timestep=timestep, armature=armature).compile()


@dataclass(frozen=True)
class TalosMapping:
    """Index maps between Pinocchio's (q, v) and MuJoCo's (qpos, qvel) for the same robot."""

    qpos_index: np.ndarray  #: MuJoCo qpos address of each Pinocchio joint's coordinate (joints only)
    dof_index: np.ndarray  #: MuJoCo dof address of each Pinocchio joint velocity (joints only)
    joint_names: tuple  #: Pinocchio joint order (after the free flyer)

    @classmethod
    def between(cls, pin_model, mj_model) -> "TalosMapping":
        names = tuple(pin_model.names[2:])
        qpos = [mj_model.joint(n).qposadr[0] for n in names]
        dof = [mj_model.joint(n).dofadr[0] for n in names]
        return cls(np.array(qpos), np.array(dof), names)

    def qpos(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio q -> MuJoCo qpos (free joint first)."""
        out = np.zeros(7 + len(self.joint_names))
        out[:3] = q[:3]
        out[3], out[4:7] = q[6], q[3:6]  # (qx qy qz qw) -> (qw qx qy qz)
        out[self.qpos_index] = q[7:]
        return out

    def q(self, qpos: np.ndarray) -> np.ndarray:
        """MuJoCo qpos -> Pinocchio q."""
        out = np.zeros(7 + len(self.joint_names))
        out[:3] = qpos[:3]
        out[3:6], out[6] = qpos[4:7], qpos[3]
        out[7:] = qpos[self.qpos_index]
        return out

    def qvel(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Pinocchio (q, v) -> MuJoCo qvel: the free joint's linear velocity in the world frame."""
        import pinocchio as pin

        R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        out = np.zeros(6 + len(self.joint_names))
        out[:3] = R @ v[:3]
        out[3:6] = v[3:6]  # MuJoCo's free-joint angular velocity is in the body frame, as Pinocchio's
        out[self.dof_index] = v[6:]
        return out

    def v(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """MuJoCo (qpos, qvel) -> Pinocchio v: the base's linear velocity back in its own frame."""
        R = _rotation(qpos[3:7])
        out = np.zeros(6 + len(self.joint_names))
        out[:3] = R.T @ qvel[:3]
        out[3:6] = qvel[3:6]
        out[6:] = qvel[self.dof_index]
        return out

    def qacc(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Pinocchio (q, v, a) -> MuJoCo qacc.

        Pinocchio's free-flyer acceleration is the time derivative of the local-frame twist;
        MuJoCo's linear part is the derivative of the world-frame velocity R v_lin, i.e.
        R (a_lin + omega x v_lin). The angular parts are both local and agree.
        """
        R = _rotation(np.array([q[6], q[3], q[4], q[5]]))
        out = np.zeros(6 + len(self.joint_names))
        out[:3] = R @ (a[:3] + np.cross(v[3:6], v[:3]))
        out[3:6] = a[3:6]
        out[self.dof_index] = a[6:]
        return out


def _rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = quat_wxyz / np.linalg.norm(quat_wxyz)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
