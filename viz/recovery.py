"""A pushed walk, with and without replanning: where the feet stood, and the centre of mass and the DCM.

For each replay of the same pushed plan (e.g. the stabilizer alone, then with replanning in the
loop, ``validation.json``'s ``replans``), one column of two panels:

- from above (3D robots): the plan's footsteps (grey outlines), the footsteps the loop tracked in
  the end (each of the plan's replaced by the last adopted replan that moved it: coloured
  outlines), where MuJoCo's soles stood (filled, from the feet's normal forces), the simulated
  centre of mass's ground path and its divergent component of motion (DCM, ξ = c + ċ/ω), the push
  (a red arrow at the centre of mass when it starts) and the fall (a cross);
- along the push: the planned and the simulated centre of mass, the simulated DCM, the soles on the
  ground (shaded: the span of each sole in contact), the push's window, and each replan (a solid
  line where one took effect, dotted where the loop kept the plan it had).

A robot walks when its DCM stays over its feet: the pushed DCM runs out of the stance sole, and
only a step under it (the replanned footstep) brings it back (docs/replanning.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.transforms import Affine2D

from walkgen.atomic import atomic_path
from walkgen.errors import OutputError
from walkgen.models.description import SIDES
from walkgen.viz.commands import FOOT_COLORS, commanded_footsteps
from walkgen.viz.kinematics import stick_pose
from walkgen.viz.trace import Validation

DPI = 110
#: share of the robot's weight on a sole above which it is drawn as standing (MuJoCo's normal force)
STANDING_SHARE = 0.2
#: [s] a shorter stretch on a sole is not drawn as standing (a foot brushing the floor for a sample or
#: two; a landing that takes the weight early, 20 ms or more, is drawn)
MIN_STANCE = 0.02
G = 9.81
#: [m] the push arrow's length in the view from above (fixed: its impulse is written beside it)
PUSH_ARROW_M = 0.15
#: the legend's words for the soles: from above, where each stood; along the push, the span it covered
SOLES_LABEL = (f"a simulated sole on the ground (over {STANDING_SHARE:.0%} of the weight, {MIN_STANCE * 1e3:.0f} ms or "
               f"more):\nabove, where it stood; below, its span (blue left, red right)")
#: the figure's file formats, by the file's extension
FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}


def dcm(t: np.ndarray, com: np.ndarray, omega: float) -> np.ndarray:
    """ξ = c + ċ / ω [m] (T, 3), ċ by central differences of ``com`` (T, 3) over ``t`` [s]."""
    return com + np.gradient(com, t, axis=0) / omega


def stood(robot, validation: Validation, pose, until: int | None = None) -> list[tuple[str, np.ndarray, float, float,
                                                                                     float]]:
    """(side, the sole's mean position (3,), its mean yaw [rad], first and last time [s]) of each
    stretch of at least :data:`MIN_STANCE` a simulated sole carried more than
    :data:`STANDING_SHARE` of the weight, among the samples before ``until`` (a fall)."""
    t = validation.trace.t[:until]
    weight = robot.total_mass * G
    out = []
    for side in SIDES:
        on = np.asarray(validation.trace.get(f"fz_{side}"), float)[:until] > STANDING_SHARE * weight
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        for k0, k1 in zip(edges[::2], edges[1::2]):
            if t[k1 - 1] - t[k0] < MIN_STANCE:
                continue
            rot = pose.sole_rotations[side][k0:k1]
            yaw = float(np.mean(np.arctan2(rot[:, 1, 0], rot[:, 0, 0])))
            out.append((side, pose.soles[side][k0:k1].mean(axis=0), yaw, float(t[k0]), float(t[k1 - 1])))
    return out


def _rect(ax, x, y, yaw, L, W, **kw) -> None:
    ax.add_patch(Rectangle((-L / 2, -W / 2), L, W, transform=Affine2D().rotate(yaw).translate(x, y) + ax.transData,
                           **kw))


def _title(title: str, validation: Validation) -> str:
    """The panel's title: the replay and its outcome (validate's verdict in short)."""
    if not validation.walked and validation.fall_time is not None:
        return f"{title}: fell at t = {validation.fall_time:.2f} s"
    return f"{title}: {validation.outcome}"


def draw_recovery(axes, table, validation: Validation, robot, title: str) -> None:
    """The column of panels (module docstring) on ``axes`` (top view or None for a planar robot, along
    the push): ``table`` the plan replayed (with its plan.json), ``validation`` its replay."""
    top, along = axes
    meta = table.meta or {}
    trace = validation.trace
    t = trace.t
    pose = stick_pose(robot, trace.q(robot.coordinate_names))
    planned = stick_pose(robot, np.column_stack([table.columns[n] for n in robot.coordinate_names]))
    omega = float(np.sqrt(G / max(float(np.mean(planned.com[:, 2] - planned.soles["left"][:, 2])), 1e-3)))
    xi = dcm(t, pose.com, omega)
    push = validation.pushes()
    u = np.array([*push[0].unit(meta), 0.0]) if push else np.array([1.0, 0.0, 0.0])
    axis = "y" if abs(u[1]) > abs(u[0]) else "x"
    L, W = robot.sole_length, robot.sole_width
    replans = validation.summary.get("replans") or []
    fell = not validation.walked and validation.fall_time is not None
    k_fall = int(np.searchsorted(t, validation.fall_time)) if fell else len(t)
    stances = stood(robot, validation, pose, k_fall)  # drawn from above and along the push
    if top is not None:
        for fs in meta.get("footsteps", ()):
            _rect(top, fs["x"], fs["y"], fs.get("yaw", 0.0), L, W, fill=False, lw=0.8, ec="0.45", ls="--", zorder=4)
        top.plot([], [], color="0.55", ls="--", lw=0.8, label="planned footsteps")
        if any(r.get("outcome") == "replanned" for r in replans):
            for fs in commanded_footsteps(meta, replans):
                _rect(top, fs["x"], fs["y"], fs.get("yaw", 0.0), L, W, fill=False, lw=1.2,
                      ec=FOOT_COLORS.get(fs["foot"], "gray"), zorder=3)
            top.plot([], [], color="k", lw=1.2, label="footsteps the loop tracked (replanned; blue left, red right)")
        for side, p, yaw, _, _ in stances:
            _rect(top, p[0], p[1], yaw, L, W, fc=FOOT_COLORS[side], alpha=0.25, ec="none", zorder=1)
        top.fill([], [], fc="0.5", alpha=0.25, label=SOLES_LABEL)
        top.plot(pose.com[:k_fall, 0], pose.com[:k_fall, 1], color="tab:orange", lw=1.5, label="simulated CoM",
                 zorder=4)
        top.plot(xi[:k_fall, 0], xi[:k_fall, 1], color="tab:purple", lw=0.9, label="simulated DCM", zorder=4)
        for p in push:
            t0, _ = p.window(meta)
            k = min(int(np.searchsorted(t, t0)), len(t) - 1)
            c = pose.com[k]
            u2 = np.array(p.unit(meta))
            d = PUSH_ARROW_M * u2
            top.annotate("", xy=c[:2], xytext=c[:2] - d, arrowprops=dict(color="red", width=2, headwidth=7),
                         zorder=6)
            # beside the arrow's tail, across it: not on its shaft
            top.annotate(f"{p.params['impulse']:g} N·s", c[:2] - d, textcoords="offset points",
                         xytext=tuple(10 * np.array([-u2[1], u2[0]]) - 12 * u2), ha="center", va="center",
                         color="red", fontsize=8, zorder=7,
                         bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
        if push:
            top.plot([], [], color="red", lw=2, label=f"push at its start, at the CoM\n({PUSH_ARROW_M:g} m long, its "
                                                       f"impulse labelled)")
        if fell:
            top.plot(*pose.com[min(k_fall, len(t) - 1), :2], "kx", ms=9, mew=2, label="fell (the CoM then)",
                     zorder=6)
        top.set_aspect("equal", adjustable="datalim")
        top.set_xlabel("x [m]")
        top.set_ylabel("y [m]")
        top.grid(True, lw=0.3)
        top.set_title(_title(title, validation), fontsize=9)
    a = "xy".index(axis)
    for side, p, yaw, t_on, t_end in stances:
        half = abs(L / 2 * np.cos(yaw) if a == 0 else L / 2 * np.sin(yaw)) + abs(
            W / 2 * np.sin(yaw) if a == 0 else W / 2 * np.cos(yaw))
        along.fill_between([t_on, t_end], p[a] - half, p[a] + half, color=FOOT_COLORS[side], alpha=0.2, lw=0)
    along.fill_between([], [], [], color="0.5", alpha=0.25, label=SOLES_LABEL)
    along.plot(table.t, planned.com[:, a], color="tab:blue", lw=2.5, alpha=0.5, label="planned CoM (the plan given)")
    if validation.tracked is not None:  # the plan the loop tracked (the given one spliced with each replan)
        tracked = stick_pose(robot, np.column_stack([validation.tracked[n] for n in robot.coordinate_names]))
        along.plot(validation.tracked["t"], tracked.com[:, a], color="tab:blue", lw=1.0, ls="--",
                   label="planned CoM (the plan the loop tracked)")
    along.plot(t[:k_fall], pose.com[:k_fall, a], color="tab:orange", lw=1.5, label="simulated CoM")
    along.plot(t[:k_fall], xi[:k_fall, a], color="tab:purple", lw=0.9, label="simulated DCM")
    for p in push:
        t0, t1 = p.window(meta)
        along.axvspan(t0, t1, color="red", alpha=0.25, lw=0, label=f"push {p.params['impulse']:g} N·s "
                      f"{p.params['direction']}")
    took = [r for r in replans if r.get("outcome") == "replanned"]
    for r in replans:
        adopted = r.get("outcome") == "replanned"
        along.axvline(r["effect_t_s"] if adopted else r["t_s"], color="tab:green" if adopted else "0.6",
                      ls="-" if adopted else ":", lw=0.8)
    if replans:
        along.plot([], [], color="tab:green", lw=0.8, label=f"replan in effect ({len(took)})")
        if len(took) < len(replans):
            along.plot([], [], color="0.6", ls=":", lw=0.8, label=f"replan, plan kept ({len(replans) - len(took)})")
    if fell:
        along.axvline(validation.fall_time, color="k", lw=1.2, label="fell (when: the panel's title)")
    lo = min(t[0], table.t[0])
    along.set_xlim(lo, t[-1])
    along.set_xlabel("time t [s]")
    sign = "+" if u["xy".index(axis)] > 0 else "−"
    along.set_ylabel(f"{axis} [m] (the push along {sign}{axis})")
    along.grid(True, lw=0.3)
    if top is None:
        along.set_title(_title(title, validation), fontsize=9)


def recovery_figure(runs: list, path: str | Path) -> Path:
    """A PNG of one :func:`draw_recovery` column per ``(title, table, validation, robot)`` in ``runs``
    (the same plan, differently replayed)."""
    planar = all(robot.planar for _, _, _, robot in runs)
    rows = 1 if planar else 2
    fig = Figure(figsize=(6.5 * len(runs), 4.0 + 4.5 * (rows - 1)), dpi=DPI, layout="constrained")
    axes = fig.subplots(rows, len(runs), squeeze=False, height_ratios=None if planar else (1.3, 1.0))
    for col, (title, table, validation, robot) in enumerate(runs):
        draw_recovery((None if planar else axes[0, col], axes[-1, col]), table, validation, robot, title)
    handles = {}
    for ax in axes.ravel():
        for h, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, h)
    fig.legend(handles.values(), handles.keys(), loc="outside lower center", ncols=min(3, len(handles)), fontsize=7.5)
    for row in axes:  # the same limits across the columns: the replays side by side, to scale
        lo = np.min([ax.get_xlim()[0] for ax in row]), np.min([ax.get_ylim()[0] for ax in row])
        hi = np.max([ax.get_xlim()[1] for ax in row]), np.max([ax.get_ylim()[1] for ax in row])
        for ax in row:
            if ax.get_aspect() == 1.0:  # a view from above: to scale, its box fitted to the shared limits
                ax.set_aspect("equal", adjustable="box")
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=figure_format(path), dpi=DPI)
    return path


def figure_format(path: str | Path) -> str:
    """The file format of a figure written at ``path``, by its extension (:data:`FORMATS`), or an
    :class:`~walkgen.errors.OutputError` naming the ones there are."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise OutputError(f"figure {str(path)!r}: its extension {suffix or '(none)'!r} is no figure format; give "
                          f"{', '.join(FORMATS)}")
    return FORMATS[suffix]
