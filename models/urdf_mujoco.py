"""MuJoCo model of any robot described by a URDF (:mod:`walkgen.models.robot_file`), from the same
URDF as its Pinocchio model.

MuJoCo's URDF import (``MjSpec.from_file``) reads the kinematics, masses and inertias; then,
through the spec:

* visuals are dropped (and, with ``replay.collisions = "soles"``, the URDF's collision geometry
  too: for URDFs whose collision meshes MuJoCo cannot read, e.g. COLLADA); mesh paths are
  rewritten to real files (``package://`` resolved in the robot's package
  folders, relative paths relative to the URDF), ``<transmission>`` tags dropped (MuJoCo cannot
  read them);
* the root's joints are added to the base link (:meth:`walkgen.models.root.Root.add_mujoco_joints`:
  a free joint ``root``, or for a planar root slide x, slide z and hinge y; without them the
  root link is welded to the world and its mass vanishes);
* the collision geoms of each sole's body are replaced by a box of the sole rectangle
  (``legs.sole_length`` x ``legs.sole_width`` x ``replay.sole_thickness``), its bottom face on
  the sole frame, and a site ``<side>_sole`` at the sole's centre;
* per sole box a MuJoCo contact sensor ``<side>_sole_contact`` (:func:`foot_contact_sensors`):
  the number of the box's contacts and their net wrench (``reduce="netforce"``: force and torque
  in world axes at the force-weighted centroid of the contacts, as the box pushes on the ground),
  which the replay's force plates read;
* a floor, the contact settings of :class:`ContactParams`, the solver options;
* only robot-floor contacts (robot geoms do not collide with each other), so a link other
  than a foot touching the floor is seen;
* a PD + feed-forward actuator per joint, a ``general`` actuator whose gain and affine bias make
  force = ctrl - kp q - kd q̇ [N m] (gainprm 1, biasprm (0, -kp, -kd); the gains are zero here
  and set by the replay; MuJoCo's ``implicitfast`` integrator treats the ``-kd q̇`` term
  implicitly), saturated at the joint's effort limit when one is given (``forcelimited``,
  ``forcerange``); the joint force ranges MuJoCo's URDF import makes of ``<limit effort>`` are
  dropped, so that the actuators alone saturate (and a replay without limits has none);
* optionally an ``armature`` (reflected rotor inertia) at each planned joint.

``tests/test_robots.py`` checks masses, centres of mass, inertias and forward kinematics against
Pinocchio for every built-in robot.

Coordinates differ from Pinocchio's: MuJoCo's free joint is [x y z qw qx qy qz] with the linear
velocity in the world frame (Pinocchio: [x y z qx qy qz qw], local frame), and joints come in
the URDF's tree order. :class:`~walkgen.models.root.JointMapping` maps the joints by name, the
robot's root (:meth:`~walkgen.models.root.Root.to_mujoco`) its own coordinates.
"""

from __future__ import annotations

import math
import re
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from walkgen.errors import ConfigError, RobotFileError
from walkgen.geometry import GRAVITY, matrix_quaternion, xyzw_to_wxyz
from walkgen.models.urdf_repair import bad_inertias

FLOOR_GEOM = "floor"


@dataclass(frozen=True)
class ContactParams:
    """Contact and collision-shape settings of the MuJoCo model (MJCF attribute meanings).

    Defaults: a soft contact stiff enough that the feet sink well under a millimetre under the
    robot's weight, yet with a time constant at least twice the simulation step (MuJoCo's
    stability rule for ``solref``). The friction coefficient, 1.0 (``docs/library-notes.md``; rubber on a hard
    floor), is 3 times the largest ratio ``|F_x| / F_z`` the default walks need (0.33). See
    ``models/README.md`` for the origin of each value.
    """

    friction: float = 1.0  #: sliding friction coefficient [-] (rubber on a hard floor; 3x what the walks need)
    torsional_friction: float = 0.005  #: [m], used only when condim >= 4
    rolling_friction: float = 0.0001  #: [m], used only when condim = 6
    condim: int = 3  #: contact dimensionality: normal + 2 tangential (no torsional/rolling)
    cone: str = "elliptic"  #: friction cone ("elliptic" or "pyramidal")
    solref_timeconst: float = 0.005  #: [s] contact spring-damper time constant, >= 2 timestep
    solref_dampratio: float = 1.0  #: [-] critical damping: no bounce at touch-down
    solimp: tuple = (0.95, 0.99, 0.001)  #: impedance (dmin, dmax, width [m])

    def __post_init__(self) -> None:
        if not self.friction > 0:
            raise ConfigError(f"contact friction must be positive, got {self.friction!r}")
        if self.condim not in (1, 3, 4, 6):
            raise ConfigError(f"contact condim must be one of 1, 3, 4, 6, got {self.condim!r}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ConfigError(f"contact cone must be 'elliptic' or 'pyramidal', got {self.cone!r}")
        if not (self.solref_timeconst > 0 and self.solref_dampratio > 0):
            raise ConfigError(f"contact solref must be positive, got ({self.solref_timeconst!r}, "
                              f"{self.solref_dampratio!r})")
        if len(self.solimp) != 3 or not (0 < self.solimp[0] <= self.solimp[1] < 1 and self.solimp[2] > 0):
            raise ConfigError(f"contact solimp must be (dmin, dmax, width) with 0 < dmin <= dmax < 1 and "
                              f"width > 0, got {self.solimp!r}")

    def to_dict(self) -> dict:
        return asdict(self)


def checked_settings(contact: ContactParams | None, timestep: float, armature: float) -> ContactParams:
    """The contact parameters in force, after checking the simulation settings of any robot."""
    c = contact or ContactParams()
    if not timestep > 0:
        raise ConfigError(f"timestep must be positive [s], got {timestep!r}")
    if not armature >= 0:
        raise ConfigError(f"armature must not be negative [kg m^2], got {armature!r}")
    if c.solref_timeconst < 2 * timestep:
        raise ConfigError(f"contact time constant {c.solref_timeconst} s is shorter than twice the timestep "
                          f"({timestep} s): MuJoCo's soft contact would be unstable")
    return c


def checked_effort_limits(effort_limits: dict | None, joints) -> dict:
    """joint -> effort limit [N m] of the joints among ``joints`` that have a finite one; a limit
    that is not positive, or a joint that is not one of ``joints``, is a
    :class:`~walkgen.errors.ConfigError`."""
    out = {}
    for name, limit in (effort_limits or {}).items():
        if name not in joints:
            raise ConfigError(f"effort limit for {name!r}, which is not an actuated joint")
        if not limit > 0:
            raise ConfigError(f"effort limit of {name!r} must be positive [N m], got {limit!r}")
        if math.isfinite(limit):
            out[name] = float(limit)
    return out


def foot_geoms() -> dict:
    """side -> name of the sole box geom."""
    return {s: f"{s}_sole_box" for s in ("left", "right")}


def foot_contact_sensors() -> dict:
    """side -> name of the contact sensor of the sole box (module docstring)."""
    return {s: f"{s}_sole_contact" for s in ("left", "right")}


#: What each foot contact sensor reports, in its order: found (1), force (3), torque (3), pos (3);
#: MuJoCo's ``mjtConDataField`` bits of them, and the ``netforce`` reduction (one synthetic contact).
FOOT_SENSOR_FIELDS = ("found", "force", "torque", "pos")
_NETFORCE = 3  # the sensor's reduce values: none, mindist, maxforce, netforce (no enum in the bindings)


def sole_sites() -> dict:
    """side -> name of the site at the sole's centre."""
    return {s: f"{s}_sole" for s in ("left", "right")}


def _urdf_text(robot) -> str:
    """The robot's URDF for MuJoCo: no visuals (MuJoCo keeps collision geometry only), no
    <transmission> tags, no collision geometry at all if the robot file says
    ``replay.collisions = "soles"``, and every remaining mesh file an absolute path."""
    source = robot.urdf
    text = source.text()  # inertias repaired as the robot file asks, mesh paths absolute
    tags = ("visual", "collision") if robot.replay.collisions == "soles" else ("visual",)
    for tag in tags:
        text = re.sub(rf"<{tag}\b[^>]*/>", "", text)
        text = re.sub(rf"<{tag}\b.*?</{tag}>", "", text, flags=re.S)

    def absolute(match):
        return f'{match.group(1)}"{source.resolve_uri(match.group(2))}"'

    text = re.sub(r'(filename\s*=\s*)"([^"]*)"', absolute, text)
    return re.sub(r"<transmission.*?</transmission>", "", text, flags=re.S)


def build_spec(robot, contact: ContactParams | None = None, *, timestep: float = 0.001, armature: float = 0.0,
               effort_limits: dict | None = None):
    """The ``MjSpec`` of ``robot`` (a :class:`~walkgen.models.robot.Robot` read from a robot file):
    URDF import plus the changes listed in the module docstring.

    ``armature`` [kg m^2] is added at each planned joint (``robot.planned_joints``): it enters
    those joints' own diagonal of the mass matrix only: it changes the torques a motion needs, not
    the root rows (the ground reaction and the ZMP; ``tests/test_mjcf.py``).
    ``effort_limits``: joint -> [N m], the actuators that saturate and where (None: none do).
    """
    # lazy: MuJoCo is loaded only by the code that needs it
    import mujoco

    if robot.urdf is None:
        raise ConfigError(f"robot {robot.name!r} has no URDF to build a MuJoCo model from")
    c = checked_settings(contact, timestep, armature)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{robot.name}.urdf"
        path.write_text(_urdf_text(robot))
        try:
            spec = mujoco.MjSpec.from_file(str(path))
        except ValueError as exc:  # mujoco's URDF import errors
            raise mujoco_refusal(robot, exc) from None
    spec.modelname = robot.name
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if c.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    spec.compiler.autolimits = True
    spec.compiler.balanceinertia = bool(robot.replay.balance_inertia)
    model = robot.model
    base_body = spec.worldbody.first_body()
    robot.root.add_mujoco_joints(base_body)
    friction = [c.friction, c.torsional_friction, c.rolling_friction]
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = 2, 1  # robot: collides with the floor only
        geom.condim = c.condim
        geom.friction = friction
    thickness = robot.replay.sole_thickness
    for side, box_name in foot_geoms().items():
        frame = model.frames[model.getFrameId(robot.sole_frames[side])]
        body = _body_of_joint(spec, model, frame.parentJoint, robot.root)
        placement = frame.placement  # the sole in its joint's frame = in the MuJoCo body's frame
        for geom in list(body.geoms):
            if geom.contype or geom.conaffinity:
                spec.delete(geom)
        box = body.add_geom()
        box.name = box_name
        box.type = mujoco.mjtGeom.mjGEOM_BOX
        box.size = [robot.sole_length / 2, robot.sole_width / 2, thickness / 2]
        R = placement.rotation
        box.pos = placement.translation + R @ np.array([0.0, 0.0, thickness / 2])
        box.quat = xyzw_to_wxyz(matrix_quaternion(R)).tolist()
        box.contype, box.conaffinity, box.condim, box.friction = 2, 1, c.condim, friction
        box.mass = 0.0
        sensor = spec.add_sensor()
        sensor.name = foot_contact_sensors()[side]
        sensor.type = mujoco.mjtSensor.mjSENS_CONTACT
        sensor.objtype, sensor.objname = mujoco.mjtObj.mjOBJ_GEOM, box_name
        fields = sum(1 << int(getattr(mujoco.mjtConDataField, f"mjCONDATA_{f.upper()}")) for f in FOOT_SENSOR_FIELDS)
        sensor.intprm[:3] = [fields, _NETFORCE, 1]  # data, reduce, num
        site = body.add_site()
        site.name = sole_sites()[side]
        site.pos = placement.translation
        site.quat = xyzw_to_wxyz(matrix_quaternion(R)).tolist()
    floor = spec.worldbody.add_geom()
    floor.name = FLOOR_GEOM
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [0.0, 0.0, 0.05]
    floor.contype, floor.conaffinity, floor.condim, floor.friction = 1, 1, c.condim, friction
    floor.solref = [c.solref_timeconst, c.solref_dampratio]
    floor.solimp = list(c.solimp) + [0.5, 2.0]
    planned = set(robot.planned_joints)
    limits = checked_effort_limits(effort_limits, [j.name for j in spec.joints])
    for joint in spec.joints:
        # MuJoCo's URDF import turns <limit effort> into a joint force range; the saturation is the
        # actuators' alone (``effort_limits``), so that a replay without torque limits has none
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if joint.name in robot.root.mujoco_joints:
            continue
        if joint.name in planned:
            joint.armature = armature
        act = spec.add_actuator()
        act.name = joint.name
        act.target = joint.name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm = [1.0] + [0.0] * 9
        act.biasprm = [0.0] * 10
        if joint.name in limits:
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-limits[joint.name], limits[joint.name]]
    return spec


def _body_of_joint(spec, model, joint_id: int, root):
    """The MuJoCo body a Pinocchio joint moves (the joint's child link, found by the joint's name;
    the root's: the URDF's root link)."""
    if joint_id <= root.n_joints:
        return spec.worldbody.first_body()
    return spec.joint(model.names[joint_id]).parent


def load_mujoco_robot(robot, contact: ContactParams | None = None, *, timestep: float = 0.001,
                      armature: float = 0.0, effort_limits: dict | None = None):
    """Compiled ``mujoco.MjModel`` of ``robot`` (arguments: :func:`build_spec`)."""
    return compile_spec(robot, build_spec(robot, contact, timestep=timestep, armature=armature,
                                          effort_limits=effort_limits))


def compile_spec(robot, spec):
    """``spec.compile()``, MuJoCo's refusal made a :func:`mujoco_refusal`."""
    try:
        return spec.compile()
    except ValueError as exc:  # mujoco's compile errors
        raise mujoco_refusal(robot, exc) from None


def mujoco_refusal(robot, exc: Exception) -> RobotFileError:
    """The :class:`RobotFileError` for MuJoCo refusing ``robot``'s URDF (``exc``: its error), naming the
    links whose own inertia tensor is not positive definite when it is an inertia MuJoCo refused:
    MuJoCo checks each URDF link's tensor before it merges fixed links, so a link the robot's own
    check passes (its tensor summed with the moving link it is fixed to) can be one, and MuJoCo's
    message names none (iCub's ankles: zero tensors but an ixz of 1e-20)."""
    text = str(exc).strip()
    first = text.splitlines()[0] if text else type(exc).__name__
    message = f"robot {robot.name!r}: MuJoCo cannot build its model from {str(robot.urdf.urdf)!r}: {first}"
    if "inertia" in text:
        try:
            bad = bad_inertias(ET.fromstring(robot.urdf.text()))
        except ET.ParseError:
            bad = []
        if bad:
            message += ("; the URDF's links whose own inertia tensor is not positive definite: "
                        + "; ".join(b.describe() for b in bad)
                        + ". Fix them in a copy of the URDF, or set [urdf] repair_inertia")
    return RobotFileError(message)
