"""What the pictures draw, computed from the robot's Pinocchio model (never typed-in lengths).

A robot is drawn as straight segments (``docs/conventions.md``: each link is a straight segment with its
centre of mass at its middle and its joints at its ends):

- each body with mass is a segment from its joint to each child joint, or, for a body with no
  child joint (a foot), to the sole frames fixed to it;
- a body whose centre of mass sits at its own joint (the trunk: the base *is* its centre of
  mass) is extended beyond the joint by the same length, so the centre of mass is mid-segment;
- each sole is a segment of ``robot.sole_length`` along the sole frame's x axis, and the
  foot's support area a ``robot.sole_length`` x ``robot.sole_width`` rectangle on the ground.

Everything here is vectorised over the samples of a plan: arrays are (T, ...).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from walkgen.errors import PlanFileError
from walkgen.geometry import matrix_quaternion, pitch_angle, quaternion_rpy
from walkgen.models.description import SIDES
from walkgen.models.registry import robot_of_plan
from walkgen.models.robot import Robot
from walkgen.planner.discrete import BodySet
from walkgen.planner.kinematics import BatchKinematics

_EPS = 1e-9  # [m] below this, two points are the same point


@dataclass(frozen=True)
class Segment:
    """One straight piece of the drawing, between two model points."""

    name: str  #: e.g. "base_pitch", "l_knee", "left_sole"
    side: str | None  #: "left", "right" or None (trunk)
    start: tuple  #: ("joint", id) | ("frame", id) | ("mirror", joint id, child joint id)
    end: tuple


@dataclass(frozen=True)
class StickPose:
    """Positions of a robot's drawing over time."""

    segments: tuple  #: the :class:`Segment` list
    points: np.ndarray  #: (T, S, 2, 3) segment end points [m]
    joints: np.ndarray  #: (T, J, 3) joint origins of the bodies with mass [m]
    soles: dict  #: side -> (T, 3) sole-frame position [m]
    sole_rotations: dict  #: side -> (T, 3, 3) sole-frame orientation
    com: np.ndarray  #: (T, 3) centre of mass [m]

    def side(self, side: str | None) -> np.ndarray:
        """(T, k, 2, 3) end points of the segments of one side (None: trunk)."""
        idx = [i for i, s in enumerate(self.segments) if s.side == side]
        return self.points[:, idx]

    def sole_pitch(self, side: str) -> np.ndarray:
        """(T,) pitch of the sole frame about +y [rad]."""
        r = self.sole_rotations[side]
        return pitch_angle(r)

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corner (3,) of everything drawn over all samples [m]."""
        pts = self.points.reshape(-1, 3)
        return pts.min(axis=0), pts.max(axis=0)


def _side_of(robot: Robot, joint_id: int) -> str | None:
    """The one side whose sole frame hangs below ``joint_id``; None for bodies shared by both legs."""
    model = robot.model
    below = []
    for side in SIDES:
        j = model.frames[robot.frame_id(robot.sole_frames[side])].parentJoint
        while j > 0 and j != joint_id:
            j = model.parents[j]
        if j == joint_id:
            below.append(side)
    return below[0] if len(below) == 1 else None


def link_segments(robot: Robot) -> tuple[Segment, ...]:
    """The segments that draw ``robot``, read from its joint tree, inertias and sole frames."""
    model = robot.model
    sole_ids = {robot.frame_id(robot.sole_frames[s]): s for s in SIDES}
    segments = []
    for j in range(1, model.njoints):
        if model.inertias[j].mass <= 0:  # the massless links of the planar root chain
            continue
        side = _side_of(robot, j)
        name = model.names[j]
        children = [c for c in range(1, model.njoints) if model.parents[c] == j]
        ends = [("joint", c) for c in children]
        if not children:
            ends = [("frame", f) for f in sole_ids if model.frames[f].parentJoint == j]
        lever = model.inertias[j].lever
        seen = []
        for end in ends:
            offset = (model.jointPlacements[end[1]].translation if end[0] == "joint"
                      else model.frames[end[1]].placement.translation)
            if np.linalg.norm(offset) < _EPS or any(np.linalg.norm(offset - o) < _EPS for o in seen):
                continue
            seen.append(offset)
            segments.append(Segment(name, side, ("joint", j), end))
            # Centre of mass at the joint itself: the link extends as far on the other side.
            if end[0] == "joint" and np.linalg.norm(lever) < _EPS:
                segments.append(Segment(f"{name}_upper", side, ("joint", j), ("mirror", j, end[1])))
    for f, side in sole_ids.items():
        segments.append(Segment(f"{side}_sole", side, ("sole", f, -1), ("sole", f, +1)))
    return tuple(segments)


def _forward(robot: Robot, q: np.ndarray):
    """Forward kinematics of every sample of ``q`` (T, nq) at once
    (:class:`~walkgen.planner.kinematics.BatchKinematics`: Pinocchio's placements to round-off, far
    below what a figure or the recording's float32 shows): (the joints' placements (T, njoints, 4, 4),
    ``frames(ids)`` -> the frames' (T, len(ids), 4, 4), the centre of mass (T, 3))."""
    model = robot.model
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.shape[1] != model.nq:
        raise ValueError(f"configuration has {q.shape[1]} coordinates; robot {robot.name!r} has {model.nq}")
    joints, _ = BatchKinematics(model)(q, jacobians=False)  # data.oMi

    def frames(ids) -> np.ndarray:
        parents = [model.frames[f].parentJoint for f in ids]
        offsets = np.array([model.frames[f].placement.homogeneous for f in ids])
        return joints[:, parents] @ offsets

    bodies = BodySet.of(model)  # the bodies with mass, as the planner's ZMP counts them
    placed = joints[:, list(bodies.joint_ids)]
    centres = bodies.centres(placed[..., :3, 3], placed[..., :3, :3])
    return joints, frames, np.einsum("i,kij->kj", bodies.mass, centres) / bodies.mass.sum()


def stick_pose(robot: Robot, q: np.ndarray) -> StickPose:
    """Forward kinematics of every sample of ``q`` (T, nq) into drawable points."""
    model = robot.model
    segments = link_segments(robot)
    joints, frames, com = _forward(robot, q)
    mass_joints = [j for j in range(1, model.njoints) if model.inertias[j].mass > 0]
    sole_ids = {s: robot.frame_id(robot.sole_frames[s]) for s in SIDES}
    joint_pos = joints[..., :3, 3]
    placed = frames(list(sole_ids.values()))
    frame_pos = {f: placed[:, i, :3, 3] for i, f in enumerate(sole_ids.values())}
    frame_rot = {f: placed[:, i, :3, :3] for i, f in enumerate(sole_ids.values())}
    half = 0.5 * robot.sole_length

    def point(ref: tuple) -> np.ndarray:
        kind = ref[0]
        if kind == "joint":
            return joint_pos[:, ref[1]]
        if kind == "frame":
            return frame_pos[ref[1]]
        if kind == "mirror":
            return 2 * joint_pos[:, ref[1]] - joint_pos[:, ref[2]]
        f, sign = ref[1], ref[2]
        return frame_pos[f] + sign * half * frame_rot[f][:, :, 0]

    points = np.stack([np.stack([point(s.start), point(s.end)], axis=1) for s in segments], axis=1)
    return StickPose(segments=segments, points=points, joints=joint_pos[:, mass_joints],
                     soles={s: frame_pos[f] for s, f in sole_ids.items()},
                     sole_rotations={s: frame_rot[f] for s, f in sole_ids.items()}, com=com)


def support_rectangle(robot: Robot, center: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """(T, 4, 3) corners of a sole's support area on the ground (z = 0), counter-clockwise."""
    ex = rotation[:, :, 0].copy()
    ex[:, 2] = 0.0
    ex /= np.maximum(np.linalg.norm(ex, axis=1, keepdims=True), _EPS)
    ey = np.column_stack([-ex[:, 1], ex[:, 0], np.zeros(len(ex))])
    c = center.copy()
    c[:, 2] = 0.0
    a, b = 0.5 * robot.sole_length, 0.5 * robot.sole_width
    return np.stack([c + sx * a * ex + sy * b * ey for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))], axis=1)


def contacts(table, pose: StickPose, height_tol: float = 1e-4) -> dict:
    """side -> (T,) bool: the plan's contact flags, or (plans without them) sole on the ground."""
    out = {}
    for side in SIDES:
        flag = table.get(f"{side}_contact")
        out[side] = flag > 0.5 if flag is not None else pose.soles[side][:, 2] < height_tol
    return out


def support_interval(robot: Robot, pose: StickPose, contact: dict, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(T,) lower and upper x (``axis`` 0) or y (1) [m] of the support region (the contacting
    soles' hull along that axis)."""
    lo = np.full(len(pose.com), np.inf)
    hi = np.full(len(pose.com), -np.inf)
    for side in SIDES:
        corners = support_rectangle(robot, pose.soles[side], pose.sole_rotations[side])[:, :, axis]
        on = contact[side]
        lo = np.where(on, np.minimum(lo, corners.min(axis=1)), lo)
        hi = np.where(on, np.maximum(hi, corners.max(axis=1)), hi)
    none = ~np.isfinite(lo)
    lo[none], hi[none] = np.nan, np.nan
    return lo, hi


def robot_for_plan(table, robot=None) -> Robot:
    """The robot of a plan: ``robot`` (a :class:`Robot`, a name or a robot file) if given, else the
    one its ``plan.json`` names (:func:`walkgen.models.registry.robot_of_plan`).

    Raises :class:`~walkgen.errors.PlanFileError` if neither names a robot or if the plan lacks
    one of the robot's configuration columns.
    """
    if isinstance(robot, Robot):
        missing = [c for c in robot.coordinate_names if c not in table.columns]
        if missing:
            raise PlanFileError(f"plan {table.path!r} is missing column{'s' if len(missing) > 1 else ''} "
                                f"{', '.join(missing)} of robot {robot.name!r}")
        return robot
    return robot_of_plan(table, robot)


@dataclass(frozen=True)
class LinkPoses:
    """World placements of a robot's links (and what the 3D recording draws besides) over time."""

    links: tuple  #: link (body frame) names
    translations: np.ndarray  #: (T, L, 3) [m]
    quaternions: np.ndarray  #: (T, L, 4) orientation, x y z w
    soles: dict  #: side -> (T, 3) sole-frame position [m]
    sole_rotations: dict  #: side -> (T, 3, 3) sole-frame orientation
    com: np.ndarray  #: (T, 3) centre of mass [m]

    def link(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(T, 3) translation and (T, 4) quaternion (xyzw) of one link."""
        i = self.links.index(name)
        return self.translations[:, i], self.quaternions[:, i]

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corner (3,) of the link origins over all samples [m]."""
        pts = self.translations.reshape(-1, 3)
        return pts.min(axis=0), pts.max(axis=0)


def link_poses(robot: Robot, q: np.ndarray, links) -> LinkPoses:
    """Forward kinematics of every sample of ``q`` (T, nq): the placements of ``links`` (frames of
    the robot's model, e.g. the URDF's link names), the soles and the centre of mass (:func:`_forward`)."""
    links = tuple(links)
    _, frames, com = _forward(robot, q)
    H = frames([robot.frame_id(name) for name in links])
    soles = frames([robot.frame_id(robot.sole_frames[s]) for s in SIDES])
    quat = matrix_quaternion(H[..., :3, :3])  # x y z w
    return LinkPoses(links=links, translations=H[..., :3, 3].copy(), quaternions=quat,
                     soles={s: soles[:, i, :3, 3].copy() for i, s in enumerate(SIDES)},
                     sole_rotations={s: soles[:, i, :3, :3].copy() for i, s in enumerate(SIDES)}, com=com)


def base_rpy(table_or_trace) -> np.ndarray:
    """(T, 3) roll, pitch, yaw [rad] (Z-Y-X Euler angles) of a 3D plan's or trace's base quaternion
    (anything with ``get(column)``: a plan table, a trace, a dict of columns)."""
    return quaternion_rpy(np.column_stack([np.asarray(table_or_trace.get(f"base_q{c}"), float) for c in "xyzw"]))


def base_pitch(table_or_trace) -> np.ndarray:
    """(T,) base pitch about +y [rad]: the ``base_pitch`` column of a planar plan, or from a 3D
    plan's base quaternion."""
    pitch = table_or_trace.get("base_pitch")
    return np.asarray(pitch, float) if pitch is not None else base_rpy(table_or_trace)[:, 1]
