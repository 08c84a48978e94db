"""The walk's terrain and footsteps in a Rerun recording, from the ``plan.json`` beside the plan.

``world/terrain``: the tread boxes (the floor is drawn by the scene itself); ``world/footsteps``:
every footstep's sole as a flat box at its pose (position, tread height, yaw), numbered, with an
arrow along its heading. Plans without ``plan.json`` (made elsewhere) get neither.
``world/replans/footsteps``: a validation that replanned in the loop (``validation.json``'s
``replans``) draws, from the time each replan took effect, the footsteps it planned (outlined),
and logs each replan (and each kept last plan) as an event.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from walkgen.geometry import yaw_quaternion
from walkgen.planner.terrain import Box

TREAD_COLOR = (201, 185, 163, 255)
FOOT_COLORS = {"left": (31, 119, 180, 255), "right": (214, 39, 40, 255)}
#: What :func:`log_terrain` draws, for a scene's summary (entity paths, what they show, only with a validation).
TERRAIN_MARKERS = (
    (("world/terrain",), "sand-coloured boxes: the raised treads the walk steps on, labelled with their height", False),
    (("world/footsteps",), "thin boxes with an arrow: every footstep's sole, the arrow its heading (blue left, red "
     "right; 'start' marks where each foot stands first)", False),
)
#: What :func:`log_replans` draws (only with a validation that replanned).
REPLAN_MARKERS = (
    (("world/replans/footsteps",), "outlined boxes: the footsteps of the last replan in the loop, from the time it "
     "took effect (blue left, red right)", True),
    (("world/replans/horizon",), "dark yellow line on the ground: the last replan's horizon, its desired ZMP from "
     "its junction to the end of its plan", True),
)
#: colour of a replan's horizon (the desired ZMP's yellow, darker)
HORIZON_COLOR = (170, 140, 0, 255)
#: [m] drawn thickness of a footstep's sole box.
FOOTSTEP_THICKNESS = 0.004


def log_terrain(rec, meta: dict, robot) -> None:
    """Log the tread boxes and every footstep's pose (static) from ``meta`` (plan.json)."""
    boxes = [Box.from_dict(b) for b in ((meta.get("terrain") or {}).get("boxes") or []) if b.get("name") != "floor"]
    if boxes:
        rec.log("world/terrain", rr.Boxes3D(centers=[b.center for b in boxes], half_sizes=[b.half_size for b in boxes],
                                            quaternions=[rr.Quaternion(xyzw=yaw_quaternion(b.yaw)) for b in boxes],
                                            colors=[TREAD_COLOR], fill_mode=rr.components.FillMode.Solid,
                                            labels=[f"{b.name} ({b.top:.2f} m)" for b in boxes]), static=True)
    steps = meta.get("footsteps") or []
    if not steps or not isinstance(steps[0], dict) or "foot" not in steps[0]:
        return
    L, W = robot.sole_length, robot.sole_width
    centers = [[f["x"], f["y"], f.get("z", 0.0) + FOOTSTEP_THICKNESS] for f in steps]
    half = [[L / 2, W / 2, FOOTSTEP_THICKNESS / 2]] * len(steps)
    rec.log("world/footsteps", rr.Boxes3D(centers=centers, half_sizes=half,
                                          quaternions=[rr.Quaternion(xyzw=yaw_quaternion(f.get("yaw", 0.0)))
                                                       for f in steps],
                                          colors=[FOOT_COLORS.get(f["foot"], (90, 90, 90, 255)) for f in steps],
                                          labels=[f"{f['step']} {f['foot']}" if f["step"] else f"start {f['foot']}"
                                                  for f in steps]), static=True)
    heading = [[0.5 * L * np.cos(f.get("yaw", 0.0)), 0.5 * L * np.sin(f.get("yaw", 0.0)), 0.0] for f in steps]
    rec.log("world/footsteps/heading", rr.Arrows3D(origins=centers, vectors=heading,
                                                   colors=[FOOT_COLORS.get(f["foot"], (90, 90, 90, 255))
                                                           for f in steps]),
            static=True)


def on_zmp_plane(points: np.ndarray, table) -> np.ndarray:
    """Raise ground points (T, 3) to the plan's ZMP plane (column ``zmp_ref_z``; stairs)."""
    plane = table.get("zmp_ref_z")
    if plane is not None:
        points = points.copy()
        points[:, 2] += plane
    return points


def log_replans(rec, replans: list, robot, timeline: str) -> None:
    """Each replan of the loop (``validation.json``'s ``replans``): from the time its plan took effect,
    its footsteps not yet landed as outlined boxes (``world/replans/footsteps``), and an event
    naming its reason and outcome (a warning when a failure kept the last plan)."""
    L, W = robot.sole_length, robot.sole_width
    for r in replans or ():
        t = r.get("effect_t_s") if r.get("outcome") == "replanned" else r.get("t_s")
        rec.set_time(timeline, duration=np.timedelta64(int(round(float(t) * 1e9)), "ns"))
        if r.get("outcome") != "replanned":
            # a band replan not adopted (it stepped no differently) or stale is the rule, not a failure
            level = rr.TextLogLevel.INFO if r.get("outcome") in ("not_adopted", "stale") else rr.TextLogLevel.WARN
            rec.log("events", rr.TextLog(f"replan at t = {r['t_s']:.3f} s ({r['reason']}) kept the last plan: "
                                         f"{r.get('message')}", level=level))
            continue
        steps = r.get("footsteps_after") or []
        moved = r.get("capture_step_moved_m")
        rec.log("events", rr.TextLog(f"replanned at t = {r['t_s']:.3f} s ({r['reason']}), in effect from {t:.3f} s"
                                     + ("" if not moved else ", next step moved by "
                                        + ", ".join(f"{x * 1e3:+.0f} mm" for x in moved))))
        course = r.get("horizon_zmp")
        if course:  # the horizon: the new plan's desired ZMP from its junction to its end
            rec.log("world/replans/horizon", rr.LineStrips3D(
                [[[x, y, z + 3 * FOOTSTEP_THICKNESS] for _, x, y, z in course]], colors=[HORIZON_COLOR], radii=[0.004],
                labels=[f"horizon of the replan at t = {r['t_s']:.2f} s"]))
        rec.log("world/replans/footsteps", rr.Boxes3D(
            centers=[[f["x"], f["y"], f.get("z", 0.0) + 2 * FOOTSTEP_THICKNESS] for f in steps],
            half_sizes=[[L / 2, W / 2, FOOTSTEP_THICKNESS]] * len(steps),
            quaternions=[rr.Quaternion(xyzw=yaw_quaternion(f.get("yaw", 0.0))) for f in steps],
            colors=[FOOT_COLORS.get(f["foot"], (90, 90, 90, 255)) for f in steps],
            labels=[f"replanned {f['step']} {f['foot']}" for f in steps]))
