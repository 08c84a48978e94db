"""Terrain of a walk: the floor plus one box per raised tread, and the geometry of soles above it.

The footsteps say where the treads are: a footstep with ``z > 0`` lands on a tread of that
height. Footsteps at the same height whose sole points are within :data:`TREAD_JOIN` of each
other (directly or through others) stand on the same tread. Each tread is one box, from the
floor (z = 0) up to the tread's height, under the whole tread: yawed like its footsteps (their
mean yaw), covering every sole on it with :data:`TREAD_PAD` to spare on each side. The floor is
the plane z = 0 (recorded as a thin box under it).

Soles are rectangles (length along the sole's x, width along y) centred at the sole point; the
swing clearance (:func:`swing_clearance`) is the smallest distance between the swinging sole and
any box along a swing, the boxes it lifts off from and lands on counted only while the sole is
below their top (standing on a tread is not touching its edge).
"""

from __future__ import annotations

import numpy as np

# The tread boxes and the polygon geometry are the models' (the MuJoCo terrain is built from them);
# the planner uses them under these names too.
from walkgen.models.terrain import (  # noqa: F401
    Box,
    polygon_distance,
    polygon_distances,
    polygon_penetration,
    rectangle,
    rectangles,
)

#: [m] footsteps at one height closer than this (sole point to sole point) share a tread.
TREAD_JOIN = 0.6
#: [m] a tread box reaches this far beyond every sole on it.
TREAD_PAD = 0.02
#: [m] the smallest distance a swinging sole keeps to every tread edge.
EDGE_CLEARANCE = 0.02
#: [m] half thickness of the floor slab recorded in plan.json (top at z = 0).
FLOOR_HALF_THICKNESS = 0.05
#: [m] half extent of the floor slab beyond the footsteps.
FLOOR_MARGIN = 2.0


def sole_polygon(pose: np.ndarray, sole_size: tuple) -> np.ndarray:
    """Footprint (4, 2) of a sole at pose (x, y, z, yaw)."""
    return rectangle(np.asarray(pose[:2], dtype=float), float(pose[3]), sole_size[0], sole_size[1])


def terrain_boxes(footsteps, sole_size: tuple) -> list[Box]:
    """One box per raised tread (module docstring), in the order of the first footstep on it."""
    raised = [(k, fs) for k, fs in enumerate(footsteps, start=1) if fs.z > 0.0]
    parent = list(range(len(raised)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, (_, a) in enumerate(raised):
        for j in range(i):
            b = raised[j][1]
            if abs(a.z - b.z) < 1e-9 and np.hypot(a.x - b.x, a.y - b.y) < TREAD_JOIN:
                parent[find(i)] = find(j)
    groups: dict[int, list] = {}
    for i, item in enumerate(raised):
        groups.setdefault(find(i), []).append(item)
    boxes = []
    for members in groups.values():
        yaws = np.array([fs.yaw for _, fs in members])
        yaw = float(np.arctan2(np.mean(np.sin(yaws)), np.mean(np.cos(yaws))))
        c, s = np.cos(yaw), np.sin(yaw)
        corners = np.vstack([sole_polygon(np.array([fs.x, fs.y, fs.z, fs.yaw]), sole_size) for _, fs in members])
        local = corners @ np.array([[c, -s], [s, c]])  # into the tread's axes
        lo, hi = local.min(axis=0) - TREAD_PAD, local.max(axis=0) + TREAD_PAD
        mid = 0.5 * (lo + hi)
        center = np.array([[c, -s], [s, c]]) @ mid
        z = members[0][1].z
        boxes.append(Box((float(center[0]), float(center[1]), z / 2), (float((hi - lo)[0] / 2), float((hi - lo)[1] / 2),
                                                                          z / 2), yaw, f"tread_{len(boxes) + 1}",
                         tuple(k for k, _ in members)))
    return boxes


def floor_box(footsteps, start_xy) -> Box:
    """The floor as a thin slab under z = 0 reaching :data:`FLOOR_MARGIN` beyond every footstep."""
    pts = np.array([[fs.x, fs.y] for fs in footsteps] + [list(p) for p in start_xy])
    lo, hi = pts.min(axis=0) - FLOOR_MARGIN, pts.max(axis=0) + FLOOR_MARGIN
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return Box((float(mid[0]), float(mid[1]), -FLOOR_HALF_THICKNESS), (float(half[0]), float(half[1]),
                                                                       FLOOR_HALF_THICKNESS), 0.0, "floor")


def swing_clearance(poses: np.ndarray, pose_from: np.ndarray, pose_to: np.ndarray, boxes, sole_size: tuple) -> float:
    """Smallest distance [m] from the swinging sole (poses (n, 4) along the swing) to the boxes.

    The tread the foot lifts off from and the one it lands on are ignored while the sole is at
    or above their top (the foot stands on them at the ends of the swing).
    """
    poses = np.asarray(poses, dtype=float)
    soles = rectangles(poses[:, :2], poses[:, 3], sole_size[0], sole_size[1])
    best = np.inf
    for box in boxes:
        corners = box.corners_xy()
        home = any(abs(p[2] - box.top) < 1e-9 and polygon_distance(sole_polygon(p, sole_size), corners) == 0.0
                   for p in (pose_from, pose_to))
        counted = poses[:, 2] < box.top - 1e-9 if home else np.ones(len(poses), dtype=bool)
        if not counted.any():
            continue
        d = polygon_distances(soles[counted], corners)
        above = poses[counted, 2] - box.top
        best = min(best, float(np.where(above >= 0, np.hypot(d, above), d).min()))
    return float(best)


def ground_height(xy: np.ndarray, boxes) -> np.ndarray:
    """Height [m] of the terrain under points xy (n, 2): the highest box top over each point, 0 elsewhere."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    out = np.zeros(len(xy))
    for box in boxes:
        if box.name == "floor":
            continue
        c, s = np.cos(box.yaw), np.sin(box.yaw)
        d = xy - np.array(box.center[:2])
        u, v = d @ np.array([c, s]), d @ np.array([-s, c])
        inside = (np.abs(u) <= box.half_size[0]) & (np.abs(v) <= box.half_size[1])
        out = np.where(inside, np.maximum(out, box.top), out)
    return out
