"""The paper's figures (Figs. 4-7) and two of the validation, as headless PNGs.

Each function takes a :class:`~walkgen.planner.plan.PlanTable` (and, for the validation figures, a
:class:`~walkgen.viz.trace.Validation`), writes one PNG atomically and returns its path. Everything
drawn is recomputed from the plan's columns by forward kinematics on the robot's model, so the
figures also work for plans made elsewhere. Figures are built on :class:`matplotlib.figure.Figure`
(no pyplot), so no display and no global state are involved.

Paper figures: Fig. 4 desired ZMP, Fig. 5 prescribed motions (hip and feet, x and height),
Fig. 6 the hip's x1 found by the method, Fig. 7 stick diagram of the walk. Walks on treads draw
them (Fig. 5: the tread heights under the feet; Fig. 7: the tread boxes); ``footsteps.png`` shows
every footstep with its yaw, the treads and the ZMP from above (3D) or from the side (planar),
from the footsteps and terrain the plan's ``plan.json`` records.

3D plans (robots read from a URDF) get the same figures: those about the ZMP and the base's independent
coordinates (Figs. 4 and 6, the CoP check) have a y panel under the x one and are taller
(:func:`figure_size`); Fig. 5, Fig. 7 and the base check are side views (x, height, pitch), the
base pitch (and, in the base check, the roll) read from the base quaternion.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from walkgen.atomic import atomic_path
from walkgen.models.description import SIDES
from walkgen.outputs import FIGURE_FILES
from walkgen.planner.terrain import Box, rectangle
from walkgen.viz.kinematics import base_pitch, base_rpy, contacts, robot_for_plan, stick_pose, support_interval
from walkgen.viz.trace import SimTrace, Validation

DPI = 100
#: Labels are plain Unicode (x₁, θ₄, −), not mathtext: the same symbols, without parsing TeX for
#: every text of every figure (about a sixth of a figure's drawing time)
_SUBSCRIPTS = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


def _subscript(n: int) -> str:
    return str(n).translate(_SUBSCRIPTS)

#: name -> size in inches; the PNG is size * DPI pixels.
FIGURE_SIZES = {
    "fig4": (9.0, 4.0),
    "fig5": (11.0, 7.0),
    "fig6": (9.0, 4.0),
    "fig7": (6.0, 4.8),  # per panel: two panels side by side with validation
    "validation_cop": (10.0, 6.5),
    "validation_base": (10.0, 6.0),
    "footsteps": (8.0, 6.0),  # top view (3D), side view (planar)
}
#: name -> (file name (:data:`walkgen.outputs.FIGURE_FILES`), size in inches).
FIGURES = {name: (FIGURE_FILES[name], size) for name, size in FIGURE_SIZES.items()}
#: Figures that need a validation run.
VALIDATION_FIGURES = ("validation_cop", "validation_base")
#: Fig. 7's fitted width: at least this [in], at most this factor times its nominal width.
FIG7_MIN_WIDTH, FIG7_MAX_FACTOR = 4.0, 2.0
#: Height factor of the figures that get a y panel for 3D plans.
SPATIAL_HEIGHT = {"fig4": 1.75, "fig6": 1.75, "validation_cop": 1.4}

PLANNED = "tab:blue"
SIMULATED = "tab:orange"
DESIRED = "black"
SIDE_COLORS = {"left": "tab:blue", "right": "tab:red", None: "0.15"}
SUPPORT = "0.85"
SINGLE_SUPPORT = "#fff4d6"


def figure_size(name: str, with_validation: bool = False, horizontal: tuple = ("x",)) -> tuple[float, float]:
    """(width, height) in inches of figure ``name`` for a robot moving along the ground axes
    ``horizontal`` (its root's, :attr:`walkgen.models.root.Root.horizontal`): Fig. 7 is twice as
    wide with a validation; the figures with a panel per axis are :data:`SPATIAL_HEIGHT` times
    taller for a robot that moves along y too.

    Fig. 7 keeps this height, but its width is fitted to the walk's side view (between
    :data:`FIG7_MIN_WIDTH` inches and :data:`FIG7_MAX_FACTOR` times this width), so that its
    equal-aspect panels have no empty margins."""
    w, h = FIGURES[name][1]
    return (2 * w if name == "fig7" and with_validation else w), \
        (h * SPATIAL_HEIGHT.get(name, 1.0) if len(horizontal) > 1 else h)


def pixel_size(name: str, with_validation: bool = False, horizontal: tuple = ("x",)) -> tuple[int, int]:
    """(width, height) in pixels of figure ``name`` (:func:`figure_size`)."""
    w, h = figure_size(name, with_validation, horizontal)
    return int(round(w * DPI)), int(round(h * DPI))


# ---------------------------------------------------------------------- helpers
class _PlanData:
    """A plan with what its figures need: robot, forward kinematics, contacts, support region."""

    def __init__(self, table, robot=None):
        self.table = table
        self.meta = table.meta or {}
        self.robot = robot_for_plan(table, robot)
        self.t = table.t
        self.pose = stick_pose(self.robot, self.q(table))
        self.contact = contacts(table, self.pose)
        #: axis name -> support interval along it, for each of the robot's horizontal axes
        self.supports = {a: support_interval(self.robot, self.pose, self.contact, axis="xy".index(a))
                         for a in self.axes}
        self.support = self.supports["x"]

    @property
    def axes(self) -> tuple[str, ...]:
        """The ground axes the ZMP figures draw: the robot's horizontal axes (its root's)."""
        return self.robot.root.horizontal

    def q(self, columns) -> np.ndarray:
        """(T, nq) configuration of a plan or a simulated trace in the robot's coordinate order."""
        if isinstance(columns, SimTrace):
            return columns.q(self.robot.coordinate_names)  # names a missing column
        return np.column_stack([columns.get(n) for n in self.robot.coordinate_names])


def _new(name: str, nrows: int = 1, ncols: int = 1, horizontal: tuple = ("x",), **kw):
    fig = Figure(figsize=figure_size(name, horizontal=horizontal), dpi=DPI, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as a PNG, once: should an axes legend cover data in the figure as laid out
    (:func:`_lay_out`, what savefig lays out, without rasterising it), it is moved first
    (:func:`_clear_legends`), and the figure laid out again to see it clear."""
    path = Path(path)
    if any(ax.get_legend() is not None for ax in fig.axes):
        _lay_out(fig)
        settled = True
        if _clear_legends(fig):
            _lay_out(fig)  # as it will be drawn, with the new y ranges' tick labels
            settled = not _move_legends_out(fig)
        if settled and fig.get_layout_engine() is not None:
            fig.set_layout_engine("none")  # laid out as it will be drawn: savefig need not lay it out again
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return path


def _legend_covers_data(ax) -> bool:
    """Whether ``ax``'s legend box covers a point of one of its lines (as laid out last)."""
    box = ax.get_legend().get_window_extent()
    for line in ax.lines:
        xy = np.asarray(line.get_xydata(), float).reshape(-1, 2)
        px = ax.transData.transform(xy[np.all(np.isfinite(xy), axis=1)])
        if np.any((px[:, 0] >= box.x0) & (px[:, 0] <= box.x1) & (px[:, 1] >= box.y0) & (px[:, 1] <= box.y1)):
            return True
    return False


def _lay_out(fig: Figure) -> None:
    """Place the axes as a draw of ``fig`` would (its layout engine), without drawing the artists:
    enough for the legends' boxes and the lines' display coordinates."""
    engine = fig.get_layout_engine()
    if engine is None:
        fig.draw_without_rendering()
    else:
        engine.execute(fig)


def _clear_legends(fig: Figure, tries: int = 2) -> bool:
    """Leave room at the top of every axes whose legend covers a plotted line of ``fig`` as last
    laid out (:func:`_headroom`, at most ``tries`` times). A y range changes the data's place in the
    axes at once, without a new layout (the legend and the axes stay where they are; only the tick
    labels change, which the next layout takes in). Returns whether a range was changed."""
    legends = [ax for ax in fig.axes if ax.get_legend() is not None]
    changed = False
    for _ in range(tries):
        covering = [ax for ax in legends if _legend_covers_data(ax)]
        if not covering:
            break
        for ax in covering:
            _headroom(ax, 0.25)
        changed = True
    return changed


def _move_legends_out(fig: Figure) -> bool:
    """Move every axes legend that still covers data in ``fig`` as last laid out outside its axes,
    on the right; whether one was moved (the figure is then to be laid out again)."""
    moved = False
    for ax in fig.axes:
        if ax.get_legend() is not None and _legend_covers_data(ax):
            old = ax.get_legend()
            ax.legend(old.legend_handles, [t.get_text() for t in old.get_texts()], loc="upper left",
                      bbox_to_anchor=(1.01, 1.0), fontsize="small", framealpha=0.9)
            moved = True
    return moved


def _spans(mask: np.ndarray, t: np.ndarray):
    """(t0, t1) of each run of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        yield t[a], t[min(b, len(t) - 1)]


def _shade_single_support(ax, data: _PlanData, label: bool = True) -> None:
    single = ~(data.contact["left"] & data.contact["right"])
    for k, (a, b) in enumerate(_spans(single, data.t)):
        ax.axvspan(a, b, color=SINGLE_SUPPORT, zorder=0, lw=0,
                   label="single support" if (label and k == 0) else None)


def _shade_support(ax, data: _PlanData, axis: str = "x") -> None:
    lo, hi = data.supports[axis]
    ax.fill_between(data.t, lo, hi, color=SUPPORT, lw=0, step="mid", label="support region (soles on the ground)",
                    zorder=0)


def _mark_fall(validation: Validation | None, axes, plan_end: float | None = None) -> None:
    """The fall time, and where the plan ends when the replay goes on (settling)."""
    if validation is None:
        return
    if plan_end is not None and validation.trace.t[-1] > plan_end + 1e-9:
        for k, ax in enumerate(axes):
            ax.axvline(plan_end, color="0.45", lw=1.0, ls=":",
                       label="end of plan (replay holds the last posture)" if k == 0 else None)
    if validation.walked or validation.fall_time is None:
        return
    for k, ax in enumerate(axes):
        ax.axvline(validation.fall_time, color="tab:red", lw=1.2, ls="--",
                   label=f"fall (t = {validation.fall_time:.2f} s)" if k == 0 else None)


def _status(validation: Validation) -> str:
    if validation.walked:
        return f"simulation: {validation.outcome}"
    reason = validation.fall_reason or "fell"
    when = f" at t = {validation.fall_time:.2f} s" if validation.fall_time is not None else ""
    return f"simulation: FELL{when} ({reason})"


def _headroom(ax, fraction: float = 0.3) -> None:
    """Raise the top of the y range so that the data fill only the lower ``1 - fraction`` of the axes,
    leaving the top band free for the legend."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, lo + (hi - lo) / (1.0 - fraction))


def _finish(ax, ylabel: str, xlabel: str | None = "time t [s]", legend: bool = True, loc: str = "best") -> None:
    ax.set_ylabel(ylabel)
    if xlabel:
        ax.set_xlabel(xlabel)
    ax.grid(True, lw=0.4, alpha=0.6)
    if legend:
        ax.legend(loc=loc, fontsize="small", framealpha=0.9)


# ---------------------------------------------------------------------- the paper's figures
def fig4_desired_zmp(table, path: str | Path, data: _PlanData | None = None) -> Path:
    """Fig. 4: the desired ZMP x over time, with the planned ZMP and the support region."""
    data = data or _PlanData(table)
    fig, axes = _new("fig4", len(data.axes), 1, horizontal=data.axes, sharex=True)
    for k, a in enumerate(data.axes):
        ax = axes[k, 0]
        _shade_single_support(ax, data)
        _shade_support(ax, data, a)
        ax.plot(data.t, table.get(f"zmp_ref_{a}"), color=DESIRED, lw=2.0, label=f"desired ZMP {a}")
        if table.get(f"zmp_{a}") is not None:
            err = np.max(np.abs(table.get(f"zmp_{a}") - table.get(f"zmp_ref_{a}")))
            ax.plot(data.t, table.get(f"zmp_{a}"), color=PLANNED, lw=1.2, ls="--",
                    label=f"planned multibody ZMP {a} (max error {err:.1e} m)")
        _finish(ax, f"ZMP {a} [m]", xlabel="time t [s]" if k == len(data.axes) - 1 else None, loc="upper left")
    axes[0, 0].set_title("Fig. 4  Desired ZMP trajectory")
    return _save(fig, path)


def fig5_prescribed_motions(table, path: str | Path, data: _PlanData | None = None) -> Path:
    """Fig. 5: prescribed motions of the hip (base) and feet, forward (x) and height (z), and pitches."""
    data = data or _PlanData(table)
    fig, axes = _new("fig5", 2, 2, sharex=True)
    pose = data.pose
    style = {"left": {"color": SIDE_COLORS["left"]}, "right": {"color": SIDE_COLORS["right"], "ls": "--"}}
    for side in SIDES:
        axes[0, 0].plot(data.t, pose.soles[side][:, 0], lw=1.6, label=f"{side} foot (sole centre)", **style[side])
        axes[0, 1].plot(data.t, pose.soles[side][:, 2], lw=1.6, label=f"{side} foot (sole centre)", **style[side])
        theta = 4 if side == "left" else 7
        axes[1, 1].plot(data.t, pose.sole_pitch(side), lw=1.6, label=f"{side} foot θ{_subscript(theta)}",
                        **style[side])
    axes[1, 0].plot(data.t, table.get("base_z"), color="0.15", lw=1.6, label="hip (base) height y₁")
    axes[1, 1].plot(data.t, base_pitch(table), color="0.15", lw=1.0, ls=":", label="hip (base) θ₁")
    for k, top in enumerate(sorted({b.top for b in _boxes(data)})):
        axes[0, 1].axhline(top, color=TREAD, lw=2.0, zorder=0, label="tread heights" if k == 0 else None)
    z = table.get("base_z")
    if np.ptp(z) < 1e-3:  # a constant height: show it with a sensible range rather than round-off
        axes[1, 0].set_ylim(z.mean() - 0.05, z.mean() + 0.05)
    pitch = np.concatenate([base_pitch(table), *(pose.sole_pitch(s) for s in SIDES)])
    if np.ptp(pitch) < 1e-3:
        axes[1, 1].set_ylim(pitch.mean() - 0.1, pitch.mean() + 0.1)
    axes[0, 0].set_title("(a) feet, forward x")
    axes[0, 1].set_title("(b) feet, height")
    axes[1, 0].set_title("(c) hip, height")
    axes[1, 1].set_title("(d) hip and feet, pitch")
    _headroom(axes[0, 1])  # the legend sits above the swing apexes, not on the first one
    _finish(axes[0, 0], "x [m]", xlabel=None, loc="upper left")
    _finish(axes[0, 1], "height z [m]", xlabel=None, loc="upper left")
    _finish(axes[1, 0], "height z [m]")
    _finish(axes[1, 1], "pitch [rad]")
    fig.suptitle("Fig. 5  Prescribed motions of the hip and feet")
    return _save(fig, path)


def fig6_hip_x(table, path: str | Path, validation: Validation | None = None,
               data: _PlanData | None = None) -> Path:
    """Fig. 6: the hip's forward position x1 (base x) that satisfies the ZMP equation."""
    data = data or _PlanData(table)
    fig, axes = _new("fig6", len(data.axes), 1, horizontal=data.axes, sharex=True)
    for k, a in enumerate(data.axes):
        ax = axes[k, 0]
        sym = f"{a}₁"
        _shade_single_support(ax, data)
        ax.plot(data.t, table.get(f"base_{a}"), color=PLANNED, lw=2.0, label=f"{sym} planned (DAE method)")
        if validation is not None:
            tr = validation.trace
            ax.plot(tr.t, tr.get(f"base_{a}"), color=SIMULATED, lw=1.2, ls="--", label=f"{sym} simulated (MuJoCo)")
            _mark_fall(validation, [ax], data.t[-1])
        _finish(ax, f"{sym} [m]", xlabel="time t [s]" if k == len(data.axes) - 1 else None, loc="upper left")
    axes[0, 0].set_title(f"Fig. 6  {', '.join(f'{a}₁' for a in data.axes)} of the hip (base {', '.join(data.axes)})")
    return _save(fig, path)


TREAD = "#c9b9a3"


def _boxes(data: _PlanData) -> list:
    """The tread boxes of the plan's terrain (none on flat ground or without plan.json)."""
    boxes = (data.meta.get("terrain") or {}).get("boxes") or []
    return [Box.from_dict(b) for b in boxes if b.get("name") != "floor"]


def _draw_treads_side(ax, boxes, label: bool = True) -> None:
    """Tread boxes seen from the side (x, z): their footprints' x extent up to their tops."""
    # lazy: matplotlib is loaded only by the code that needs it
    from matplotlib.patches import Rectangle

    for k, box in enumerate(boxes):
        xs = box.corners_xy()[:, 0]
        ax.add_patch(Rectangle((xs.min(), 0.0), np.ptp(xs), box.top, facecolor=TREAD, edgecolor="0.35", lw=0.8,
                               zorder=0, label="treads (plan.json terrain)" if label and k == 0 else None))


def _draw_sticks(ax, pose, times: np.ndarray, t: np.ndarray, robot, contact=None, boxes=()) -> None:
    _draw_treads_side(ax, boxes)
    # lazy: matplotlib is loaded only by the code that needs it
    from matplotlib.collections import LineCollection

    idx = np.unique(np.searchsorted(t, times - 1e-9).clip(0, len(t) - 1))
    colors = [SIDE_COLORS[seg.side] for seg in pose.segments]
    for k, i in enumerate(idx):
        alpha = 0.35 + 0.5 * k / max(len(idx) - 1, 1)
        # One collection per pose, its segments drawn in order: a Talos walk has thousands.
        ax.add_collection(LineCollection(pose.points[i][:, :, [0, 2]], colors=colors, linewidths=1.0, alpha=alpha,
                                         capstyle="round"), autolim=False)
    lo, hi = pose.extent()
    ax.axhline(0.0, color="0.3", lw=1.0)
    ax.set_aspect("equal")
    margin = 0.1
    ax.set_xlim(lo[0] - margin, hi[0] + margin)
    ax.set_ylim(-0.05, hi[2] + 0.05)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.grid(True, lw=0.3, alpha=0.5)
    for side in ("left", "right", None):
        ax.plot([], [], color=SIDE_COLORS[side], lw=1.5, label=f"{side} leg" if side else "trunk")


def fig7_stick_diagram(table, path: str | Path, validation: Validation | None = None, interval: float = 0.1,
                       data: _PlanData | None = None) -> Path:
    """Fig. 7: stick diagram of the walk, one pose every ``interval`` seconds; with ``validation``
    the simulated walk is drawn beside the planned one."""
    data = data or _PlanData(table)
    fig = Figure(figsize=figure_size("fig7", validation is not None), dpi=DPI)  # laid out by _fit_width
    axes = fig.subplots(1, 2 if validation is not None else 1, squeeze=False)[0]
    times = np.arange(data.t[0], data.t[-1] + 1e-9, interval)
    boxes = _boxes(data)
    _draw_sticks(axes[0], data.pose, times, data.t, data.robot, boxes=boxes)
    axes[0].set_title(f"planned, every {interval:g} s", fontsize="medium")
    if validation is not None:
        tr = validation.trace
        sim_pose = stick_pose(data.robot, data.q(tr))
        _draw_sticks(axes[1], sim_pose, times[times <= tr.t[-1] + 1e-9], tr.t, data.robot, boxes=boxes)
        axes[1].set_title(f"simulated in MuJoCo, every {interval:g} s\n({_status(validation)})", fontsize="medium")
        axes[1].set_ylabel("")
        lo = min(ax.get_xlim()[0] for ax in axes)
        hi = max(ax.get_xlim()[1] for ax in axes)
        for ax in axes:  # the same x range, so a fall shows as a shorter walk
            ax.set_xlim(lo, hi)
    # Under the panels, off the robot (the trunks fill the top of the panels, the feet the bottom).
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", fontsize="small", ncols=3)
    fig.suptitle("Fig. 7  Stick diagram of the biped walking", va="top")
    _fit_width(fig, axes)
    return _save(fig, path)


def _fit_width(fig: Figure, axes, max_factor: float = FIG7_MAX_FACTOR, min_width: float = FIG7_MIN_WIDTH) -> None:
    """Lay out ``fig``'s equal-aspect panels side by side at the figure's height, and make the
    figure as wide as they are: no empty margins beside a tall robot's short walk. The width
    stays within ``min_width`` inches and ``max_factor`` times the nominal width (a narrower
    walk then leaves margins at the sides, a longer one above and below).

    By hand, because matplotlib's constrained layout does not settle with equal-aspect axes (the
    panels' share of the height changes from one draw to the next). The figure's suptitle goes at
    the top, its one legend at the bottom centre."""
    nominal, height = fig.get_size_inches()
    pad = 0.08  # [in]
    from matplotlib.collections import LineCollection

    lines = [line for ax in axes for line in ax.lines if line.get_visible() and len(line.get_xdata())]
    lines += [c for ax in axes for c in ax.collections if isinstance(c, LineCollection) and c.get_visible()]
    for line in lines:  # the sticks: the decorations do not depend on them, and they are many
        line.set_visible(False)
    fig.draw_without_rendering()
    deco = []  # [in] per panel: the tick labels, axis labels and title around the axes box
    for ax in axes:
        box, tight = ax.get_window_extent(), ax.get_tightbbox()
        deco.append(((box.x0 - tight.x0) / DPI, (tight.x1 - box.x1) / DPI, (box.y0 - tight.y0) / DPI,
                     (tight.y1 - box.y1) / DPI))
    for line in lines:
        line.set_visible(True)
    [legend] = fig.legends
    title = fig.get_suptitle() and fig._suptitle.get_window_extent().height / DPI
    bottom = 2 * pad + legend.get_window_extent().height / DPI + max(d[2] for d in deco)
    top = 2 * pad + title + max(d[3] for d in deco)
    panel_h = height - bottom - top
    widths = [panel_h * np.ptp(ax.get_xlim()) / np.ptp(ax.get_ylim()) for ax in axes]
    gaps = [deco[k][1] + 2 * pad + deco[k + 1][0] for k in range(len(axes) - 1)]
    width = pad + deco[0][0] + sum(widths) + sum(gaps) + deco[-1][1] + pad
    fitted = float(np.clip(width, min_width, max_factor * nominal))
    scale = min(1.0, (sum(widths) + fitted - width) / sum(widths))  # < 1: a long walk, panels shrink
    widths = [w * scale for w in widths]
    bottom += panel_h * (1 - scale) / 2
    panel_h *= scale
    x = pad + deco[0][0] + max(0.0, fitted - width) / 2
    fig.set_size_inches(fitted, height)
    for k, ax in enumerate(axes):
        ax.set_position([x / fitted, bottom / height, widths[k] / fitted, panel_h / height])
        x += widths[k] + (gaps[k] if k < len(gaps) else 0.0)
    legend.set_bbox_to_anchor((0.5, pad / height), transform=fig.transFigure)
    if title:
        fig._suptitle.set_y(1 - pad / height)


# ---------------------------------------------------------------------- validation figures
def validation_cop(table, validation: Validation, path: str | Path, data: _PlanData | None = None) -> Path:
    """Measured centre of pressure against the planned ZMP, the support region shaded (x, and y
    for a 3D plan), and their difference."""
    data = data or _PlanData(table)
    tr = validation.trace
    rows = len(data.axes)
    fig, axes = _new("validation_cop", rows + 1, 1, horizontal=data.axes, sharex=True, height_ratios=[2] * rows + [1])
    zmp = {}
    for k, a in enumerate(data.axes):
        ax = axes[k, 0]
        _shade_support(ax, data, a)
        ax.plot(data.t, table.get(f"zmp_ref_{a}"), color=DESIRED, lw=0.8, ls=":", label=f"desired ZMP {a}")
        zmp[a] = table.get(f"zmp_{a}", table.get(f"zmp_ref_{a}"))  # plans made elsewhere may lack the planned ZMP
        ax.plot(data.t, zmp[a], color=PLANNED, lw=1.8, label=f"planned ZMP {a}")
        ax.plot(tr.t, tr.get(f"cop_{a}"), color=SIMULATED, lw=1.0,
                label=f"measured CoP {a} (MuJoCo contact forces)")
    _mark_fall(validation, [axes[k, 0] for k in range(rows + 1)], data.t[-1])
    axes[0, 0].set_title(f"Validation: measured CoP against the planned ZMP  ({_status(validation)})")
    for k, a in enumerate(data.axes):
        _finish(axes[k, 0], f"{a} [m]", xlabel=None, loc="upper left")
    n = min(len(tr.t), len(data.t))
    ax2 = axes[rows, 0]
    ax2.axhline(0.0, color="0.4", lw=0.8)
    for a, color in zip(data.axes, (SIMULATED, "tab:purple")):
        err = 1e3 * (tr.get(f"cop_{a}")[:n] - zmp[a][:n])
        finite = np.isfinite(err)
        rms = float(np.sqrt(np.mean(err[finite] ** 2))) if finite.any() else float("nan")
        what = "CoP − planned ZMP" if rows == 1 else f"CoP {a} − planned ZMP {a}"  # the axis, if several
        ax2.plot(tr.t[:n], err, color=color, lw=1.0, label=f"{what} (RMS {rms:.1f} mm)")
    _finish(ax2, "error [mm]", loc="upper left")
    return _save(fig, path)


def validation_base(table, validation: Validation, path: str | Path, data: _PlanData | None = None) -> Path:
    """Base height and pitch over time (and roll, for a 3D plan), planned against simulated."""
    data = data or _PlanData(table)
    tr = validation.trace
    fig, axes = _new("validation_base", 2, 1, sharex=True)
    a, b = axes[0, 0], axes[1, 0]
    a.plot(data.t, table.get("base_z"), color=PLANNED, lw=1.8, label="planned")
    a.plot(tr.t, tr.get("base_z"), color=SIMULATED, lw=1.2, label="simulated (MuJoCo)")
    rolls = "roll" in data.robot.root.rotations  # the base's tilts drawn: pitch, and roll if it can
    b.plot(data.t, base_pitch(table), color=PLANNED, lw=1.8, label="planned pitch" if rolls else "planned")
    b.plot(tr.t, base_pitch(tr), color=SIMULATED, lw=1.2,
           label="simulated pitch (MuJoCo)" if rolls else "simulated (MuJoCo)")
    if rolls:
        b.plot(data.t, base_rpy(table)[:, 0], color=PLANNED, lw=1.0, ls="--", label="planned roll")
        b.plot(tr.t, base_rpy(tr)[:, 0], color="tab:purple", lw=1.0, label="simulated roll (MuJoCo)")
    _mark_fall(validation, [a, b], data.t[-1])
    what = "base height, roll and pitch" if rolls else "base height and pitch"
    a.set_title(f"Validation: {what}, planned against simulated  ({_status(validation)})")
    _finish(a, "base height z [m]", xlabel=None)
    _finish(b, "base roll, pitch [rad]" if rolls else "base pitch θ₁ [rad]")
    return _save(fig, path)


def footsteps_figure(table, path: str | Path, data: _PlanData | None = None) -> Path:
    """Every footstep with its yaw, the treads and the planned ZMP: from above for a 3D plan
    (soles as rectangles), from the side for a planar one (x, height). Footsteps and terrain come
    from ``plan.json``; without it, the soles' paths alone (forward kinematics) are drawn."""
    # lazy: matplotlib is loaded only by the code that needs it
    from matplotlib.patches import Polygon

    data = data or _PlanData(table)
    fig, axes = _new("footsteps")
    ax = axes[0, 0]
    boxes = _boxes(data)
    steps = data.meta.get("footsteps") or []
    L, W = data.robot.sole_length, data.robot.sole_width
    top_view = "y" in data.axes  # a robot that moves along y too is seen from above, else from the side
    if not top_view:
        _draw_treads_side(ax, boxes)
        for side in SIDES:
            ax.plot(data.pose.soles[side][:, 0], data.pose.soles[side][:, 2], color=SIDE_COLORS[side], lw=1.0,
                    label=f"{side} sole path")
        labels: dict = {}  # both feet share the plane: one label per place, "1, 2"
        for f in steps:
            ax.plot([f["x"] - L / 2, f["x"] + L / 2], [f["z"], f["z"]], color=SIDE_COLORS[f["foot"]], lw=4,
                    solid_capstyle="butt", alpha=0.8)
            if f["step"]:
                labels.setdefault((round(f["x"], 4), round(f["z"], 4)), []).append(f"{f['step']}{f['foot'][0].upper()}")
        for (x, z), names in labels.items():
            ax.annotate(", ".join(names), (x, z), xytext=(0, 6), textcoords="offset points", ha="center",
                        fontsize="small")
        zmp_z = table.get("zmp_ref_z", np.zeros_like(data.t))
        ax.plot(table.get("zmp_x", table.get("zmp_ref_x")), zmp_z, color=PLANNED, lw=1.0, ls="--",
                label="planned ZMP (on its plane)")
        ax.set_title("Footsteps (numbered) and treads, side view")
    else:
        for box in boxes:
            ax.add_patch(Polygon(box.corners_xy(), closed=True, facecolor=TREAD, edgecolor="0.35", lw=0.8, zorder=0))
            c = np.mean(box.corners_xy(), axis=0)
            ax.annotate(f"{box.top:.2f} m", c, ha="center", va="center", fontsize="x-small", color="0.3")
        for f in steps:
            poly = rectangle(np.array([f["x"], f["y"]]), f["yaw"], L, W)
            ax.add_patch(Polygon(poly, closed=True, fill=False, edgecolor=SIDE_COLORS[f["foot"]], lw=1.2))
            tip = np.array([f["x"], f["y"]]) + 0.5 * L * np.array([np.cos(f["yaw"]), np.sin(f["yaw"])])
            ax.plot([f["x"], tip[0]], [f["y"], tip[1]], color=SIDE_COLORS[f["foot"]], lw=1.0)
            if f["step"]:
                ax.annotate(str(f["step"]), (f["x"], f["y"]), ha="center", va="center", fontsize="small")
        for side in SIDES:
            ax.plot(data.pose.soles[side][:, 0], data.pose.soles[side][:, 1], color=SIDE_COLORS[side], lw=0.6,
                    alpha=0.6, label=f"{side} sole path")
        ax.plot(table.get("zmp_x", table.get("zmp_ref_x")), table.get("zmp_y", table.get("zmp_ref_y")),
                color=PLANNED, lw=1.2, ls="--", label="planned ZMP")
        ax.plot(table.get("com_x"), table.get("com_y"), color="0.2", lw=0.8, ls=":", label="centre of mass")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title("Footsteps (numbered, heading marked) and treads, top view")
    ax.autoscale_view()
    _finish(ax, "y [m]" if top_view else "height z [m]", xlabel="x [m]", loc="best")
    return _save(fig, path)


# ---------------------------------------------------------------------- all at once
def write_figures(table, out_dir: str | Path, validation: Validation | None = None, robot=None) -> dict:
    """Write every figure that the inputs allow into ``out_dir``; name -> path."""
    out_dir = Path(out_dir)
    data = _PlanData(table, robot)
    paths = {
        "fig4": fig4_desired_zmp(table, out_dir / FIGURES["fig4"][0], data=data),
        "fig5": fig5_prescribed_motions(table, out_dir / FIGURES["fig5"][0], data=data),
        "fig6": fig6_hip_x(table, out_dir / FIGURES["fig6"][0], validation, data=data),
        "fig7": fig7_stick_diagram(table, out_dir / FIGURES["fig7"][0], validation, data=data),
        "footsteps": footsteps_figure(table, out_dir / FIGURES["footsteps"][0], data=data),
    }
    if validation is not None:
        paths["validation_cop"] = validation_cop(table, validation, out_dir / FIGURES["validation_cop"][0], data=data)
        paths["validation_base"] = validation_base(table, validation, out_dir / FIGURES["validation_base"][0],
                                                   data=data)
    return paths
