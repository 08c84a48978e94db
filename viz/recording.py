"""A Rerun recording of a plan, and of its simulated replay when there is one.

:func:`record_plan` draws a planar plan as below, a 3D plan (``base_qw`` in its columns: Talos)
with the robot's URDF meshes (:mod:`walkgen.viz.recording3d`). One time line, ``time`` (seconds), with
one sample per plan sample. Entity paths of a planar plan (see :data:`PLAN_ENTITIES` and
:data:`VALIDATION_ENTITIES`):

- ``world/ground``; ``world/support/left``, ``world/support/right`` (each foot's support area
  while on the ground) and ``world/support/polygon`` (their convex hull);
- ``world/planned/{trunk,left_leg,right_leg,joints,com,com_ground}``: the planned robot drawn
  from the model's geometry (:mod:`walkgen.viz.kinematics`), its centre of mass and its ground projection;
- ``world/zmp/desired``, ``world/zmp/planned``: the desired and the planned ZMP on the ground;
- with a validation: ``world/simulated/...`` (the MuJoCo robot, another colour) and
  ``world/cop/measured``;
- time series under ``plots/``: ``base_x`` (the paper's Fig. 6), ``base_z``, ``base_pitch``,
  ``zmp_x`` (desired, planned, measured CoP), ``joint_angles/<joint>/{planned,simulated}``,
  ``joint_torques/<joint>``, ``contact_force/{left,right}``;
- ``summary``: a text panel with the plan's and the validation's numbers.

A blueprint lays it out: the 3D view on the left, the plots in tabs on the right.
"""

from __future__ import annotations

import os
import shutil
import sys
import uuid
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from walkgen.models.description import SIDES
from walkgen.planner.plan import read_plan_csv
from walkgen.viz.kinematics import contacts, robot_for_plan, stick_pose, support_rectangle
from walkgen.viz.trace import Validation, read_validation
from walkgen.atomic import atomic_path
from walkgen.errors import PlanFileError, WalkgenError
from walkgen.viz.terrain import log_terrain, on_zmp_plane

TIMELINE = "time"
SPAWN_FLUSH_TIMEOUT = 60.0  # [s] to hand the data to a spawned viewer
APPLICATION_ID = "walkgen"

#: RGBA colours; planned and simulated robots must read apart at a glance.
COLORS = {
    "planned": {None: (31, 119, 180, 255), "left": (31, 119, 180, 255), "right": (125, 175, 220, 255)},
    "simulated": {None: (230, 110, 0, 255), "left": (230, 110, 0, 255), "right": (255, 185, 110, 255)},
}
# Rerun draws points and lines opaque (alpha is ignored), so where the two robots agree one hides
# the other: the planned links are the thicker, the simulated joints the larger balls, so both show.
RADII = {"planned": 0.018, "simulated": 0.010}  # [m] line radius of the links
JOINT_RADII = {"planned": 0.022, "simulated": 0.030}  # [m] joint balls
GROUND = (200, 200, 200, 255)
SUPPORT = {"left": (60, 160, 60, 110), "right": (150, 200, 60, 110)}
SIDE_SERIES = {"left": (44, 160, 44, 255), "right": (214, 39, 40, 255)}  # per-leg series (torques, forces)
ZMP_DESIRED = (240, 190, 0, 255)  # yellow: reads on the grey ground and on the viewer's dark plots
ZMP_PLANNED = (31, 119, 180, 255)
COP_MEASURED = (230, 110, 0, 255)
COM_GROUND = (150, 60, 170, 255)
_LIFT = 0.002  # [m] markers are drawn this far above the ground so that they are not hidden by it

LEG_ENTITIES = {None: "trunk", "left": "left_leg", "right": "right_leg"}


def _robot_entities(prefix: str) -> list[str]:
    return [f"world/{prefix}/{e}" for e in (*LEG_ENTITIES.values(), "joints", "com", "com_ground")]


#: Entities every recording has (joint series are added per joint of the plan).
PLAN_ENTITIES = (
    "world/ground", "world/support/left", "world/support/right", "world/support/polygon",
    *_robot_entities("planned"), "world/zmp/desired", "world/zmp/planned",
    "plots/base_x/planned", "plots/base_z/planned", "plots/base_pitch/planned",
    "plots/zmp_x/desired", "plots/zmp_x/planned", "summary",
)
#: Entities added by a validation run.
VALIDATION_ENTITIES = (
    *_robot_entities("simulated"), "world/cop/measured",
    "plots/base_x/simulated", "plots/base_z/simulated", "plots/base_pitch/simulated",
    "plots/zmp_x/measured_cop", "plots/contact_force/left", "plots/contact_force/right",
)


def joint_entities(joint_names, validation: bool) -> list[str]:
    """Per-joint series entity paths."""
    out = []
    for j in joint_names:
        out.append(f"plots/joint_angles/{j}/planned")
        if validation:
            out += [f"plots/joint_angles/{j}/simulated", f"plots/joint_torques/{j}"]
    return out


# ---------------------------------------------------------------------- public entry
def record_plan(plan_path: str | Path, validation_dir: str | Path | None = None, output: str | Path | None = None,
                spawn: bool = False) -> Path | None:
    """Write the recording of ``plan_path`` (and of the validation in ``validation_dir``).

    Saved headless to ``output`` (default: ``walk.rrd`` beside the plan), atomically, and its
    path returned; with ``spawn`` the Rerun viewer is opened instead and None returned.
    Raises :class:`~walkgen.errors.PlanFileError` for an unreadable plan or validation folder,
    :class:`~walkgen.errors.WalkgenError` when ``spawn`` cannot start the viewer.
    """
    table = read_plan_csv(plan_path)
    validation = read_validation(validation_dir) if validation_dir is not None else None
    scene = make_scene(table, validation)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    blueprint = scene.blueprint()
    if spawn:
        _spawn_viewer(rec, blueprint)
        scene.log(rec)
        try:
            rec.flush(timeout_sec=SPAWN_FLUSH_TIMEOUT)  # a viewer that died must not hang the command
        except RuntimeError as exc:
            raise WalkgenError(f"the Rerun viewer did not take the recording ({exc}); write the recording "
                               f"instead (without --spawn) and open it with: rerun FILE.rrd") from None
        return None
    output = Path(output) if output is not None else Path(plan_path).with_name("walk.rrd")
    with atomic_path(output) as tmp:
        rec.save(tmp, default_blueprint=blueprint)
        scene.log(rec)
        rec.disconnect()  # writes the footer; the file is complete only after this
    return output


def make_scene(table, validation: Validation | None = None):
    """The scene of a plan: drawn as segments (planar plans) or with the robot's meshes (3D plans,
    :class:`walkgen.viz.recording3d.SpatialScene`). Raises :class:`PlanFileError` when the validation is
    of the other kind."""
    if validation is not None and validation.trace.planar != table.planar:
        kinds = {True: "planar", False: "3D"}
        raise PlanFileError(f"the validation in {validation.folder!r} is of a {kinds[validation.trace.planar]} run; "
                            f"plan {table.path!r} is {kinds[table.planar]}")
    if table.planar:
        return _Scene(table, validation)
    from walkgen.viz.recording3d import SpatialScene

    return SpatialScene(table, validation)


def viewer_executable() -> str | None:
    """The Rerun viewer: on PATH, or beside this Python (a virtual environment not activated)."""
    found = shutil.which("rerun")
    if found:
        return found
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.is_file() else None


def _spawn_viewer(rec, blueprint) -> None:
    if sys.platform.startswith("linux") and not any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY")):
        raise WalkgenError("cannot open the Rerun viewer: no display (neither DISPLAY nor WAYLAND_DISPLAY is "
                           "set); write the recording instead (without --spawn) and open it where there is one")
    executable = viewer_executable()
    try:
        rr.spawn(recording=rec, default_blueprint=blueprint, executable_path=executable)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise WalkgenError(f"cannot open the Rerun viewer ({first}); write the recording instead "
                           f"(without --spawn) and open it with: rerun FILE.rrd") from None


# ---------------------------------------------------------------------- content
def _convex_hull(points: np.ndarray) -> np.ndarray:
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


def _on_ground(xy: np.ndarray, lift: float = _LIFT) -> np.ndarray:
    return np.column_stack([xy[:, 0], xy[:, 1], np.full(len(xy), lift)])


class _Scene:
    """Everything one recording of a planar plan shows, computed once, logged by :meth:`log`."""

    LEGEND = ("Planned robot: blue, thick (right leg lighter); simulated robot: orange, thin, large joint balls; "
              "in the plots planned is the wide blue line under the simulated orange one. "
              "Yellow: desired ZMP, blue dot: planned ZMP, orange dot: measured CoP, purple: CoM on the ground, "
              "green: support areas and polygon.")

    def __init__(self, table, validation: Validation | None):
        self._setup(table, validation)
        self.pose = stick_pose(self.robot, table.q())
        self.contact = contacts(table, self.pose)
        self.joint_names = list(table.coordinate_names[3:])
        self.sim_pose = None
        if self.sim is not None:
            self.sim_pose = stick_pose(self.robot, np.column_stack([self.sim[n] for n in table.coordinate_names]))

    def _setup(self, table, validation: Validation | None) -> None:
        """What every scene has: the plan, its robot, and the replay on the plan's time line.

        The replay may go on after the plan (settling); the recording keeps the plan's time line,
        so only the simulated samples within the plan's horizon (``self.sim_keep``) are shown.
        """
        self.table = table
        self.validation = validation
        self.meta = table.meta or {}
        self.robot = robot_for_plan(table, self.meta)
        self.t = table.t
        self.sim = self.sim_keep = None
        if validation is not None:
            tr = validation.trace
            self.sim_keep = tr.t <= self.t[-1] + 1e-9
            self.sim = {name: col[self.sim_keep] for name, col in tr.columns.items()}

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _times(t: np.ndarray):
        # Whole nanoseconds, rounded (Rerun truncates float seconds: 0.015 s would become 14999999 ns).
        return [rr.TimeColumn(TIMELINE, duration=np.round(np.asarray(t, float) * 1e9).astype(np.int64)
                              .astype("timedelta64[ns]"))]

    def _series(self, rec, path: str, t, values, color, name: str, width: float = 1.5) -> None:
        rec.log(path, rr.SeriesLines(colors=[color], names=[name], widths=[width]), static=True)
        rec.send_columns(path, indexes=self._times(t), columns=rr.Scalars.columns(scalars=np.asarray(values, float)))

    def _robot(self, rec, prefix: str, pose, t) -> None:
        colors = COLORS[prefix]
        for side, entity in LEG_ENTITIES.items():
            pts = pose.side(side)  # (T, k, 2, 3)
            path = f"world/{prefix}/{entity}"
            rec.log(path, rr.LineStrips3D.from_fields(colors=[colors[side]], radii=[RADII[prefix]]), static=True)
            rec.send_columns(path, indexes=self._times(t),
                             columns=rr.LineStrips3D.columns(strips=list(pts.reshape(-1, 2, 3)))
                             .partition([pts.shape[1]] * len(t)))
        joints = pose.joints
        rec.log(f"world/{prefix}/joints", rr.Points3D.from_fields(colors=[colors[None]], radii=[JOINT_RADII[prefix]]),
                static=True)
        rec.send_columns(f"world/{prefix}/joints", indexes=self._times(t),
                         columns=rr.Points3D.columns(positions=joints.reshape(-1, 3)).partition([joints.shape[1]] * len(t)))
        self._points(rec, f"world/{prefix}/com", t, pose.com, colors[None], 0.03)
        self._points(rec, f"world/{prefix}/com_ground", t, _on_ground(pose.com[:, :2], 2 * _LIFT), COM_GROUND, 0.02)

    def _points(self, rec, path: str, t, positions: np.ndarray, color, radius: float) -> None:
        """One point per sample; samples with a NaN position are logged empty."""
        valid = np.all(np.isfinite(positions), axis=1)
        rec.log(path, rr.Points3D.from_fields(colors=[color], radii=[radius]), static=True)
        rec.send_columns(path, indexes=self._times(t),
                         columns=rr.Points3D.columns(positions=positions[valid]).partition(valid.astype(int)))

    # ------------------------------------------------------------------ logging
    def log(self, rec) -> None:
        table, t = self.table, self.t
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._ground(rec)
        log_terrain(rec, self.meta, self.robot)  # treads and footsteps, from plan.json
        self._support(rec)
        self._robot(rec, "planned", self.pose, t)
        y = np.zeros(len(t)) if table.get("zmp_ref_y") is None else table.get("zmp_ref_y")
        self._points(rec, "world/zmp/desired", t,
                     on_zmp_plane(_on_ground(np.column_stack([table.get("zmp_ref_x"), y]), 3 * _LIFT), table),
                     ZMP_DESIRED, 0.025)
        y = np.zeros(len(t)) if table.get("zmp_y") is None else table.get("zmp_y")
        zmp_x = table.get("zmp_x", table.get("zmp_ref_x"))
        self._points(rec, "world/zmp/planned", t, on_zmp_plane(_on_ground(np.column_stack([zmp_x, y]), 4 * _LIFT), table),
                     ZMP_PLANNED, 0.018)

        planned, simulated = ZMP_PLANNED, COLORS["simulated"][None]  # opaque colours for the plots
        for name, unit in (("base_x", "m"), ("base_z", "m"), ("base_pitch", "rad")):
            self._series(rec, f"plots/{name}/planned", t, table.get(name), planned, f"{name} planned [{unit}]", 3.5)
        self._series(rec, "plots/zmp_x/desired", t, table.get("zmp_ref_x"), ZMP_DESIRED, "desired ZMP x [m]", 1.0)
        self._series(rec, "plots/zmp_x/planned", t, zmp_x, planned, "planned ZMP x [m]", 3.5)
        for j in self.joint_names:
            self._series(rec, f"plots/joint_angles/{j}/planned", t, table.get(j), planned, f"{j} planned [rad]", 3.5)
        if self.validation is not None:
            self._log_validation(rec, planned, simulated)
        rec.log("summary", rr.TextDocument(self.summary_markdown(), media_type=rr.MediaType.MARKDOWN), static=True)

    def _ground(self, rec) -> None:
        lo, hi = self.pose.extent()
        margin = 0.5
        half_y = max(0.5, 2 * self.robot.sole_width)
        center = [(lo[0] + hi[0]) / 2, 0.0, -0.005]
        rec.log("world/ground", rr.Boxes3D(centers=[center], half_sizes=[[(hi[0] - lo[0]) / 2 + margin, half_y, 0.005]],
                                           colors=[GROUND], fill_mode=rr.components.FillMode.Solid), static=True)

    def _support(self, rec) -> None:
        t = self.t
        hulls, rects = [], {}
        for side in SIDES:
            rects[side] = support_rectangle(self.robot, self.pose.soles[side], self.pose.sole_rotations[side])
            on = self.contact[side]
            r = rects[side][on]
            center = r.mean(axis=1)
            center[:, 2] = _LIFT / 2
            ex = r[:, 1] - r[:, 0]
            yaw = np.arctan2(ex[:, 1], ex[:, 0])
            path = f"world/support/{side}"
            rec.log(path, rr.Boxes3D.from_fields(colors=[SUPPORT[side]], fill_mode=rr.components.FillMode.Solid),
                    static=True)
            half = np.tile([self.robot.sole_length / 2, self.robot.sole_width / 2, _LIFT / 2], (len(r), 1))
            rec.send_columns(path, indexes=self._times(t), columns=rr.Boxes3D.columns(
                centers=center, half_sizes=half,
                rotation_axis_angles=[rr.RotationAxisAngle(axis=[0, 0, 1], radians=a) for a in yaw],
            ).partition(on.astype(int)))
        for k in range(len(t)):
            pts = np.concatenate([rects[s][k, :, :2] for s in SIDES if self.contact[s][k]] or [np.zeros((0, 2))])
            hulls.append(_on_ground(_convex_hull(pts), 1.5 * _LIFT) if len(pts) else np.zeros((0, 3)))
        rec.log("world/support/polygon", rr.LineStrips3D.from_fields(colors=[(40, 120, 40, 255)], radii=[0.004]),
                static=True)
        present = [len(h) > 0 for h in hulls]
        rec.send_columns("world/support/polygon", indexes=self._times(t),
                         columns=rr.LineStrips3D.columns(strips=[h for h in hulls if len(h)]).partition(
                             np.array(present, dtype=int)))

    def _log_validation(self, rec, planned, simulated) -> None:
        tr = self.sim
        ts = tr["t"]
        self._robot(rec, "simulated", self.sim_pose, ts)
        cop = np.column_stack([tr.get("cop_x"), tr.get("cop_y")])
        self._points(rec, "world/cop/measured", ts, _on_ground(cop, 5 * _LIFT), COP_MEASURED, 0.02)
        for name, unit in (("base_x", "m"), ("base_z", "m"), ("base_pitch", "rad")):
            self._series(rec, f"plots/{name}/simulated", ts, tr.get(name), simulated, f"{name} simulated [{unit}]")
        self._series(rec, "plots/zmp_x/measured_cop", ts, tr.get("cop_x"), COP_MEASURED, "measured CoP x [m]")
        for j in self.joint_names:
            self._series(rec, f"plots/joint_angles/{j}/simulated", ts, tr.get(j), simulated, f"{j} simulated [rad]")
            tau = tr.get(f"tau_{j}")
            if tau is not None:
                color = SIDE_SERIES["left" if j.startswith("l_") else "right"]
                self._series(rec, f"plots/joint_torques/{j}", ts, tau, color, f"{j} torque [N m]")
        for side in SIDES:
            self._series(rec, f"plots/contact_force/{side}", ts, tr.get(f"fz_{side}"), SIDE_SERIES[side],
                         f"{side} foot Fz [N]")
        self._log_fall(rec)

    def _log_fall(self, rec) -> None:
        """An error event at the fall, on the plan's nearest sample."""
        if not self.validation.walked and self.validation.fall_time is not None:
            fall = self.validation.fall_time
            reason = self.validation.fall_reason or "fell"
            # On the plan's nearest sample (a fall while settling is shown at the plan's end).
            k = min(int(np.searchsorted(self.t, fall)), len(self.t) - 1)
            rec.set_time(TIMELINE, duration=np.timedelta64(int(round(self.t[k] * 1e9)), "ns"))
            rec.log("events", rr.TextLog(f"the simulated robot fell at t = {fall:.3f} s: {reason}",
                                         level=rr.TextLogLevel.ERROR))

    # ------------------------------------------------------------------ text and layout
    def summary_markdown(self) -> str:
        s = self.meta.get("summary", {})
        lines = [f"## Plan `{Path(self.table.path).name}`", "",
                 f"- robot: {self.robot.name}, {self.robot.total_mass:.1f} kg",
                 f"- {len(self.t)} samples, {self.t[-1] - self.t[0]:.2f} s at {self.table.dt * 1e3:g} ms"]
        if "method" in self.meta:
            lines.append(f"- method: {self.meta['method']}")
        if "max_zmp_error_m" in s:
            lines.append(f"- max |planned ZMP - desired ZMP|: {s['max_zmp_error_m']:.2e} m")
        lines += ["", self.LEGEND]
        if self.validation is not None:
            v = self.validation.summary
            lines += ["", "## Validation (MuJoCo)", "",
                      f"- walked: **{'yes' if self.validation.walked else 'no'}**"]
            if not self.validation.walked:
                val = self.validation
                lines.append(f"- fell at t = {val.fall_time} s: {val.fall_reason}"
                             + (f" ({val.fall_message})" if val.fall_message else ""))
            for key, value in (v.get("metrics") or {}).items():
                if isinstance(value, dict):  # per joint: too long for the panel
                    lines.append(f"- {key}: per joint, in validation.json")
                else:
                    lines.append(f"- {key}: {value:.4g}" if isinstance(value, float) else f"- {key}: {value}")
        return "\n".join(lines) + "\n"

    def blueprint(self) -> rrb.Blueprint:
        lo, hi = self.pose.extent()
        mid = (lo + hi) / 2
        width = hi[0] - lo[0]
        # From the robot's right side (-y), a little above, framing the whole walk.
        eye = rrb.EyeControls3D(position=[mid[0], -(0.9 * width + 1.0), 1.0], look_target=[mid[0], 0.0, 0.4],
                                eye_up=[0.0, 0.0, 1.0])
        scene3d = rrb.Spatial3DView(origin="world", name="walk: planned (blue) and simulated (orange)",
                                    eye_controls=eye)
        overview = rrb.Vertical(
            rrb.TimeSeriesView(origin="plots/base_x", name="Fig. 6: base x, x1 [m]"),
            rrb.TimeSeriesView(origin="plots/zmp_x", name="ZMP x: desired, planned, measured CoP [m]"),
            name="base x and ZMP")
        joints = rrb.Grid(*(rrb.TimeSeriesView(origin=f"plots/joint_angles/{j}", name=f"{j} [rad]")
                            for j in self.joint_names), grid_columns=2, name="joint angles")
        tabs = [overview, joints]
        if self.validation is not None:
            tabs.append(rrb.TimeSeriesView(origin="plots/joint_torques", name="joint torques (simulated) [N m]"))
        tabs.append(rrb.Vertical(
            rrb.TimeSeriesView(origin="plots/base_z", name="base height [m]"),
            rrb.TimeSeriesView(origin="plots/base_pitch", name="base pitch [rad]"),
            *([rrb.TimeSeriesView(origin="plots/contact_force", name="foot normal force [N]")]
              if self.validation is not None else []),
            name="base and contact"))
        left = rrb.Vertical(scene3d, rrb.TextDocumentView(origin="summary", name="summary"), row_shares=[3, 1])
        return rrb.Blueprint(rrb.Horizontal(left, rrb.Tabs(*tabs, active_tab=0), column_shares=[3, 2]),
                             rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                             rrb.TimePanel(timeline=TIMELINE, state="collapsed"))
