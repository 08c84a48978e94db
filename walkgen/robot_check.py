"""``walkgen robot check``: load a robot and say whether it can stand and walk, before planning.

:func:`check_robot` loads a robot (a name or a robot file) and measures, on its standing posture:
the mass, the leg length (hip-knee-ankle), the sole frames and where they stand, the standing
centre of mass over the support polygon of both soles (with the margin to its nearest edge), and
the reach of a step (the longest step the legs reach at the robot's default base height, by the
planner's own reach check). It prints what walkgen inferred from the model
(:mod:`walkgen.models.conventions`: the robot's axes in its base link, each knee's flexion
direction and limit) and what reading the robot found or changed (repaired inertias, SRDF joints
the URDF lacks). For a robot read from a URDF it also builds the MuJoCo model, so a missing mesh
shows here rather than in the replay. A sole that is not flat standing is explained: a tilted
posture, or a sole frame whose axes are not the foot's.

A robot that cannot stand (its standing centre of mass outside the support polygon) or whose
default step is out of reach fails with :class:`~walkgen.errors.RobotFileError`, as a broken file
does.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from walkgen.errors import ConfigError, RobotFileError, UnreachableStepError
from walkgen.models.description import SIDES
from walkgen.models.registry import load_robot
from walkgen.models.urdf_mujoco import (
    FLOOR_GEOM,
    ContactParams,
    checked_settings,
    foot_geoms,
    load_mujoco_robot,
)
from walkgen.planner.api import check_posture_limits, make_dae
from walkgen.planner.feasibility import check_reach, leg_geometry
from walkgen.planner.walk import WalkDescription
from walkgen.validation.options import ReplayOptions, stabilizer_gains


@dataclass
class RobotCheck:
    """What :func:`check_robot` measured. Lengths in m, mass in kg."""

    robot: object
    soles: dict  #: side -> (3,) standing position of the sole frame
    com: np.ndarray  #: (3,) standing centre of mass
    margin: float  #: distance of the CoM's ground projection inside the support polygon (< 0: outside)
    base_height: float  #: standing base height above the soles
    step_reach: float  #: longest step length the legs reach at the default base height
    walk_base_height: float
    walk_step_length: float
    mujoco: str | None = None  #: a line about the MuJoCo model, None for none built
    problems: list = field(default_factory=list)  #: what looks wrong but does not stop the robot (printed as notes)

    def lines(self) -> list[tuple[str, str]]:
        r = self.robot
        rows = [("robot", f"{r.name} ({r.file or 'generated: ' + r.source})"), ("mass", f"{r.total_mass:.2f} kg")]
        if r.planned_joints:
            n = len(r.planned_joints) + len(r.posture_joints)
            rows.append(("joints", f"{n}: {len(r.planned_joints)} planned, "
                                    f"{len(r.posture_joints)} held at the posture"))
        rows.append(("leg length", f"{r.leg_reach:.3f} m (hip-knee-ankle, the shorter leg)"))
        if r.axes is not None:
            rows.append(("base axes", f"{r.axes.describe()}; planned as frame {r.base_frame!r}"))
        for side, knee in r.knees.items():
            rows.append((f"{side} knee", knee.describe()))
        for side in SIDES:
            p = np.round(self.soles[side], 3) + 0.0  # no "-0.000"
            rows.append((f"{side} sole", f"{r.sole_frames[side]} at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m, "
                                         f"{r.sole_length:.3f} m x {r.sole_width:.3f} m"))
        rows.append(("standing base height", f"{self.base_height:.3f} m above the soles"))
        c = np.round(self.com, 3) + 0.0
        where = "inside" if self.margin >= 0 else "OUTSIDE"
        rows.append(("standing CoM", f"({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m: {where} the support polygon, "
                                     f"{abs(self.margin) * 1e3:.0f} mm from its nearest edge"))
        rows.append(("step reach", f"{self.step_reach:.3f} m at base height {self.walk_base_height:.3f} m "
                                   f"(default step {self.walk_step_length:.3f} m)"))
        if self.mujoco:
            rows.append(("MuJoCo model", self.mujoco))
        rows.append(("sensors", r.sensors.describe()))
        rows += [("note", note) for note in (*r.notes, *self.problems)]
        return rows


#: [rad] largest angle between a standing sole frame and the world's axes.
SOLE_TILT = 0.05


def _zero_joint_tilt(robot, side: str) -> float:
    """[rad] the ``side`` sole frame's angle from flat with every joint at zero (the robot's axes as
    standing)."""
    model, data = robot.model, robot.model.createData()
    q = robot.q_neutral.copy()
    for j in range(1 + robot.root.n_joints, model.njoints):
        joint = model.joints[j]
        q[joint.idx_q:joint.idx_q + joint.nq] = pin.neutral(model)[joint.idx_q:joint.idx_q + joint.nq]
    pin.framesForwardKinematics(model, data, q)
    return float(np.linalg.norm(pin.log3(data.oMf[robot.frame_id(robot.sole_frames[side])].rotation)))


def _sole_tilt_message(robot, side: str, R: np.ndarray) -> str:
    """Why the standing ``side`` sole (rotation ``R``) is not flat: a tilted posture when the same sole
    is flat with every joint at zero (the robot's axes as standing), else a sole frame whose axes
    are not the foot's."""
    zero = _zero_joint_tilt(robot, side)
    roll, pitch, _ = pin.rpy.matrixToRpy(R)
    frame, tilt = robot.sole_frames[side], float(np.linalg.norm(pin.log3(R)))
    if zero <= SOLE_TILT:
        return (f"robot {robot.name!r}: its standing posture is tilted: the {side} sole {frame!r} is turned "
                f"{tilt:.2f} rad from flat (roll {roll:+.3f}, pitch {pitch:+.3f} rad) although it is flat "
                f"({zero:.3f} rad) with every joint at zero, so the sole frame is right and the standing posture "
                f"does not stand flat on that foot; correct the ankles with posture.angles, or "
                f"give posture.base_height and posture.knees to solve the legs for flat soles (sole_rpy would "
                f"turn the sole frame: the wrong fix)")
    # a half turn about the vertical, both soles alike: the robot's facing was read off soles on the wrong sides
    about_up = abs(float(pin.log3(R)[2])) > 0.9 * np.pi and abs(R[2, 2] - 1.0) < 0.1
    swapped = (" If every sole frame is turned half a turn about the vertical, legs.left and legs.right may be "
               "swapped: the facing is read off the soles, the left one on the robot's left") if about_up else ""
    return (f"robot {robot.name!r}: the {side} sole frame {frame!r} is turned {tilt:.2f} rad from the world's axes in "
            f"the standing posture (and {zero:.2f} rad with every joint at zero); a sole frame must have x forward "
            f"and z up (give sole_link, sole_offset and sole_rpy).{swapped}")


def support_margin(points: np.ndarray, corners: np.ndarray) -> float:
    """Signed distance [m] of the 2D point ``points`` inside the convex hull of ``corners`` (n, 2):
    positive inside (to the nearest edge), negative outside."""
    # lazy: scipy is loaded only by the code that needs it
    from scipy.spatial import ConvexHull

    hull = ConvexHull(corners)
    # Each facet: normal . x + offset <= 0 inside, with a unit outward normal.
    return float(-np.max(hull.equations[:, :2] @ points + hull.equations[:, 2]))


def sole_corners(robot, placement) -> np.ndarray:
    """(4, 2) ground corners of a sole rectangle at ``placement`` (a pin.SE3)."""
    a, b = robot.sole_length / 2, robot.sole_width / 2
    return np.array([(placement.act(np.array([sx * a, sy * b, 0.0])))[:2]
                     for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def step_reach(robot, walk) -> float:
    """The longest step length [m] for which the planner's reach check passes (bisection, 1 mm)."""
    def reachable(length: float) -> bool:
        dae = make_dae(walk.replace(step_length=length), robot)
        try:
            check_reach(dae, dae.gait.times())
        except UnreachableStepError:
            return False
        return True

    lo, hi = 0.0, 2.0 * robot.leg_reach
    if not reachable(lo):
        return 0.0
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if reachable(mid) else (lo, mid)
    return lo


def check_robot(spec: str) -> RobotCheck:
    """Load ``spec`` (a registered name or a robot file) and measure it; raises
    :class:`RobotFileError` for a broken file or a robot that cannot stand or take its step."""
    robot = load_robot(spec)
    model, data = robot.model, robot.model.createData()
    q = robot.q_neutral
    pin.framesForwardKinematics(model, data, q)
    soles = {s: data.oMf[robot.frame_id(robot.sole_frames[s])] for s in SIDES}
    com = pin.centerOfMass(model, data, q)
    corners = np.vstack([sole_corners(robot, soles[s]) for s in SIDES])
    margin = support_margin(com[:2], corners)
    floor = float(np.mean([soles[s].translation[2] for s in SIDES]))
    base_height = float(data.oMf[robot.frame_id(robot.base_frame)].translation[2] - floor)
    walk = WalkDescription(robot=robot.file or robot.name)
    reach = step_reach(robot, walk)
    mj, notes = None, []
    if robot.urdf is not None:
        m = load_mujoco_robot(robot)  # (MuJoCo's refusal: a RobotFileError naming the links it can)
        mass = float(sum(m.body_mass))
        mj = f"builds: {m.nbody - 1} bodies, {m.nu} actuators, {mass:.2f} kg"
        changed = [n for n in model.names[1 + robot.root.n_joints:] if not np.allclose(
            np.sort(m.body_inertia[m.joint(n).bodyid[0]]),
            np.linalg.eigvalsh(model.inertias[model.getJointId(n)].inertia), rtol=1e-6, atol=1e-12)]
        if changed:
            mj += f"; inertia balanced by MuJoCo (differs from the URDF) at the bodies of {', '.join(changed)}"
        bare = {FLOOR_GEOM, *foot_geoms().values()}
        touching = [g for g in range(m.ngeom)
                    if m.geom(g).name not in bare and (m.geom_contype[g] or m.geom_conaffinity[g])]
        if not touching:
            notes.append("the MuJoCo model has no collision geometry but the sole boxes (the URDF has none, or "
                         "collisions = \"soles\"): a knee or the trunk on the ground is not seen as contact (a fall "
                         "is still seen by the trunk's tilt and height)")
    if robot.urdf is not None:  # the meshes MuJoCo's collisions and the recording read: each file found
        missing = sorted({m.get("filename") for m in robot.urdf.tree().iter("mesh") if m.get("filename")
                          and not robot.urdf.resolve_uri(m.get("filename")).is_file()})
        if missing:
            notes.append(f"{len(missing)} mesh file{'s' if len(missing) > 1 else ''} of the URDF cannot be found "
                         f"(e.g. {missing[0]!r}; package:// is looked up in "
                         f"{', '.join(map(str, robot.urdf.package_dirs)) or 'no folder'}): those links are drawn "
                         f"without them and collide without them; give [urdf] package_dirs")
    if robot.urdf is not None and leg_geometry(robot) is None:
        notes.append("the legs have no collision geometry to keep apart (the URDF's, on both legs): a replan's "
                     "moved footsteps are not checked for the legs touching")
    check = RobotCheck(robot, {s: soles[s].translation.copy() for s in SIDES}, com, margin, base_height, reach,
                       walk.base_height, walk.step_length, mj, problems=notes)
    for side in SIDES:
        tilt = float(np.linalg.norm(pin.log3(soles[side].rotation)))
        if tilt > SOLE_TILT:
            raise RobotFileError(_sole_tilt_message(robot, side, soles[side].rotation))
    if robot.replay is not None:  # [replay.contact] against the replay's default (largest) step, as a replay checks it
        try:
            checked_settings(ContactParams(**robot.replay.contact), ReplayOptions.timestep, robot.replay.armature)
        except ConfigError as exc:
            raise RobotFileError(f"robot {robot.name!r}, [replay.contact]: {exc}, with the replay's default timestep; "
                                 f"a replay with a smaller 'timestep' option takes it") from None
    problem = robot.sensors.timing_problem(ReplayOptions.timestep)  # as a stabilized replay at its default step
    if problem is not None:
        raise RobotFileError(f"robot {robot.label}, [sensors], at the replay's default timestep: {problem}")
    try:  # the robot file's [replay.stabilizer] gains, read only by a stabilized replay: checked here too
        stabilizer_gains(dict(robot.replay.stabilizer) if robot.replay is not None else {}, None, robot.label)
    except ConfigError as exc:
        raise RobotFileError(str(exc)) from None
    for side in SIDES:  # flat standing, but not with every joint at zero: the legs' solve may level a wrong frame
        zero = _zero_joint_tilt(robot, side)
        if zero > SOLE_TILT:
            check.problems.append(
                f"the {side} sole frame {robot.sole_frames[side]!r} is turned {zero:.2f} rad from flat with every "
                f"joint at zero: if the foot is flat there, its sole_rpy (or sole_link) is wrong, and the standing "
                f"posture levels that frame, not the foot")
    check_posture_limits(robot)  # (q is the posture)
    if margin < 0:
        raise RobotFileError(f"robot {robot.name!r} cannot stand in its posture: its centre of mass is "
                             f"{-margin * 1e3:.0f} mm outside the support polygon of its soles")
    if reach == 0.0:  # not even standing: the base height, or the legs' frames that measure the legs
        dae = make_dae(walk.replace(step_length=0.0), robot)
        try:
            check_reach(dae, dae.gait.times())
            why = ""
        except UnreachableStepError as exc:
            why = f" ({exc})"
        raise RobotFileError(
            f"robot {robot.name!r}: its walk's base height {walk.base_height:.3f} m is out of the legs' reach even "
            f"standing, with no step{why}; its posture stands the base {base_height:.3f} m above the soles and "
            f"the legs reach {robot.leg_reach:.3f} m (hip to ankle): check walk.base_height, and the frames the legs "
            f"are measured by (legs.*.hip, knee, ankle, sole_link and sole_offset: a sole frame above the ankle "
            f"or at it, or a knee that is not between hip and ankle, changes the legs' length)")
    if walk.step_length > reach:
        raise RobotFileError(f"robot {robot.name!r}: its default step, {walk.step_length:.3f} m, is out of the "
                             f"legs' reach at base height {walk.base_height:.3f} m (at most {reach:.3f} m)")
    return check
