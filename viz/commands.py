"""Walks on command, seen from above: the commanded path and footsteps against the walked base path.

For a replay whose loop followed a command schedule (``validation.json``'s ``options.commands``
and ``command_changes``, :mod:`walkgen.validation.commanded`): the path the commands ask for
(the commanded twist integrated from the start, :meth:`~walkgen.planner.commands.CommandSchedule.path`),
the footsteps the loop commanded (the plan's, each replaced by the last regeneration that made
it: :func:`commanded_footsteps`), where each command change acted (the touchdown), and MuJoCo's
base path. One panel per replay (:func:`paths_figure`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.transforms import Affine2D

from walkgen.atomic import atomic_path
from walkgen.planner.commands import CommandSchedule
from walkgen.validation.commanded import base_yaw, path_point
from walkgen.viz.trace import Validation

FOOT_COLORS = {"left": "tab:blue", "right": "tab:red"}
DPI = 110


def commanded_footsteps(meta: dict, changes: list) -> list[dict]:
    """The footsteps the loop commanded: the plan's (``meta["footsteps"]``, step >= 1), each
    replaced by the last command change (``changes``, in order; those that were replanned) that
    regenerated it; a change that made fewer footsteps drops those after its last."""
    steps = {fs["step"]: fs for fs in meta.get("footsteps", ()) if fs.get("step", 0) >= 1}
    for ch in changes or ():
        if ch.get("outcome") != "replanned" or not ch.get("footsteps_after"):
            continue
        after = ch["footsteps_after"]
        last = after[-1]["step"]
        steps = {k: v for k, v in steps.items() if k <= last}
        steps.update({fs["step"]: fs for fs in after})
    return [steps[k] for k in sorted(steps)]


def _schedule(validation: Validation) -> CommandSchedule:
    option = (validation.summary.get("options") or {}).get("commands")
    if not option or option.get("duration") is None:
        raise ValueError("this validation followed no command schedule (validation.json's options.commands)")
    return CommandSchedule.from_input(option["command"], option["duration"], "validation.json")


def draw_paths(ax, table, validation: Validation, robot, title: str) -> None:
    """One panel (module docstring) on ``ax``: ``table`` the plan replayed (with its plan.json),
    ``validation`` its replay, ``robot`` the robot (its sole size)."""
    meta = table.meta or {}
    stand = float((meta.get("walk") or {}).get("stand_before", 0.0))
    schedule = _schedule(validation)
    path = schedule.path(np.arange(0.0, schedule.duration + 0.01, 0.01))
    ax.plot(path[:, 0], path[:, 1], "k--", lw=1.2, label="commanded path (the commands integrated)", zorder=3)
    L, W = robot.sole_length, robot.sole_width
    for fs in commanded_footsteps(meta, validation.summary.get("command_changes")):
        rect = Rectangle((-L / 2, -W / 2), L, W, fill=False, lw=0.8, ec=FOOT_COLORS.get(fs["foot"], "gray"),
                         transform=Affine2D().rotate(fs["yaw"]).translate(fs["x"], fs["y"]) + ax.transData, zorder=2)
        ax.add_patch(rect)
    for side, color in FOOT_COLORS.items():
        ax.plot([], [], color=color, lw=0.8, label=f"commanded footsteps ({side})")
    trace = validation.trace
    t = trace.t
    walking = t >= stand
    yaw = base_yaw(np.column_stack([np.asarray(trace.get(f"base_q{c}")) for c in "xyzw"]))[walking]
    offset = np.array([float(table.get("base_x")[0]), float(table.get("base_y")[0])])
    base = np.column_stack([np.asarray(trace.get("base_x")), np.asarray(trace.get("base_y"))])[walking]
    x, y = path_point(base, yaw, offset).T
    ax.plot(x, y, color="tab:orange", lw=1.6, label="walked (MuJoCo's base less its standing offset)", zorder=4)
    every = max(len(x) // 12, 1)
    ax.quiver(x[::every], y[::every], np.cos(yaw[::every]), np.sin(yaw[::every]), color="tab:orange",
              scale=25, width=0.004, zorder=5)
    lines = []
    for n, ch in enumerate(validation.summary.get("command_changes") or (), start=1):
        c = ch["command"]
        p = schedule.path([ch["command_time_s"]])[0]
        ax.plot(*p[:2], "ko", ms=4, zorder=6)
        ax.annotate(str(n), p[:2], textcoords="offset points", xytext=(4, -10), fontsize=8, weight="bold")
        lines.append(f"{n}: sent at {c['t']:g} s, stepped from {ch['command_time_s']:g} s: vx {c['vx']:g} m/s, "
                     f"vy {c['vy']:g} m/s, wz {c['wz']:g} rad/s ({ch['outcome']})")
    m = validation.summary.get("metrics") or {}
    status = "walked" if validation.walked else "fell"

    def errors(prefix: str) -> str:
        return (f"{m.get(prefix + '_path_rms_m', float('nan')) * 1e3:.0f} mm RMS, ends "
                f"{m.get(prefix + '_end_position_m', float('nan')) * 1e3:.0f} mm and "
                f"{round(float(np.degrees(m.get(prefix + '_end_heading_rad', float('nan')))), 1) + 0.0:.1f}° off")

    ax.set_title(f"{title}: {status}; walked path from the commands as sent: {errors('command')};\n"
                 f"as stepped (each from its touchdown): {errors('stepped')}", fontsize=8.5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("\n".join(["x [m]", *lines]), fontsize=8)
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.3)


def paths_figure(runs: list, path: str | Path) -> Path:
    """A PNG of one :func:`draw_paths` panel per ``(title, table, validation, robot)`` in ``runs``."""
    fig = Figure(figsize=(6.5 * len(runs), 5.5), dpi=DPI, layout="constrained")
    axes = fig.subplots(1, len(runs), squeeze=False)[0]
    for ax, (title, table, validation, robot) in zip(axes, runs):
        draw_paths(ax, table, validation, robot, title)
    axes[0].legend(loc="best", fontsize=7)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return path


# ---------------------------------------------------------------------- the recording
#: entity paths the recording draws for a walk on command (its summary's legend, as REPLAN_MARKERS)
COMMAND_MARKERS = (
    (("world/command",), "black arrow and text at the simulated base: the command in force (vx, vy along the "
     "base's heading, 1 s of it; wz in the text)", True),
    (("world/commanded/footsteps",), "thin outlined boxes: the footsteps the commands asked for, from each change's "
     "touchdown (blue left, red right)", True),
)
#: [s] interval of the command arrow's samples in the recording
ARROW_PERIOD = 0.1
ARROW_COLOR = (20, 20, 20, 255)


def log_commands(rec, validation: Validation, robot, stand_before: float, timeline: str) -> None:
    """The commands of a walk on command in a Rerun recording (:data:`COMMAND_MARKERS`): every
    :data:`ARROW_PERIOD`, an arrow and text at MuJoCo's base for the command in force then (as
    sent: the schedule at that time), an event when each command is sent and when its footsteps
    are regenerated (``command_changes``), and the regenerated footsteps from that touchdown."""
    # lazy: Rerun is loaded only by the code that needs it
    import rerun as rr

    # here, not at the top: an import cycle (viz.terrain -> viz -> viz.recording -> viz.commands)
    from walkgen.viz.terrain import FOOTSTEP_THICKNESS, yaw_quaternion

    option = (validation.summary.get("options") or {}).get("commands")
    if not option:
        return
    schedule = _schedule(validation)
    trace = validation.trace
    t = trace.t
    base = np.column_stack([np.asarray(trace.get(f"base_{a}")) for a in "xyz"])
    yaw = base_yaw(np.column_stack([np.asarray(trace.get(f"base_q{c}")) for c in "xyzw"]))

    def at(time: float) -> None:
        rec.set_time(timeline, duration=np.timedelta64(int(round(float(time) * 1e9)), "ns"))

    for n, c in enumerate(schedule.commands, start=1):
        at(c.t + stand_before)
        rec.log("events", rr.TextLog(f"{c.label(n)} sent"))
    step = max(int(round(ARROW_PERIOD / (t[1] - t[0]))), 1)
    for k in range(0, len(t), step):
        tau = t[k] - stand_before
        if tau < 0:
            continue
        c = schedule.commands[max(i for i, cc in enumerate(schedule.commands) if cc.t <= tau + 1e-9)]
        if tau >= schedule.duration:
            c = type(c)(c.t)  # the schedule has ended: stand
        cos, sin = np.cos(yaw[k]), np.sin(yaw[k])
        vector = [cos * c.vx - sin * c.vy, sin * c.vx + cos * c.vy, 0.0]
        at(t[k])
        rec.log("world/command", rr.Arrows3D(origins=[base[k]], vectors=[vector], colors=[ARROW_COLOR],
                                             labels=[f"vx {c.vx:g} m/s, vy {c.vy:g} m/s, wz {c.wz:g} rad/s"]))
    L, W = robot.sole_length, robot.sole_width
    for ch in validation.summary.get("command_changes") or ():
        at(ch["t_s"])
        c = ch["command"]
        first, last = ch["footsteps_after"][0]["step"], ch["footsteps_after"][-1]["step"]
        rec.log("events", rr.TextLog(f"at the touchdown t = {ch['t_s']:.3f} s: footsteps {first}-{last} "
                                     f"regenerated for vx {c['vx']:g}, "
                                     f"vy {c['vy']:g}, wz {c['wz']:g} ({ch['outcome']})",
                                     level=rr.TextLogLevel.INFO if ch["outcome"] == "replanned"
                                     else rr.TextLogLevel.WARN))
        steps = ch["footsteps_after"]
        rec.log("world/commanded/footsteps", rr.Boxes3D(
            centers=[[f["x"], f["y"], f.get("z", 0.0) + 3 * FOOTSTEP_THICKNESS] for f in steps],
            half_sizes=[[L / 2, W / 2, FOOTSTEP_THICKNESS / 2]] * len(steps),
            quaternions=[rr.Quaternion(xyzw=yaw_quaternion(f.get("yaw", 0.0))) for f in steps],
            colors=[(31, 119, 180, 160) if f["foot"] == "left" else (214, 39, 40, 160) for f in steps],
            labels=[f"commanded {f['step']} {f['foot']}" for f in steps]))
