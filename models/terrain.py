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
    return rectangles(np.asarray(center, dtype=float)[None], np.array([yaw]), length, width)[0]


def rectangles(centers: np.ndarray, yaws: np.ndarray, length: float, width: float) -> np.ndarray:
    """Corners (n, 4, 2) of n rectangles centred at ``centers`` (n, 2), their lengths along the
    headings ``yaws`` (n,) [rad], counter-clockwise."""
    c, s = np.cos(yaws), np.sin(yaws)
    u = np.stack([c, s], axis=-1) * (length / 2)
    v = np.stack([-s, c], axis=-1) * (width / 2)
    centers = np.asarray(centers, dtype=float)
    return np.stack([centers - u - v, centers + u - v, centers + u + v, centers - u + v], axis=1)


def _edge_normals(polys: np.ndarray) -> np.ndarray:
    """Normals (..., k, 2) of the k edges of polygons (..., k, 2), unnormalised (a zero-length
    edge has a zero normal, which separates nothing)."""
    e = np.roll(polys, -1, axis=-2) - polys
    return np.stack([-e[..., 1], e[..., 0]], axis=-1)


def _separated_on(normals: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether polygons a (n, k, 2) and b (n, m, 2) are apart along any of ``normals`` (n, j, 2): (n,)."""
    pa = np.einsum("njd,nkd->njk", normals, a)
    pb = np.einsum("njd,nmd->njm", normals, b)
    return ((pa.max(axis=-1) < pb.min(axis=-1)) | (pb.max(axis=-1) < pa.min(axis=-1))).any(axis=-1)


def _point_segment_distances(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Smallest distance (n,) of the points p (n, P, 2) to the edges of the polygons poly (n, k, 2)."""
    a, ab = poly, np.roll(poly, -1, axis=-2) - poly  # segments a -> a + ab, (n, k, 2)
    ap = p[:, :, None, :] - a[:, None, :, :]  # (n, P, k, 2)
    t = np.clip(np.einsum("npkd,nkd->npk", ap, ab) / np.maximum(np.einsum("nkd,nkd->nk", ab, ab), 1e-300)[:, None],
                0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab[:, None], axis=-1).min(axis=(1, 2))


def polygon_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (n,) between convex polygons a (n, k, 2) and b (n, m, 2) or (m, 2) (corners in
    order), pair by pair; 0 where they overlap (separating-axis test on the edge normals of both)."""
    a = np.asarray(a, dtype=float)
    b = np.broadcast_to(np.asarray(b, dtype=float), (a.shape[0],) + np.shape(b)[-2:])
    apart = _separated_on(_edge_normals(a), a, b) | _separated_on(_edge_normals(b), a, b)
    out = np.zeros(a.shape[0])
    if apart.any():
        a, b = a[apart], b[apart]
        out[apart] = np.minimum(_point_segment_distances(a, b), _point_segment_distances(b, a))
    return out


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two convex polygons (corners in order, (n, 2)); 0 if they overlap."""
    return float(polygon_distances(np.asarray(a, dtype=float)[None], b)[0])


def polygon_penetration(a: np.ndarray, b: np.ndarray) -> float:
    """How deep two convex polygons overlap [m]: the smallest push along an edge normal that
    separates them (0 if they do not overlap)."""
    depth = np.inf
    for poly in (a, b):
        for n in _edge_normals(poly):
            n = n / max(np.linalg.norm(n), 1e-300)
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
