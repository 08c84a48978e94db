"""Terrain for the MuJoCo replay: tread boxes added to a model's spec, beside its floor plane.

A plan's ``plan.json`` lists the terrain as boxes (:mod:`walkgen.planner.terrain`): the floor,
which every model already has as a plane at z = 0, and one box per raised tread. Each tread
becomes a static box geom of the world body, named ``terrain_<name>``, with the floor's contact
settings (:class:`walkgen.models.mjcf.ContactParams`), so the feet stand on it as on the floor
and any other link touching it is seen as a link on the ground.
"""

from __future__ import annotations

import math

from walkgen.models.mjcf import ContactParams

#: Prefix of the names of terrain geoms.
TERRAIN_PREFIX = "terrain_"


def tread_boxes(boxes) -> list:
    """The boxes of a plan.json ``terrain`` (dicts or :class:`~walkgen.planner.terrain.Box`) that
    are not the floor."""
    from walkgen.planner.terrain import Box

    out = [b if isinstance(b, Box) else Box.from_dict(b) for b in boxes]
    return [b for b in out if b.name != "floor"]


def add_terrain(spec, boxes, contact: ContactParams | None = None) -> list[str]:
    """Add the tread boxes (not the floor) to the ``mujoco.MjSpec`` ``spec``; returns their geom names."""
    import mujoco

    c = contact or ContactParams()
    names = []
    for box in tread_boxes(boxes):
        geom = spec.worldbody.add_geom()
        geom.name = f"{TERRAIN_PREFIX}{box.name}"
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = list(box.half_size)
        geom.pos = list(box.center)
        geom.quat = [math.cos(box.yaw / 2), 0.0, 0.0, math.sin(box.yaw / 2)]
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
