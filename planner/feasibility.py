"""Checks a walk before solving; each refusal names the footstep and by how much it fails.

:func:`check_walk` runs, in order:

* **placement** (3D robots): after every footstep the left sole must lie to the left of the
  right one (in the frame of their mean yaw) with at least :data:`FOOT_GAP` between the soles;
* **terrain**: a sole resting below a tread keeps :data:`~walkgen.planner.terrain.EDGE_CLEARANCE`
  from that tread's box, and every swing clears every box by as much
  (:mod:`walkgen.planner.terrain`);
* **rise**: the base's prescribed vertical acceleration stays under
  :data:`MAX_VERTICAL_ACCELERATION` of g (faster, the feet would pull on the ground);
* **turn** (3D robots): each foot's yaw relative to the base (the mean of the soles' yaws) stays
  inside its hip-yaw joint's range, :data:`TURN_MARGIN` to spare. The hip-yaw joint is the leg
  joint whose axis is nearest the vertical at the standing posture;
* **reach and knee**: at each node both ankles' targets and the hip's height are known; only
  the base's horizontal position (x, and y in 3D) is free. A leg reaches its ankle while the
  hip-ankle distance is between ``d_min`` (the knee flexed to its flexion limit, the bound of
  its range on the side it flexes to, :data:`KNEE_FLEX_MAX` if the model gives none) and
  :data:`REACH_MARGIN` of the straight leg; both legs are satisfied by one base position when
  the two annuli around the ankles (one segment pair in the plane of a planar robot) have a
  common point. A gap between the outer circles is a step out of reach;
  one inside an inner circle is a rise the knee cannot make;
* **timing** (:func:`check_pendulum`, once the initial guess is known): the base trajectory of
  the linear inverted pendulum that tracks the desired ZMP (the solver's starting guess) must
  keep both legs within :data:`PENDULUM_REACH` of their reach. The base may reach any position
  the legs allow, but the ZMP
  equation decides where it is at each moment: a step too long for its timing needs the base to
  lag or lead beyond reach. On the paper's biped this predicts the limit to a centimetre (0.38 m
  steps plan, 0.39 m do not: Newton stalls with the base out of reach); at that base position
  no foot may come closer to its hip than the knee's flexion limit allows;
* **blocked by reach** (:func:`refuse_blocked_by_reach`): should Newton still stall because
  every step it tries takes a leg out of reach, the walk is refused as an input error too;
* **joint limits** (:func:`check_joint_limits`, on the solved motion, before the plan is
  returned): every planned joint stays :data:`JOINT_LIMIT_MARGIN` inside its position limits
  (the URDF's), every joint held at the posture within them, and every joint's speed within its
  velocity limit where the URDF gives one. A plan beyond a limit is refused
  (:class:`~walkgen.errors.JointLimitError`, exit 2) naming the joint, the time and the amount:
  it is never a success, and ``joints_beyond_limits`` is empty on every plan returned;
* **ground force** (:func:`check_ground_force`, on the initial guess's configurations, before
  the first Newton step): the vertical ground force of the sampled motion, sum m_i (z̈_i + g),
  must stay above :data:`MIN_GROUND_FORCE` of the weight. The vertical motions are all
  prescribed (base height, feet), so the guess has nearly the solution's; below zero the feet
  would have to pull and the ZMP has no meaning (a swing lifted too high too fast).
"""

from __future__ import annotations

import dataclasses
import re
import weakref

import numpy as np
import pinocchio as pin

from walkgen.errors import ConvergenceError, JointLimitError, UnreachableStepError
from walkgen.geometry import GRAVITY
from walkgen.planner.dae import DaeSystem
from walkgen.planner.terrain import (
    EDGE_CLEARANCE,
    ground_height,
    polygon_distance,
    polygon_penetration,
    sole_polygon,
)

#: Fraction of the straight-leg reach usable: a straight knee is a kinematic singularity.
REACH_MARGIN = 0.99
#: [rad] knee flexion limit used when the model has none (a URDF without a knee range).
KNEE_FLEX_MAX = 2.5
#: [rad] kept from each end of a joint's range (knee, hip yaw).
TURN_MARGIN = 0.05
#: [m] smallest distance between the two soles when both are down (3D robots).
FOOT_GAP = 0.01
#: Largest prescribed vertical acceleration of the base, as a fraction of g.
MAX_VERTICAL_ACCELERATION = 0.3
#: Fraction of the straight-leg reach the pendulum's base may ask for (:func:`check_pendulum`),
#: the same as the static check's. The pendulum is an estimate, so near the limit it errs both
#: ways: the paper biped plans 0.38 m steps and stalls at 0.385 m (refused here, the pendulum at
#: 99.06 % of the reach), but Talos plans 0.42 m steps that are refused here (99.4 %). Walks the
#: estimate lets through and Newton cannot solve for the same reason are refused by
#: :func:`refuse_blocked_by_reach`.
PENDULUM_REACH = REACH_MARGIN
#: Smallest vertical ground force of the motion, as a fraction of the weight.
MIN_GROUND_FORCE = 0.2
#: [rad, or m for a prismatic joint] how far inside its position limits a planned joint must stay:
#: room for the replay's tracking error (a few mrad) before MuJoCo's joint stop acts.
JOINT_LIMIT_MARGIN = 0.01


def check_joint_limits(robot, t: np.ndarray, q: np.ndarray, v: np.ndarray, margin: float | None = None) -> None:
    """Refuse a motion (q, v) (T, nq), (T, nv) on times ``t`` that takes a joint of ``robot``
    beyond its position limits (planned joints: less than ``margin`` inside them, default
    :data:`JOINT_LIMIT_MARGIN`) or its velocity limit; the joint furthest beyond is named, with
    when and by how much."""
    planned_margin = JOINT_LIMIT_MARGIN if margin is None else float(margin)
    model = robot.model
    planned = set(robot.planned_joints)
    worst = None  # (excess, joint, k, what)
    for j in range(1, model.njoints):
        name = model.names[j]
        joint = model.joints[j]
        if joint.nq != 1 or name in ("base_x", "base_z", "base_pitch"):
            continue  # the root (free flyer or planar) has no limits
        i, iv = joint.idx_q, joint.idx_v
        lo, hi = float(model.lowerPositionLimit[i]), float(model.upperPositionLimit[i])
        if np.isfinite(lo) and np.isfinite(hi) and lo < hi and hi - lo < 1e3:
            margin = planned_margin if name in planned else 0.0
            below, above = lo + margin - q[:, i], q[:, i] - (hi - margin)
            for excess, side, bound in ((below, "lower", lo), (above, "upper", hi)):
                k = int(np.argmax(excess))
                if excess[k] > 0 and (worst is None or excess[k] > worst[0]):
                    worst = (float(excess[k]), name, k,
                             f"{q[k, i]:+.3f} rad against its {side} limit {bound:+.3f} rad"
                             f"{f' ({margin} rad margin)' if margin else ''}", "rad")
        vmax = float(model.velocityLimit[iv])
        if 0 < vmax < 1e3:
            excess = np.abs(v[:, iv]) - vmax
            k = int(np.argmax(excess))
            if excess[k] > 0 and (worst is None or excess[k] > worst[0]):
                worst = (float(excess[k]), name, k, f"speed {abs(v[k, iv]):.2f} rad/s against its velocity limit "
                                                    f"{vmax:.2f} rad/s", "rad/s")
    if worst is None:
        return
    excess, name, k, what, unit = worst
    raise JointLimitError(
        f"the plan takes joint {name!r} beyond its limit by {excess:.3f} {unit} at t = {t[k]:.2f} s ({what}); "
        f"the robot cannot walk it: change the base height, the base pitch (walk key base_pitch, + leans the "
        f"trunk forward), the step length or timing, the foot lift, the foot pitch or the stance width (the "
        f"posture's hip roll)", joint=name, time=float(t[k]),
        excess=excess)


def check_walk(dae: DaeSystem, t: np.ndarray, crossing: int | tuple = 0) -> None:
    """Raise :class:`UnreachableStepError` (exit 2) for the first footstep the robot cannot make.
    ``crossing``: the footsteps (1-based) a replan's capture rule lets land across the stance foot
    (:func:`check_placement`); 0 (every walk a user gives): none."""
    check_turn(dae, t)  # first: a foot turned too far also looks like crossed feet
    check_placement(dae, crossing)
    check_terrain(dae)
    check_rise(dae, t)
    check_reach(dae, t)


def check_rise(dae: DaeSystem, t: np.ndarray) -> None:
    """The base's prescribed vertical acceleration stays within :data:`MAX_VERTICAL_ACCELERATION`
    of g: beyond g downwards the feet would have to pull on the ground."""
    g = dae.gait
    acc = g.base_height(t).acc[:, 0]
    limit = MAX_VERTICAL_ACCELERATION * GRAVITY
    bad = np.flatnonzero(np.abs(acc) > limit)
    if bad.size:
        k = int(bad[np.argmax(np.abs(acc[bad]))])
        step = _responsible_step(g, float(t[k]))
        raise UnreachableStepError(
            f"{_label(dae, step) if step else 'the walk'} changes height too fast: the base would accelerate "
            f"vertically at {acc[k]:+.2f} m/s^2 at t = {t[k]:.2f} s, more than {MAX_VERTICAL_ACCELERATION:.0%} of g "
            f"({limit:.2f} m/s^2) by {abs(acc[k]) - limit:.2f} m/s^2; make the rise lower or the steps slower",
            step=step, excess=float(abs(acc[k]) - limit))


def _label(dae: DaeSystem, k: int) -> str:
    fs = dae.gait.footsteps[k - 1]
    pose = f"x = {fs.x:.3f} m"
    if not dae.robot.planar:
        pose += f", y = {fs.y:.3f} m, yaw = {fs.yaw:.3f} rad"
    if fs.z:
        pose += f", z = {fs.z:.3f} m"
    return f"footstep {k} ({fs.foot} foot to {pose})"


# ---------------------------------------------------------------------- placement
def check_placement(dae: DaeSystem, crossing: int | tuple = 0) -> None:
    """3D robots: the soles neither overlap nor cross after any footstep. ``crossing`` (1-based; 0:
    none; or a tuple of them): footsteps that may land across the other foot (the replan's crossing
    step, ``docs/replanning.md``); the soles still keep :data:`FOOT_GAP` apart, and a walk may not
    end crossed: the footstep after a crossing one must uncross the feet (unless it crosses too)."""
    if dae.robot.planar:
        return
    g, size = dae.gait, (dae.robot.sole_length, dae.robot.sole_width)
    feet = {s: p.copy() for s, p in g.start.items()}
    crossing = {crossing} if isinstance(crossing, int) else set(crossing)
    if len(g.footsteps) in crossing:
        raise UnreachableStepError(
            f"{_label(dae, len(g.footsteps))} crosses the feet and no footstep after it uncrosses them: a walk may "
            f"not end with the feet crossed", step=len(g.footsteps), excess=0.0)
    for k, fs in enumerate(g.footsteps, start=1):
        feet[fs.foot] = np.array([fs.x, fs.y, fs.z, fs.yaw])
        left, right = feet["left"], feet["right"]
        yaw = 0.5 * (left[3] + right[3])
        lateral = float((left[:2] - right[:2]) @ np.array([-np.sin(yaw), np.cos(yaw)]))
        if lateral <= 0 and k not in crossing:
            raise UnreachableStepError(
                f"{_label(dae, k)} crosses the feet: the left sole point ends up {-lateral:.3f} m to the right "
                f"of the right one (in the frame of their mean yaw); keep the left foot on the left",
                step=k, excess=-lateral)
        pl, pr = sole_polygon(left, size), sole_polygon(right, size)
        depth = polygon_penetration(pl, pr)
        gap = polygon_distance(pl, pr)
        if depth > 0 or gap < FOOT_GAP:
            amount = depth + FOOT_GAP if depth > 0 else FOOT_GAP - gap
            what = f"overlap by {depth * 1e3:.1f} mm" if depth > 0 else f"are only {gap * 1e3:.1f} mm apart"
            raise UnreachableStepError(
                f"{_label(dae, k)}: the soles {what} (they need {FOOT_GAP * 1e3:.0f} mm between them); move the "
                f"foot {amount * 1e3:.1f} mm further out", step=k, excess=amount)


# ---------------------------------------------------------------------- terrain
def check_terrain(dae: DaeSystem) -> None:
    """Resting soles keep clear of higher treads; swings clear every tread edge."""
    g = dae.gait
    if not g.boxes:
        return
    size = g.sole_size
    poses = [(0, p) for p in g.start.values()] + [(k, np.array([fs.x, fs.y, fs.z, fs.yaw]))
                                                  for k, fs in enumerate(g.footsteps, start=1)]
    for k, pose in poses:
        for box in g.boxes:
            if box.top <= pose[2] + 1e-9:
                continue
            d = polygon_distance(sole_polygon(pose, size), box.corners_xy())
            if d < EDGE_CLEARANCE:
                side = [s for s, p in g.start.items() if p is pose]
                where = _label(dae, k) if k else f"the standing {side[0] if side else ''} foot"
                steps = ", ".join(str(s) for s in box.steps)
                raise UnreachableStepError(
                    f"{where} rests {'under' if d == 0 else f'{d:.3f} m from'} the {box.top:.3f} m tread of "
                    f"footstep{'s' if len(box.steps) > 1 else ''} {steps}: a sole below a tread needs "
                    f"{EDGE_CLEARANCE:.3f} m to its edge; move it {EDGE_CLEARANCE - d:.3f} m away or onto the tread",
                    step=k, excess=EDGE_CLEARANCE - d)
    for ph in g.phases:
        if ph.kind == "single" and ph.clearance < EDGE_CLEARANCE:
            raise UnreachableStepError(
                f"the swing of {_label(dae, ph.step)} passes {max(ph.clearance, 0.0) * 1e3:.1f} mm from a tread "
                f"edge (it needs {EDGE_CLEARANCE * 1e3:.0f} mm): lengthen the step or move the footstep "
                f"{(EDGE_CLEARANCE - max(ph.clearance, 0.0)) * 1e3:.1f} mm away from the edge", step=ph.step,
                excess=EDGE_CLEARANCE - max(ph.clearance, 0.0))


#: [m] spacing of the places on the floor :func:`onto_terrain` tries
TERRAIN_SEARCH_STEP = 0.005


def check_treads(dae: DaeSystem, boxes: list) -> None:
    """A replanned walk stays on the terrain it was planned on (``boxes``: the first plan's treads,
    :attr:`~walkgen.planner.gait.GaitReference.boxes`; a walk's treads are built from its own
    footsteps, so a footstep moved by the capture rule would otherwise carry its tread along):
    a raised footstep's sole lies inside a tread of its height, a floor footstep's sole keeps
    :data:`~walkgen.planner.terrain.EDGE_CLEARANCE` from every tread. On flat ground (no treads) every
    footstep is on the floor: a replan cannot make a tread the robot was not planned on."""
    g = dae.gait
    for k, fs in enumerate(g.footsteps, start=1):
        refusal = tread_refusal(fs, boxes, g.sole_size)
        if refusal is not None:
            why, excess = refusal
            raise UnreachableStepError(f"{_label(dae, k)} {why}", step=k, excess=excess)


def tread_refusal(fs, boxes: list, sole_size: tuple, inset: float = 0.0) -> tuple[str, float] | None:
    """Why footstep ``fs`` does not stand on the terrain ``boxes`` (:func:`check_treads`'s rule), and by
    how much [m]; None if it does. ``inset`` [m]: a raised sole must lie this far inside its tread."""
    if not boxes:
        if abs(fs.z) > 1e-9:
            return (f"would land {fs.z:.3f} m above the ground, but the plan was made on flat ground (no tread "
                    f"there): give z = 0", abs(fs.z))
        return None
    sole = sole_polygon(np.array([fs.x, fs.y, fs.z, fs.yaw]), sole_size)
    if fs.z > 0.0:
        inside = [b for b in boxes if abs(b.top - fs.z) < 1e-9]
        depth = [_inside_by(sole, b.corners_xy()) - inset for b in inside]
        if not depth or max(depth) < 0.0:
            off = -max(depth) if depth else float("inf")
            under = float(ground_height(np.array([[fs.x, fs.y]]), boxes)[0])
            there = f"; the ground there is {under:.3f} m high" if abs(under - fs.z) > 1e-9 else ""
            return (f"would land off its {fs.z:.3f} m tread"
                    + (f" by {off * 1e3:.1f} mm" if depth else " (no tread of that height)") + there,
                    off if depth else 0.0)
        return None
    for b in boxes:
        d = polygon_distance(sole, b.corners_xy())
        if d < EDGE_CLEARANCE:
            return (f"would land {d:.3f} m from the {b.top:.3f} m tread (a floor sole keeps {EDGE_CLEARANCE:.3f} m "
                    f"from it)", EDGE_CLEARANCE - d)
    return None


def onto_terrain(fs, direction: np.ndarray, boxes: list, sole_size: tuple, reach: float, inset: float,
                 back: float = 0.0):
    """Footstep ``fs`` (a place the capture rule chose, moved along ``direction``, a unit (x, y)
    vector) put on the terrain ``boxes`` by :func:`check_treads`'s rule, taking the height of what it
    then stands on: the nearest place within ``reach`` [m] that is not behind it along ``direction``
    and lies inside a tread by ``inset`` [m] (at the tread's top) or on the floor clear of every
    tread; if there is none, the nearest such place at most ``back`` [m] behind it. ``fs`` itself if
    it stands already; None if no place qualifies. A tread's places are a convex polygon (every sole
    corner inside every edge, each a half-plane in the sole's position): the nearest point of it is
    the nearest feasible one of the place itself, its projections on each edge and the edges'
    intersections. The floor's are searched along ``direction`` every :data:`TERRAIN_SEARCH_STEP`."""
    if tread_refusal(fs, boxes, sole_size) is None:
        return fs
    from scipy.spatial import ConvexHull

    u = np.asarray(direction, dtype=float)[:2]
    w = np.array([fs.x, fs.y])
    offsets = sole_polygon(np.array([fs.x, fs.y, fs.z, fs.yaw]), sole_size) - w  # the corners about the place

    def nearest_on(box, behind):
        eq = ConvexHull(box.corners_xy()).equations  # n . p + c <= 0 inside
        A = np.vstack([eq[:, :2], -u])  # every corner inside every edge by inset; not more than behind back
        b = np.r_[-(eq[:, 2] + inset + np.max(offsets @ eq[:, :2].T, axis=0)), behind - u @ w]
        points = [w] + [w - (a @ w - bi) / (a @ a) * a for a, bi in zip(A, b)]
        for i in range(len(A)):
            for j in range(i + 1, len(A)):
                M = np.array([A[i], A[j]])
                if abs(np.linalg.det(M)) > 1e-12:
                    points.append(np.linalg.solve(M, [b[i], b[j]]))
        ok = [p for p in points if np.all(A @ p <= b + 1e-12) and np.hypot(*(p - w)) <= reach + 1e-12]
        return min(((float(np.hypot(*(p - w))), tuple(p)) for p in ok), default=None)

    def floor_at(ds):
        for d in ds:
            floor = dataclasses.replace(fs, x=float(fs.x + d * u[0]), y=float(fs.y + d * u[1]), z=0.0)
            if tread_refusal(floor, boxes, sole_size) is None:
                return abs(float(d)), floor
        return None

    step = TERRAIN_SEARCH_STEP
    for behind, floors in ((0.0, np.arange(0.0, reach + 1e-12, step)), (back, -np.arange(step, back + 1e-12, step))):
        found = [(c[0], c[1], b.top) for b in boxes if (c := nearest_on(b, behind)) is not None]
        tread = min(found) if found else None
        floor = floor_at(floors)
        if floor is not None and (tread is None or floor[0] <= tread[0]):
            return floor[1]
        if tread is not None:
            (x, y), top = tread[1], tread[2]
            return dataclasses.replace(fs, x=float(x), y=float(y), z=float(top))
    return None


def _inside_by(points: np.ndarray, polygon: np.ndarray) -> float:
    """Smallest distance [m] of ``points`` (n, 2) inside the convex ``polygon`` (m, 2) (< 0: outside)."""
    # lazy: scipy is loaded only by the code that needs it
    from scipy.spatial import ConvexHull

    eq = ConvexHull(polygon).equations  # n . p + d <= 0 inside
    return float(np.min(-(points @ eq[:, :2].T + eq[:, 2])))


# ---------------------------------------------------------------------- legs
#: [m] smallest distance between a link of one leg and a link of the other (their URDF collision
#: geometries, as convex hulls) along a replanned walk whose footsteps the capture rule moved
LEG_CLEARANCE = 0.002
_LEGS: dict = {}


def leg_geometry(robot):
    """(GeometryModel, GeometryData, [(left object, right object)]) of the legs' collision geometries
    (the URDF's, each mesh as its convex hull: coal's GJK distance), one pair per link of the left
    leg (the joints between its sole and the free-flyer) and link of the right; pairs already
    within :data:`LEG_CLEARANCE` at the standing posture (links that touch by design) are left out.
    None for a robot without a URDF or without collision geometry on both legs. Built once per robot."""
    key = (robot.name, str(getattr(robot.urdf, "urdf", "")))
    if key in _LEGS:
        return _LEGS[key]
    out = None
    if robot.urdf is not None:
        # lazy: coal is loaded only by the code that needs it
        import coal

        model = robot.model
        try:
            geom = pin.buildGeomFromUrdf(model, str(robot.urdf.urdf), pin.COLLISION,
                                         package_dirs=[str(d) for d in robot.urdf.package_dirs])
        except (RuntimeError, ValueError):
            geom = None
        if geom is not None:
            def chain(side):
                j, joints = model.frames[robot.frame_id(robot.sole_frames[side])].parentJoint, set()
                while j > 0:
                    joints.add(j)
                    j = model.parents[j]
                return joints

            sides = list(robot.sole_frames)
            chains = [chain(side) for side in sides]
            legs = [chains[0] - chains[1], chains[1] - chains[0]]  # less the joints both share (the base's)
            objects = [[i for i, o in enumerate(geom.geometryObjects) if o.parentJoint in leg] for leg in legs]
            for o in geom.geometryObjects:
                turn = collada_up_rotation(o.meshPath)
                if turn is not None:  # coal reads a COLLADA mesh's vertices as they are, whatever its up axis
                    o.placement = o.placement * pin.SE3(turn, np.zeros(3))
                if isinstance(o.geometry, coal.BVHModelBase):
                    o.geometry.buildConvexRepresentation(False)
                    o.geometry = o.geometry.convex
            for i in objects[0]:
                for j in objects[1]:
                    geom.addCollisionPair(pin.CollisionPair(i, j))
            if len(geom.collisionPairs):
                gdata = pin.GeometryData(geom)
                data = model.createData()
                pin.updateGeometryPlacements(model, data, geom, gdata, robot.q_neutral)
                pin.computeDistances(geom, gdata)
                keep = [(p.first, p.second) for p, r in zip(geom.collisionPairs, gdata.distanceResults)
                        if r.min_distance >= LEG_CLEARANCE]
                geom.removeAllCollisionPairs()
                for a, b in keep:
                    geom.addCollisionPair(pin.CollisionPair(a, b))
                if keep:
                    out = (geom, pin.GeometryData(geom), keep)
    _LEGS[key] = out
    return out


#: rotations taking a COLLADA file's coordinates to z up, by its ``<up_axis>`` (the COLLADA spec's, as
#: ROS's viewers apply it: Y_UP (x, y, z) -> (x, -z, y), X_UP (x, y, z) -> (-z, y, x))
COLLADA_UP = {"Y_UP": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
              "X_UP": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])}


def collada_up_rotation(path: str) -> np.ndarray | None:
    """The rotation (3, 3) from a COLLADA (``.dae``) mesh's coordinates to the link's, for a file whose
    ``<up_axis>`` is not Z_UP (:data:`COLLADA_UP`); None for a Z_UP file (the URDF's own convention)
    or any other mesh. coal (through assimp) keeps the file's coordinates: iCub's Y_UP feet were read
    turned 90 degrees, across the robot, 41 mm apart standing instead of 75, and an outward push's
    capture step was refused as bringing the legs together."""
    if not str(path).lower().endswith(".dae"):
        return None
    try:
        with open(path, "rb") as f:
            head = f.read(8192).decode("utf-8", "replace")
    except OSError:
        return None
    found = re.search(r"<up_axis>\s*([XYZ]_UP)\s*</up_axis>", head)
    return None if found is None else COLLADA_UP.get(found.group(1))


def check_leg_clearance(robot, t: np.ndarray, q: np.ndarray, what: str = "the walk", step: int = 0) -> None:
    """Refuse a motion (configurations ``q`` (T, nq) at times ``t``) in which a link of one leg
    comes within :data:`LEG_CLEARANCE` of a link of the other (:func:`leg_geometry`)."""
    legs = leg_geometry(robot)
    if legs is None:
        return
    geom, gdata, pairs = legs
    model = robot.model
    data = model.createData()
    for k in range(len(q)):
        pin.updateGeometryPlacements(model, data, geom, gdata, q[k])
        pin.computeDistances(geom, gdata)
        d = np.array([r.min_distance for r in gdata.distanceResults])
        worst = int(np.argmin(d))
        if d[worst] < LEG_CLEARANCE:
            a, b = (geom.geometryObjects[i].name for i in pairs[worst])
            raise UnreachableStepError(
                f"{what} brings the legs together: at t = {t[k]:.3f} s {a} and {b} are {d[worst] * 1e3:.1f} mm "
                f"apart (they need {LEG_CLEARANCE * 1e3:.0f} mm)", step=step, excess=float(LEG_CLEARANCE - d[worst]))


# ---------------------------------------------------------------------- turn
def hip_yaw_joints(dae: DaeSystem) -> dict:
    """side -> (q index, axis sign, lower, upper) of each leg's hip-yaw joint (finite range), or {}."""
    model, robot = dae.model, dae.robot
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q_neutral)
    out = {}
    for side, frame in robot.sole_frames.items():
        j = model.frames[robot.frame_id(frame)].parentJoint
        best = None
        while j > 0:
            joint = model.joints[j]
            if joint.nv == 1 and joint.idx_v >= 6:
                J = pin.computeJointJacobian(model, data, robot.q_neutral, j)
                axis = J[3:6, joint.idx_v]
                if np.linalg.norm(axis) > 0.5 and (best is None or abs(axis[2]) > abs(best[1])):
                    best = (joint.idx_q, float(axis[2]))
            j = model.parents[j]
        if best is None or abs(best[1]) < 0.9:
            continue
        lo, hi = float(model.lowerPositionLimit[best[0]]), float(model.upperPositionLimit[best[0]])
        if np.isfinite(lo) and np.isfinite(hi) and hi - lo < 2 * np.pi and abs(lo) < 1e10:
            out[side] = (best[0], float(np.sign(best[1])), lo, hi)
    return out


def check_turn(dae: DaeSystem, t: np.ndarray) -> None:
    """3D robots: each foot's yaw relative to the base stays within its hip-yaw range."""
    if dae.robot.planar:
        return
    g = dae.gait
    joints = hip_yaw_joints(dae)
    base = g.base_yaw(t).pos[:, 0]
    for side, (iq, sign, lo, hi) in joints.items():
        q0 = float(dae.robot.q_neutral[iq])
        need = q0 + sign * (g.sole_yaw(side, t).pos[:, 0] - base)
        excess = np.maximum(need - (hi - TURN_MARGIN), (lo + TURN_MARGIN) - need)
        bad = np.flatnonzero(excess > 1e-9)
        if bad.size:
            k = int(bad[np.argmax(excess[bad])])
            step = _responsible_step(g, float(t[k]))
            raise UnreachableStepError(
                f"{_label(dae, step) if step else 'the standing pose'} turns the {side} foot "
                f"{need[k] - q0:+.3f} rad from the base (the soles' mean yaw) at t = {t[k]:.2f} s, beyond the "
                f"{side} hip's yaw range [{lo:.3f}, {hi:.3f}] rad ({TURN_MARGIN} rad kept) by {excess[k]:.3f} rad; "
                f"turn in smaller steps", step=step, excess=float(excess[k]))


# ---------------------------------------------------------------------- reach and knee
_LEG_LIMITS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def leg_limits(dae: DaeSystem) -> dict:
    """side -> (shortest, longest) usable hip-ankle distance [m] (computed once per DaeSystem:
    the reach and the pendulum checks both ask)."""
    if dae not in _LEG_LIMITS:
        _LEG_LIMITS[dae] = _leg_limits(dae)
    return dict(_LEG_LIMITS[dae])


def _leg_limits(dae: DaeSystem) -> dict:
    """side -> (d_min, d_max): d_min is the hip-ankle distance with the knee flexed to its flexion
    limit less :data:`TURN_MARGIN` (at most pi from straight; :data:`KNEE_FLEX_MAX` without a limit),
    the other joints at the standing posture. Which bound is the flexion limit is the model's
    (:class:`~walkgen.models.conventions.KneeFlexion`): a knee may flex towards negative angles."""
    model, robot = dae.model, dae.robot
    data = model.createData()
    out = {}
    for side in robot.sole_frames:
        knee = robot.knees[side]
        flex = KNEE_FLEX_MAX if not np.isfinite(knee.max_flexion) else min(knee.max_flexion - TURN_MARGIN, np.pi)
        q = robot.q_neutral.copy()
        q[model.joints[model.getJointId(knee.joint)].idx_q] = knee.straight + knee.direction * flex
        pin.framesForwardKinematics(model, data, q)
        hip = data.oMf[robot.frame_id(robot.hip_frames[side])].translation
        ankle = data.oMf[robot.frame_id(robot.ankle_frames[side])].translation
        out[side] = (float(np.linalg.norm(hip - ankle)), REACH_MARGIN * robot.leg_reach)
    return out


def check_reach(dae: DaeSystem, t: np.ndarray) -> None:
    """Raise :class:`UnreachableStepError` naming the first footstep the legs cannot make."""
    hips, ankles = dae.hip_ankle_targets(t)
    limits = leg_limits(dae)
    planar = dae.robot.planar
    sides = list(hips)
    centre, lo, hi, vertical = {}, {}, {}, {}
    for side in sides:
        d = ankles[side] - hips[side]  # from the hip (base at the origin) to the ankle
        d_min, d_max = limits[side]
        rest2 = d[:, 2] ** 2 + (d[:, 1] ** 2 if planar else 0.0)  # what the free base cannot change
        vertical[side] = np.sqrt(rest2) - d_max
        hi[side] = np.sqrt(np.maximum(d_max**2 - rest2, 0.0))
        lo[side] = np.sqrt(np.maximum(d_min**2 - rest2, 0.0))
        centre[side] = d[:, 0] if planar else d[:, :2]
    a, b = sides
    too_long = np.maximum(np.maximum(vertical[a], vertical[b]), 0.0)
    if planar:
        # |x - c| in [lo, hi] for each leg: two segments each; the smallest gap over the four pairs.
        segs = {s: [(centre[s] - hi[s], centre[s] - lo[s]), (centre[s] + lo[s], centre[s] + hi[s])] for s in sides}
        gap = np.full(t.size, np.inf)
        for sa in segs[a]:
            for sb in segs[b]:
                gap = np.minimum(gap, np.maximum(sa[0], sb[0]) - np.minimum(sa[1], sb[1]))
        disc_gap = np.maximum(centre[a] - hi[a], centre[b] - hi[b]) - np.minimum(centre[a] + hi[a], centre[b] + hi[b])
        too_long = np.maximum(too_long, disc_gap)
        too_short = np.where(disc_gap > 0, 0.0, np.maximum(gap, 0.0))
    else:
        D = np.linalg.norm(centre[a] - centre[b], axis=1)
        too_long = np.maximum(too_long, D - hi[a] - hi[b])
        too_short = np.maximum(np.maximum(lo[a] - hi[b] - D, lo[b] - hi[a] - D), 0.0)
    for excess, kind in ((too_long, "long"), (too_short, "short")):
        bad = np.flatnonzero(excess > 1e-9)
        if bad.size:
            _refuse(dae, t, excess, bad, kind)


def _refuse(dae: DaeSystem, t: np.ndarray, excess: np.ndarray, bad: np.ndarray, kind: str) -> None:
    g = dae.gait
    step, k = _first_step_worst_node(g, t, bad, excess)
    worst = float(excess[k])
    phase = g.support_phase_at(float(t[k]))
    reach = f"legs reach {dae.robot.leg_reach:.3f} m, {REACH_MARGIN:.0%} usable"
    height = float(g.base_height(np.array([t[k]])).pos[0, 0])
    if step == 0:
        raise UnreachableStepError(
            f"the base height {height:.3f} m is out of the legs' reach by {worst:.3f} m at t = {t[k]:.2f} s "
            f"({reach})", step=0, excess=worst)
    if kind == "long":
        raise UnreachableStepError(
            f"{_label(dae, step)} is out of reach by {worst:.3f} m (it must be at least that much shorter or "
            f"lower): at t = {t[k]:.2f} s ({phase.kind} support) no base position lets both legs reach their "
            f"feet at base height {height:.3f} m ({reach}); shorten the step or lower the base",
            step=step, excess=worst)
    raise UnreachableStepError(
        f"{_label(dae, step)} needs a rise the knee cannot make: at t = {t[k]:.2f} s ({phase.kind} support) a foot "
        f"comes {worst:.3f} m too close to its hip for the knee's flexion limit at base height {height:.3f} m; "
        f"lower the foot lift or the step, or raise the base", step=step, excess=worst)


def _first_step_worst_node(gait, t: np.ndarray, bad: np.ndarray, badness: np.ndarray) -> tuple[int, int]:
    """Among the nodes ``bad`` (increasing), the first footstep in trouble
    (:func:`_responsible_step`) and its worst node, where ``badness`` is largest."""
    steps = np.array([_responsible_step(gait, float(tt)) for tt in t[bad]])
    same = bad[steps == steps[0]]
    return int(steps[0]), int(same[np.argmax(badness[same])])


def _responsible_step(gait, t: float) -> int:
    """The footstep that swings at t, or else the last footstep that landed before t (0: none yet)."""
    step = 0
    for ph in gait.phases:
        if ph.kind == "single" and ph.t0 - 1e-9 <= t:
            step = ph.step
    return step


def check_pendulum(dae: DaeSystem, t: np.ndarray, chi: np.ndarray) -> None:
    """Refuse a walk whose pendulum base trajectory ``chi`` (T, n_i) takes a leg out of reach."""
    hips, ankles = dae.hip_ankle_targets(t)
    limits = leg_limits(dae)
    n = chi.shape[1]
    excess = np.full(t.size, -np.inf)
    fold = np.full(t.size, -np.inf)
    for side in hips:
        d = ankles[side] - hips[side]
        d[:, :n] -= chi
        dist = np.linalg.norm(d, axis=1)
        excess = np.maximum(excess, dist - PENDULUM_REACH * dae.robot.leg_reach)
        fold = np.maximum(fold, limits[side][0] - dist)
    g = dae.gait
    bad = np.flatnonzero(fold > 0.0)
    if bad.size and not np.any(excess[: bad[0] + 1] > 0.0):
        step, k = _first_step_worst_node(g, t, bad, fold)
        raise UnreachableStepError(
            f"{_label(dae, step) if step else 'the walk'} needs a rise the knee cannot make: with the base where "
            f"the ZMP puts it (x = {chi[k, 0]:.3f} m at t = {t[k]:.2f} s, linear inverted pendulum estimate) a "
            f"foot comes {fold[k]:.3f} m closer to its hip than the knee's flexion limit allows; lower the "
            f"foot lift or the tread, or raise the base", step=step, excess=float(fold[k]))
    bad = np.flatnonzero(excess > 0.0)
    if not bad.size:
        return
    step, k = _first_step_worst_node(g, t, bad, excess)
    phase = g.support_phase_at(float(t[k]))
    raise UnreachableStepError(
        f"{_label(dae, step) if step else 'the walk'} is too long for its timing by about {excess[k] * 1e3:.1f} mm: "
        f"to keep the ZMP on its course the base must be at x = {chi[k, 0]:.3f} m at t = {t[k]:.2f} s "
        f"({phase.kind} support), where a leg falls {excess[k] * 1e3:.1f} mm short of its foot (linear inverted "
        f"pendulum estimate); shorten the step, lengthen its single support or lower the base",
        step=step, excess=float(excess[k]))


def check_ground_force(dae: DaeSystem, t: np.ndarray, centres: np.ndarray) -> None:
    """Refuse a motion whose vertical ground force drops below :data:`MIN_GROUND_FORCE` of the
    weight; ``centres`` (T, nb, 3) are the bodies' centres of mass at every node
    (:meth:`walkgen.planner.discrete.BodySet.centres`)."""
    # here, not at the top: an import cycle (planner -> planner.api -> planner.feasibility)
    from walkgen.planner.discrete import BodySet, mirrored

    bodies = BodySet.of(dae.model)
    com = centres[..., 2]  # (T, nb) heights of the bodies' centres of mass
    zp = mirrored(com)
    h = float(t[1] - t[0])
    fz = np.sum(bodies.mass * ((zp[2:] - 2 * zp[1:-1] + zp[:-2]) / h**2 + GRAVITY), axis=1)
    weight = float(np.sum(bodies.mass) * GRAVITY)
    bad = np.flatnonzero(fz < MIN_GROUND_FORCE * weight)
    if not bad.size:
        return
    g = dae.gait
    step, k = _first_step_worst_node(g, t, bad, -fz)
    raise UnreachableStepError(
        f"{_label(dae, step) if step else 'the walk'} needs the ground to pull: its vertical ground force drops "
        f"to {fz[k]:.0f} N at t = {t[k]:.2f} s, below {MIN_GROUND_FORCE:.0%} of the weight ({weight:.0f} N) by "
        f"{MIN_GROUND_FORCE * weight - fz[k]:.0f} N, as the feet and the base accelerate; lift the foot less or "
        f"give the step more time", step=step, excess=float(MIN_GROUND_FORCE * weight - fz[k]))


def name_the_stall(dae: DaeSystem, exc) -> ConvergenceError:
    """Newton stalled on a walk the checks before solving let through (``exc``: the solver's
    :class:`~walkgen.errors.ConvergenceError`, its ``at`` the time of its largest ZMP error): the same
    error, naming the footstep then swinging (or the last one landed) and what to change. Still a
    solver's failure (exit 1), not a refusal: no check showed the walk cannot be walked."""
    if exc.at is None:
        return exc
    step = _responsible_step(dae.gait, float(exc.at))
    if not step:
        return exc
    phase = dae.gait.support_phase_at(float(exc.at))
    return ConvergenceError(
        f"{exc}, in the {phase.kind} support of {_label(dae, step)}: Newton could not bring the ZMP onto its "
        f"course there; shorten that step or raise it less, or lengthen its single support", exc.iterations,
        exc.residual, exc.reach, exc.at)


def refuse_blocked_by_reach(dae: DaeSystem, exc) -> None:
    """Newton stalled because every shorter step it tried took a leg out of reach
    (``exc``: the solver's :class:`~walkgen.errors.ConvergenceError` with ``reach`` set): the
    walk asks the base to be where the legs cannot follow. Refuse it as an input error, naming
    the footstep at the node that blocked the solver."""
    t_block, cause = exc.reach
    step = _responsible_step(dae.gait, float(t_block))
    raise UnreachableStepError(
        f"{_label(dae, step) if step else 'the walk'} is too long for its timing: the ZMP's course needs the base "
        f"where the legs cannot follow (at t = {t_block:.2f} s {cause}; the solver stalled at iteration "
        f"{exc.iterations} with the ZMP {exc.residual:.3f} m off its course); shorten the step, lengthen its "
        f"single support or lower the base", step=step, excess=float(exc.residual))
