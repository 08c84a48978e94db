"""Terrain: tread boxes (:class:`Box`) and their footprint geometry, and the MuJoCo geoms made of them.

A plan's ``plan.json`` lists the terrain as boxes (made by :mod:`walkgen.planner.terrain`): the floor,
which every model already has as a plane at z = 0, and one box per raised tread. Each tread
becomes a static box geom of the world body, named ``terrain_<name>``, with the floor's contact
settings (:class:`walkgen.models.urdf_mujoco.ContactParams`), so the feet stand on it as on the floor
and any other link touching it is seen as a link on the ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from walkgen.geometry import xyzw_to_wxyz, yaw_quaternion
from walkgen.models.urdf_mujoco import ContactParams

#: Prefix of the names of terrain geoms.
TERRAIN_PREFIX = "terrain_"


@dataclass(frozen=True)
class Box:
    """An upright box: centre (x, y, z) [m], half sizes (along its own x, y, z) [m], yaw [rad]."""

    center: tuple
    half_size: tuple
    yaw: float = 0.0
    name: str = "tread"
    steps: tuple = ()  #: the footsteps (1-based) that stand on it

    @property
    def top(self) -> float:
        return float(self.center[2] + self.half_size[2])

    def corners_xy(self) -> np.ndarray:
        """The footprint's corners (4, 2), counter-clockwise."""
        return rectangle(np.array(self.center[:2]), self.yaw, 2 * self.half_size[0], 2 * self.half_size[1])

    def overlaps_xy(self, lo: np.ndarray, hi: np.ndarray) -> bool:
        """Whether the footprint meets the axis-aligned rectangle [lo, hi]."""
        c = self.corners_xy()
        return bool(np.all(c.max(axis=0) >= lo) and np.all(c.min(axis=0) <= hi)
                    and polygon_distance(c, np.array([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]])) == 0.0)

    def to_dict(self) -> dict:
        return {"name": self.name, "center": [float(v) for v in self.center],
                "half_size": [float(v) for v in self.half_size], "yaw": float(self.yaw), "top": self.top,
                "steps": list(self.steps)}

    @classmethod
    def from_dict(cls, d: dict) -> Box:
        return cls(tuple(d["center"]), tuple(d["half_size"]), float(d.get("yaw", 0.0)), d.get("name", "tread"),
                   tuple(d.get("steps", ())))


def rectangle(center: np.ndarray, yaw: float, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle centred at ``center``, its length along the heading ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    u, v = np.array([c, s]) * length / 2, np.array([-s, c]) * width / 2
    return np.array([center - u - v, center + u - v, center + u + v, center - u + v])


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points p (n, 2) to the segment a-b."""
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _separated(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex polygons (corners in order)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for e in edges:
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            if pa.max() < pb.min() or pb.max() < pa.min():
                return True
    return False


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two convex polygons (corners in order, (n, 2)); 0 if they overlap."""
    if not _separated(a, b):
        return 0.0
    d = np.inf
    for p, q in ((a, b), (b, a)):
        for i in range(len(q)):
            d = min(d, float(np.min(_segment_distance(p, q[i], q[(i + 1) % len(q)]))))
    return d


def polygon_penetration(a: np.ndarray, b: np.ndarray) -> float:
    """How deep two convex polygons overlap [m]: the smallest push along an edge normal that
    separates them (0 if they do not overlap)."""
    depth = np.inf
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for e in edges:
            n = np.array([-e[1], e[0]]) / max(np.linalg.norm(e), 1e-300)
            pa, pb = a @ n, b @ n
            overlap = min(pa.max() - pb.min(), pb.max() - pa.min())
            if overlap <= 0:
                return 0.0
            depth = min(depth, overlap)
    return float(depth)



def tread_boxes(boxes) -> list:
    """The boxes of a plan.json ``terrain`` (dicts or :class:`Box`) that are not the floor."""
    out = [b if isinstance(b, Box) else Box.from_dict(b) for b in boxes]
    return [b for b in out if b.name != "floor"]


def add_terrain(spec, boxes, contact: ContactParams | None = None) -> list[str]:
    """Add the tread boxes (not the floor) to the ``mujoco.MjSpec`` ``spec``; returns their geom names."""
    # lazy: MuJoCo is loaded only by the code that needs it
    import mujoco

    c = contact or ContactParams()
    names = []
    for box in tread_boxes(boxes):
        geom = spec.worldbody.add_geom()
        geom.name = f"{TERRAIN_PREFIX}{box.name}"
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = list(box.half_size)
        geom.pos = list(box.center)
        geom.quat = xyzw_to_wxyz(yaw_quaternion(box.yaw)).tolist()
        geom.contype, geom.conaffinity, geom.condim = 1, 1, c.condim
        geom.friction = [c.friction, c.torsional_friction, c.rolling_friction]
        geom.solref = [c.solref_timeconst, c.solref_dampratio]
        geom.solimp = list(c.solimp) + [0.5, 2.0]
        geom.rgba = [0.65, 0.6, 0.55, 1.0]
        names.append(geom.name)
    return names


def terrain_geom_ids(model) -> list[int]:
    """Ids of the terrain geoms of a compiled ``mujoco.MjModel``."""
    return [i for i in range(model.ngeom) if (model.geom(i).name or "").startswith(TERRAIN_PREFIX)]
