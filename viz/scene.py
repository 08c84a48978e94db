"""The parts of a Rerun recording that do not depend on the robot: the time line, colours,
markers, helpers and the base of the scene (:class:`Scene`), on which
:mod:`walkgen.viz.recording` builds; this module never imports it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from walkgen.models.description import SIDES
from walkgen.viz.kinematics import support_rectangle
from walkgen.viz.trace import Validation

#: The recording's one time line (seconds, one sample per plan sample).
TIMELINE = "time"
#: where a push is drawn, its colour, and [m per N·s] its arrow's length (at least 5 cm)
PUSH_ENTITY = "world/perturbations/push"
PUSH_COLOR = (220, 30, 30, 255)
PUSH_ARROW_M_PER_NS = 0.01

#: RGBA colours; planned and simulated robots must read apart at a glance.
COLORS = {
    "planned": {None: (31, 119, 180, 255), "left": (31, 119, 180, 255), "right": (125, 175, 220, 255)},
    "simulated": {None: (230, 110, 0, 255), "left": (230, 110, 0, 255), "right": (255, 185, 110, 255)},
}
GROUND = (200, 200, 200, 255)
SUPPORT = {"left": (60, 160, 60, 110), "right": (150, 200, 60, 110)}
SUPPORT_POLYGON = (40, 120, 40, 255)
SIDE_SERIES = {"left": (44, 160, 44, 255), "right": (214, 39, 40, 255)}  # per-leg series (forces)
#: the state estimate's plots: MuJoCo's value (wide, the simulated orange) under the estimate (thin, black)
SIMULATED_SERIES = (255, 127, 14, 255)
ESTIMATED_SERIES = (20, 20, 20, 255)
#: One colour per joint of a 6-joint leg, root to foot (Talos: hip yaw, hip roll, hip pitch, knee,
#: ankle pitch, ankle roll); see :func:`leg_joint_color`.
LEG_JOINT_COLORS = ((148, 103, 189, 255), (255, 127, 14, 255), (31, 119, 180, 255), (214, 39, 40, 255),
                    (44, 160, 44, 255), (140, 86, 75, 255))
#: The colours of a 3-joint (planar) leg's hip, knee and ankle: those of the 6-joint leg's
#: hip pitch, knee and ankle pitch, so that a joint has the same colour in both recordings.
SAGITTAL_JOINTS = (2, 3, 4)
#: How far the right leg's series are lightened towards white (the left leg's are the full colour).
RIGHT_SHADE = 0.5
ZMP_DESIRED = (240, 190, 0, 255)  # yellow: reads on the grey ground and on the viewer's dark plots
ZMP_PLANNED = (31, 119, 180, 255)
COP_MEASURED = (230, 110, 0, 255)
COM_GROUND = (150, 60, 170, 255)
#: [m] markers are drawn this far above the ground so that they are not hidden by it
LIFT = 0.002


def convex_hull(points: np.ndarray) -> np.ndarray:
    """2D convex hull (Andrew's monotone chain) of (n, 2) points, counter-clockwise, closed."""
    pts = sorted(set(map(tuple, np.round(points, 12))))
    if len(pts) < 3:
        return np.array(pts + pts[:1])

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    hull = lower[:-1] + upper[:-1]
    return np.array(hull + hull[:1])


def on_ground(xy: np.ndarray, lift: float = LIFT) -> np.ndarray:
    """(n, 3) points ``lift`` above the ground at the (n, 2) ground positions ``xy``."""
    return np.column_stack([xy[:, 0], xy[:, 1], np.full(len(xy), lift)])


def leg_joint_color(k: int, n: int, side: str) -> tuple:
    """RGBA of the series of joint ``k`` (root to foot) of a leg of ``n`` joints on ``side``: one
    colour per joint (:data:`LEG_JOINT_COLORS`), the right leg's a lighter shade of the left's."""
    index = SAGITTAL_JOINTS[k] if n == len(SAGITTAL_JOINTS) else k % len(LEG_JOINT_COLORS)
    rgba = np.array(LEG_JOINT_COLORS[index], float)
    if side == "right":
        rgba[:3] += RIGHT_SHADE * (255.0 - rgba[:3])
    return tuple(int(round(c)) for c in rgba)


#: [px] Rerun's plots label the y axis at multiples of powers of ten only, a power's labels only
#: when they are more than :data:`Y_LABEL_SPACING` px apart; :func:`plot_range` is made for
#: plots this many pixels high (the leg joint-angle tabs hold six plots one under the other).
PLOT_HEIGHT = 150.0
Y_LABEL_SPACING = 20.0


def plot_range(*series, min_span: float = 0.02, pad: float = 0.05) -> tuple[float, float] | None:
    """A y range for a plot of ``series`` (arrays; None and NaNs ignored) on which Rerun labels at
    least two ticks even when the plot is only :data:`PLOT_HEIGHT` pixels high.

    Rerun's automatic range fits the data, and its labels fall on multiples of powers of ten: a
    sway of +-0.07 m on a small plot shows the single label "0", and a constant series (a plan's
    base height, Talos' hip yaw at 1e-17 rad) gets a range of round-off. Here a series flatter
    than 1e-6 is given ``min_span`` around its value; the range is the data's, padded by ``pad``,
    and when it holds fewer than two multiples of the finest power of ten whose labels fit, it is
    extended to the nearest ones. None when there is no finite value.
    """
    values = np.concatenate([np.ravel(np.asarray(v, float)) for v in series if v is not None] or [np.zeros(0)])
    values = values[np.isfinite(values)]
    if not len(values):
        return None
    lo, hi = float(values.min()), float(values.max())
    if hi - lo < 1e-6:
        mid = (lo + hi) / 2
        lo, hi = mid - min_span / 2, mid + min_span / 2
    margin = pad * (hi - lo)
    lo, hi = lo - margin, hi + margin
    most = PLOT_HEIGHT / Y_LABEL_SPACING - 1  # intervals between labels that still fit, with room to spare
    step = 10.0 ** np.floor(np.log10(hi - lo))
    while True:
        first, last = np.ceil(lo / step - 1e-9), np.floor(hi / step + 1e-9)  # multiples of step within
        if last > first:
            a, b = lo, hi
        elif last == first:  # one: add the nearer neighbour
            t = first * step
            a, b = (t - step - margin, hi) if lo - (t - step) < (t + step) - hi else (lo, t + step + margin)
        else:  # none: the two around the data
            a, b = last * step - margin, first * step + margin
        if (b - a) / step <= most:
            return float(a), float(b)
        step *= 10.0


def time_columns(t: np.ndarray) -> list:
    """The index columns of samples at times ``t`` [s] on :data:`TIMELINE`."""
    # Whole nanoseconds, rounded (Rerun truncates float seconds: 0.015 s would become 14999999 ns).
    return [rr.TimeColumn(TIMELINE, duration=np.round(np.asarray(t, float) * 1e9).astype(np.int64)
                          .astype("timedelta64[ns]"))]


class Scene:
    """What a recording of a plan (and of its replay) logs in the same way for either kind of plan.

    Subclasses compute the robot's poses (``self.pose``, ``self.sim_pose``), ``self.contact``,
    ``self.joint_names`` and ``self.legs`` (side -> that leg's joints, root to foot), and define
    ``log``, ``blueprint``, :attr:`MARKERS` and :attr:`LEGEND`.
    """

    #: What the 3D view draws, for the summary: (entity paths, what they show, only with a validation).
    MARKERS: tuple = ()
    #: How to read the plots, for the summary.
    LEGEND = ""

    def _setup(self, table, validation: Validation | None, robot) -> None:
        """What every scene has: the plan, its robot, and the replay on one time line.

        The replay goes on after the plan for its settling time (and on after a fall, to record
        it), at the plan's sample period: the simulated robot, the CoP and the simulated plots run
        through all of it, so that a fall while settling is drawn; the planned robot stands at the
        plan's last sample from its end on (Rerun shows an entity's latest value).
        """
        self.table = table
        self.validation = validation
        self.meta = table.meta or {}
        self.robot = robot
        self.t = table.t
        self.sim = None
        if validation is not None:
            self.sim = dict(validation.trace.columns)

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _times(t: np.ndarray):
        return time_columns(t)

    def _series(self, rec, path: str, t, values, color, name: str, width: float = 1.5) -> None:
        rec.log(path, rr.SeriesLines(colors=[color], names=[name], widths=[width]), static=True)
        rec.send_columns(path, indexes=self._times(t), columns=rr.Scalars.columns(scalars=np.asarray(values, float)))

    def _points(self, rec, path: str, t, positions: np.ndarray, color, radius: float) -> None:
        """One point per sample; samples with a NaN position are logged empty."""
        valid = np.all(np.isfinite(positions), axis=1)
        rec.log(path, rr.Points3D.from_fields(colors=[color], radii=[radius]), static=True)
        rec.send_columns(path, indexes=self._times(t),
                         columns=rr.Points3D.columns(positions=positions[valid]).partition(valid.astype(int)))

    def _sim(self, name: str):
        """The replay's column ``name`` (None without a validation)."""
        return None if self.sim is None else self.sim.get(name)

    def _torque_color(self, joint: str) -> tuple:
        side = next(s for s in SIDES if joint in self.legs[s])
        return leg_joint_color(self.legs[side].index(joint), len(self.legs[side]), side)

    # ------------------------------------------------------------------ logging
    def _support(self, rec) -> None:
        t = self.t
        hulls, rects = [], {}
        for side in SIDES:
            rects[side] = support_rectangle(self.robot, self.pose.soles[side], self.pose.sole_rotations[side])
            on = self.contact[side]
            r = rects[side][on]
            center = r.mean(axis=1)
            center[:, 2] = LIFT / 2
            ex = r[:, 1] - r[:, 0]
            yaw = np.arctan2(ex[:, 1], ex[:, 0])
            path = f"world/support/{side}"
            rec.log(path, rr.Boxes3D.from_fields(colors=[SUPPORT[side]], fill_mode=rr.components.FillMode.Solid),
                    static=True)
            half = np.tile([self.robot.sole_length / 2, self.robot.sole_width / 2, LIFT / 2], (len(r), 1))
            rec.send_columns(path, indexes=self._times(t), columns=rr.Boxes3D.columns(
                centers=center, half_sizes=half,
                rotation_axis_angles=[rr.RotationAxisAngle(axis=[0, 0, 1], radians=a) for a in yaw],
            ).partition(on.astype(int)))
        for k in range(len(t)):
            pts = np.concatenate([rects[s][k, :, :2] for s in SIDES if self.contact[s][k]] or [np.zeros((0, 2))])
            hulls.append(on_ground(convex_hull(pts), 1.5 * LIFT) if len(pts) else np.zeros((0, 3)))
        rec.log("world/support/polygon", rr.LineStrips3D.from_fields(colors=[SUPPORT_POLYGON], radii=[0.004]),
                static=True)
        present = [len(h) > 0 for h in hulls]
        rec.send_columns("world/support/polygon", indexes=self._times(t),
                         columns=rr.LineStrips3D.columns(strips=[h for h in hulls if len(h)]).partition(
                             np.array(present, dtype=int)))

    def _log_replans(self, rec) -> None:
        """The replans of the loop, if the validation replanned (:func:`walkgen.viz.terrain.log_replans`)."""
        # here, not at the top: an import cycle (viz.terrain -> viz -> viz.recording -> viz.scene)
        from walkgen.viz.terrain import log_replans

        log_replans(rec, self.validation.summary.get("replans"), self.robot, TIMELINE)
        if self.validation.summary.get("command_changes") is not None:  # a walk on command (walkgen.viz.commands)
            # here, not at the top: an import cycle (viz.commands -> viz -> viz.recording -> viz.scene)
            from walkgen.viz.commands import log_commands

            stand = float((self.meta.get("walk") or {}).get("stand_before", 0.0))
            log_commands(rec, self.validation, self.robot, stand, TIMELINE)

    def _log_pushes(self, rec) -> None:
        """Each push of the replay (``validation.json``'s perturbations of kind ``push``) as an arrow
        pointing at the simulated base while the force acts (:meth:`Push.window
        <walkgen.validation.perturbations.Push.window>` on the given plan's phases), its length
        :data:`PUSH_ARROW_M_PER_NS` per N·s, and an event when it starts."""
        pushes = self.validation.pushes()
        if not pushes:
            return
        ts = self.sim["t"]
        zeros = np.zeros(len(ts))
        base = np.column_stack([self.sim.get(f"base_{a}", zeros) for a in "xyz"])
        rec.log(PUSH_ENTITY, rr.Arrows3D.from_fields(colors=[PUSH_COLOR], radii=[0.012]), static=True)
        for push in pushes:
            t0, t1 = push.window(self.meta)
            ux, uy = push.unit(self.meta)
            impulse = float(push.params["impulse"])
            vector = np.array([ux, uy, 0.0]) * max(impulse * PUSH_ARROW_M_PER_NS, 0.05)
            acting = np.flatnonzero((ts >= t0 - 1e-9) & (ts < t1 - 1e-9))
            label = f"push {impulse:g} N·s {push.params['direction']}"
            for k in acting:
                rec.set_time(TIMELINE, duration=np.timedelta64(int(round(ts[k] * 1e9)), "ns"))
                rec.log(PUSH_ENTITY, rr.Arrows3D(origins=[base[k] - vector], vectors=[vector], labels=[label]))
            if acting.size:
                rec.set_time(TIMELINE, duration=np.timedelta64(int(round(ts[acting[0]] * 1e9)), "ns"))
                rec.log("events", rr.TextLog(f"{label} from t = {t0:.3f} to {t1:.3f} s ({push.params['phase']} "
                                             f"of footstep {push.params['step']})", level=rr.TextLogLevel.INFO))
                after = acting[-1] + 1
                if after < len(ts):  # the arrow goes when the force stops
                    rec.set_time(TIMELINE, duration=np.timedelta64(int(round(ts[after] * 1e9)), "ns"))
                    rec.log(PUSH_ENTITY, rr.Clear(recursive=False))

    def _log_fall(self, rec) -> None:
        """An error event at the fall, on the replay's first sample at or after it (the replay's
        samples, settling included, are on the time line)."""
        if not self.validation.walked and self.validation.fall_time is not None:
            fall = self.validation.fall_time
            reason = self.validation.fall_reason or "fell"
            ts = self.sim["t"]
            k = min(int(np.searchsorted(ts, fall - 1e-9)), len(ts) - 1)
            rec.set_time(TIMELINE, duration=np.timedelta64(int(round(ts[k] * 1e9)), "ns"))
            rec.log("events", rr.TextLog(f"the simulated robot fell at t = {fall:.3f} s: {reason}",
                                         level=rr.TextLogLevel.ERROR))

    # ------------------------------------------------------------------ text
    def summary_markdown(self) -> str:
        s = self.meta.get("summary", {})
        lines = [f"## Plan `{Path(self.table.path).name}`", "",
                 f"- robot: {self.robot.name}, {self.robot.total_mass:.1f} kg",
                 f"- {len(self.t)} samples, {self.t[-1] - self.t[0]:.2f} s at {self.table.dt * 1e3:g} ms"]
        if "method" in self.meta:
            lines.append(f"- method: {self.meta['method']}")
        if "max_zmp_error_m" in s:
            lines.append(f"- max |planned ZMP - desired ZMP|: {s['max_zmp_error_m']:.2e} m")
        lines += ["", "**In the 3D view**", "", *(f"- {text}" for _, text in self.markers()), "", self.LEGEND]
        if self.validation is not None:
            v = self.validation.summary
            lines += ["", "## Validation (MuJoCo)", "", f"- verdict: **{self.validation.verdict}**"]
            options = v.get("options") or {}
            for p in options.get("perturbations") or ():
                lines.append(f"- perturbation: {p.get('kind')}(" + ", ".join(f"{k}={x}" for k, x in p.items()
                                                                              if k != "kind") + ")")
            replans = v.get("replans")
            if replans is not None:
                took = sum(r.get("effect_t_s") is not None for r in replans)
                lines.append(f"- replanning: {len(replans)} replans, {took} took effect"
                             + ("; the planned robot is the plan the loop tracked (tracked.csv)" if took else ""))
            for key, value in (v.get("metrics") or {}).items():
                if isinstance(value, dict):  # a table (per joint, or against the tracked plan): too long here
                    lines.append(f"- {key}: a table, in validation.json")
                else:
                    lines.append(f"- {key}: {value:.4g}" if isinstance(value, float) else f"- {key}: {value}")
        return "\n".join(lines) + "\n"

    def markers(self) -> list[tuple[tuple[str, ...], str]]:
        """(entity paths, what they show) of everything this recording's 3D view draws (the treads
        only on a plan that has some, replanned and commanded footsteps only for a run that has them)."""
        v = self.validation.summary if self.validation is not None else None
        absent = set()
        if not [b for b in ((self.meta.get("terrain") or {}).get("boxes") or []) if b.get("name") != "floor"]:
            absent.add("world/terrain")
        if v is None or not v.get("replans"):
            absent.update(("world/replans/footsteps", "world/replans/horizon"))
        if v is None or not self.validation.pushes():
            absent.add(PUSH_ENTITY)
        if v is None or not v.get("command_changes"):
            absent.update(("world/command", "world/commanded/footsteps"))
        return [(paths, text) for paths, text, with_validation in self.MARKERS
                if (not with_validation or self.validation is not None) and not set(paths) <= absent]

    # ------------------------------------------------------------------ layout
    def _view(self, origin: str, name: str, *series, **kwargs) -> rrb.TimeSeriesView:
        """A time-series view whose y range (:func:`plot_range` of ``series``) has labelled ticks."""
        span = plot_range(*series)
        return rrb.TimeSeriesView(origin=origin, name=name, axis_y=None if span is None else rrb.ScalarAxis(range=span),
                                  **kwargs)

    def _joint_angle_tabs(self) -> list:
        """One tab per leg, its joints' angles one under the other: each plot is as wide as the
        tab, wide enough for Rerun to label the time axis (a label needs 60 px per tick)."""
        return [rrb.Vertical(*(self._view(f"plots/joint_angles/{j}", f"{j} [rad]", self.table.get(j), self._sim(j))
                               for j in self.legs[side]), name=f"{side} leg joint angles") for side in SIDES]
