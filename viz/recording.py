"""A Rerun recording of a plan, and of its simulated replay when there is one: every robot drawn
with its URDF's visual geometry (meshes, or the boxes and cylinders of the paper biped's generated
URDF), placed by Pinocchio's forward kinematics of the plan at every sample.

One time line, ``time`` (seconds), one sample per plan sample. Entity paths (see
:func:`plan_entities`, :func:`validation_entities` and :func:`joint_entities`):

- ``world/ground``; ``world/support/left``, ``world/support/right`` (each sole's
  ``sole_length`` x ``sole_width`` support area, turned with the foot, while it is on the ground)
  and ``world/support/polygon`` (their convex hull);
- ``world/planned/robot``: the URDF's visuals, static (:mod:`walkgen.viz.meshes`:
  ``world/planned/robot/visual_geometries/<link>/visual_0``), each in the transform frame
  ``planned/<link>``; ``world/planned/tf/<link>``: that frame's placement in the world at every
  sample; ``world/planned/{com,com_ground}``: the centre of mass and its ground projection;
- ``world/zmp/desired``, ``world/zmp/planned``: the desired and the planned ZMP on the ground;
- with a validation: ``world/simulated/robot`` and ``world/simulated/tf/<link>`` (the MuJoCo run:
  the same visuals, translucent orange, frames ``simulated/<link>``),
  ``world/simulated/{com,com_ground}``, ``world/cop/measured``;
- time series under ``plots/``: the base's coordinates (``base_x``, ``base_z``, ``base_pitch``,
  and for a robot that also moves along y ``base_y`` and ``base_roll``; each ``planned``,
  ``simulated``), the ZMP along each of the robot's horizontal axes (``zmp_x``, ``zmp_y``:
  ``desired``, ``planned``, ``measured_cop``), ``joint_angles/<leg joint>/{planned,simulated}``,
  ``joint_torques/<leg joint>``, ``contact_force/{left,right}``;
- ``summary``: the plan's and the validation's numbers.

Which series there are follows from the robot's root (its horizontal axes,
:attr:`walkgen.models.root.Root.horizontal`), not from a kind of robot. A blueprint lays it out:
the 3D view on the left, over a view of the ground from above (the robots left out, so that the
feet do not hide the ZMP: every footprint and the ZMP, CoP and CoM paths up to the time cursor)
and the summary; the plots in tabs on the right.

Why the simulated robot is a translucent copy of the visuals rather than a skeleton: it has the
planned robot's shape, so a difference reads as the same body displaced; and it is translucent
because the two agree to millimetres on a walk that succeeds, where an opaque copy would cover
the planned one (or a skeleton vanish inside it).
"""

from __future__ import annotations

import os
import shutil
import sys
import uuid
from dataclasses import replace
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from walkgen.atomic import atomic_path
from walkgen.errors import PlanFileError, WalkgenError
from walkgen.models.description import SIDES
from walkgen.outputs import RECORDING, VALIDATION_JSON, check_output_file
from walkgen.planner.evaluate import with_motion_zmp
from walkgen.planner.plan import check_unit_quaternions, read_plan_csv
from walkgen.viz.commands import COMMAND_MARKERS
from walkgen.viz.kinematics import base_pitch, base_rpy, contacts, link_poses, robot_for_plan
from walkgen.viz.meshes import link_transform_columns, load_meshes
from walkgen.viz.scene import (
    COLORS,
    COM_GROUND,
    COP_MEASURED,
    ESTIMATED_SERIES,
    GROUND,
    LIFT,
    PUSH_ENTITY,
    SIDE_SERIES,
    SIMULATED_SERIES,
    TIMELINE,
    ZMP_DESIRED,
    ZMP_PLANNED,
    Scene,
    on_ground,
)
from walkgen.viz.terrain import REPLAN_MARKERS, TERRAIN_MARKERS, log_terrain, on_zmp_plane
from walkgen.viz.trace import Validation, read_validation

SPAWN_FLUSH_TIMEOUT = 60.0  # [s] to hand the data to a spawned viewer
APPLICATION_ID = "walkgen"

#: RGBA tint of the simulated robot's meshes (translucent: the planned robot shows through).
SIMULATED_TINT = (230, 110, 0, 110)
#: [m] point radii of the paths in the view of the ground from above (thinner than the markers
#: of the 3D view, so that the paths drawn over each other stay apart).
TRAIL_RADII = {"planned/com_ground": 0.006, "zmp/desired": 0.009, "zmp/planned": 0.006, "cop/measured": 0.003,
               "simulated/com_ground": 0.003}


def base_series(robot) -> tuple:
    """(name, unit) of the base's plotted coordinates: x, z and pitch, and y and roll for a robot
    that moves along y (its root's horizontal axes)."""
    sideways = "y" in robot.root.horizontal
    return (("base_x", "m"), *((("base_y", "m"),) if sideways else ()), ("base_z", "m"),
            *((("base_roll", "rad"),) if sideways else ()), ("base_pitch", "rad"))


def _robot_entities(prefix: str) -> list[str]:
    return [f"world/{prefix}/{e}" for e in ("robot", "com", "com_ground")]


def plan_entities(robot) -> tuple:
    """Entities every recording of ``robot`` has (per-link transforms and per-joint series:
    :func:`joint_entities`)."""
    return ("world/ground", "world/support/left", "world/support/right", "world/support/polygon",
            *_robot_entities("planned"), "world/zmp/desired", "world/zmp/planned",
            *(f"plots/{name}/planned" for name, _ in base_series(robot)),
            *(f"plots/zmp_{a}/{k}" for a in robot.root.horizontal for k in ("desired", "planned")), "summary")


def validation_entities(robot) -> tuple:
    """Entities a validation run adds."""
    return (*_robot_entities("simulated"), "world/cop/measured",
            *(f"plots/{name}/simulated" for name, _ in base_series(robot)),
            *(f"plots/zmp_{a}/measured_cop" for a in robot.root.horizontal),
            "plots/contact_force/left", "plots/contact_force/right")


def joint_entities(joint_names, links, validation: bool) -> list[str]:
    """Per-joint series and per-link transform entity paths."""
    out = [f"world/planned/tf/{link}" for link in links]
    for j in joint_names:
        out.append(f"plots/joint_angles/{j}/planned")
        if validation:
            out += [f"plots/joint_angles/{j}/simulated", f"plots/joint_torques/{j}"]
    if validation:
        out += [f"world/simulated/tf/{link}" for link in links]
    return out


def leg_joints(robot) -> dict:
    """side -> the leg's joints, root to foot (the joints not held in the standing posture)."""
    joints = [j for j in robot.model.names[1 + robot.root.n_joints:] if j not in robot.posture_joints]
    out = {}
    for side in SIDES:
        sole = robot.model.frames[robot.frame_id(robot.sole_frames[side])].parentJoint
        chain = []
        while sole > 0:
            chain.append(robot.model.names[sole])
            sole = robot.model.parents[sole]
        out[side] = [j for j in reversed(chain) if j in joints]
    return out


# ---------------------------------------------------------------------- public entry
def record_plan(plan_path: str | Path, validation_dir: str | Path | None = None, output: str | Path | None = None,
                spawn: bool = False, with_validation: bool = True, robot=None) -> Path | None:
    """Write the recording of ``plan_path`` and of its validation.

    The validation is read from ``validation_dir``, or, when that is None, from the plan's own
    folder if it holds a ``validation.json``; ``with_validation=False`` draws the plan alone.
    A validation of another plan is refused (:class:`~walkgen.errors.PlanFileError`), and so
    is a ``plan.json`` of another plan. The recording records the plan's SHA-256 as the
    recording property ``walkgen`` (``plan_csv_sha256``, and the validation's folder). The robot
    is ``robot`` (a name or a robot file) or, when None, the one the ``plan.json`` beside the
    plan names.

    Saved headless to ``output`` (default: ``walk.rrd`` beside the plan), atomically, and its
    path returned; with ``spawn`` the Rerun viewer is opened instead and None returned.
    Raises :class:`~walkgen.errors.PlanFileError` for an unreadable plan or validation folder,
    :class:`~walkgen.errors.OutputError` for an output that cannot be written (checked before
    any drawing), :class:`~walkgen.errors.WalkgenError` when ``spawn`` cannot start the viewer.
    """
    output = Path(output) if output is not None else Path(plan_path).with_name(RECORDING)
    if not spawn:
        check_output_file(output, "recording")
    table = read_plan_csv(plan_path)
    if with_validation and validation_dir is None and (Path(plan_path).parent / VALIDATION_JSON).is_file():
        validation_dir = Path(plan_path).parent
    validation = read_validation(validation_dir, table.sha256) if with_validation and validation_dir is not None \
        else None
    scene = make_scene(tracked_table(table, validation), validation, robot)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    blueprint = scene.blueprint()
    if spawn:
        _spawn_viewer(rec, blueprint)
        _log_provenance(rec, table, validation)
        scene.log(rec)
        try:
            rec.flush(timeout_sec=SPAWN_FLUSH_TIMEOUT)  # a viewer that died must not hang the command
        except RuntimeError as exc:
            raise WalkgenError(f"the Rerun viewer did not take the recording ({exc}); write the recording "
                               f"instead (without --spawn) and open it with: rerun FILE.rrd") from None
        return None
    with atomic_path(output) as tmp:
        rec.save(tmp, default_blueprint=blueprint)
        _log_provenance(rec, table, validation)
        scene.log(rec)
        rec.disconnect()  # writes the footer; the file is complete only after this
    return output


def tracked_table(table, validation: Validation | None):
    """The plan to draw as planned: ``table``, or, for a replanning replay in which a replan took
    effect, the plan the loop tracked (its ``tracked.csv``: the given plan spliced with each replan),
    with the given plan's ``plan.json`` (its treads and footsteps are drawn as given)."""
    if validation is None or validation.tracked is None:
        return table
    columns = validation.tracked
    if columns["t"].shape != table.t.shape or not np.allclose(columns["t"], table.t, atol=1e-9):
        raise PlanFileError(f"the tracked plan in {validation.folder!r} is not on the sample times of plan "
                            f"{table.path!r}; validate the plan again")
    coordinates = tuple(n for n in table.coordinate_names if n in columns)
    return replace(table, columns=columns, coordinate_names=coordinates)


def _log_provenance(rec, table, validation: Validation | None) -> None:
    """Which files the recording was made from, as the recording property ``walkgen``."""
    values = {"plan_csv": str(table.path), "plan_csv_sha256": table.sha256 or ""}
    if validation is not None:
        values["validation"] = str(validation.folder)
    rr.send_property("walkgen", rr.AnyValues(**values), recording=rec)


def make_scene(table, validation: Validation | None = None, robot=None):
    """The scene of a plan (:class:`RobotScene`). The robot is ``robot`` or the one the plan's
    ``plan.json`` names. Raises :class:`PlanFileError` when there is none, or when
    the validation's trace lacks the robot's coordinates (the run of another robot)."""
    robot = robot_for_plan(table, robot)
    check_unit_quaternions(table, robot.root.quaternion_columns)
    table = with_motion_zmp(table, robot)  # a joint trajectory without ZMP columns: its motion's
    if validation is not None:
        missing = [c for c in robot.coordinate_names if c not in validation.trace.columns]
        if missing:
            raise PlanFileError(f"the validation in {validation.folder!r} is not a run of robot {robot.name!r} "
                                f"(plan {table.path!r}): its sim.csv lacks {', '.join(missing[:3])}"
                                f"{' …' if len(missing) > 3 else ''}")
    return RobotScene(table, validation, robot)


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
class RobotScene(Scene):
    """A plan (and its replay): the robot's URDF visuals placed by forward kinematics at every sample."""

    MARKERS = (
        (("world/planned/robot", "world/planned/tf"), "the URDF's visuals in their own colours: the planned robot",
         False),
        (("world/planned/com",), "blue ball at the height of the centre of mass: the planned centre of mass (CoM)",
         False),
        (("world/planned/com_ground",), "purple dot on the ground: the planned CoM's ground projection", False),
        (("world/zmp/desired",), "yellow dot on the ground: the desired ZMP", False),
        (("world/zmp/planned",), "small blue dot on the ground: the planned ZMP", False),
        (("world/support/left", "world/support/right"),
         "green areas: each sole's support area while it is on the ground (the right sole's lighter)", False),
        (("world/support/polygon",), "dark green outline: the support polygon (the hull of the support areas)",
         False),
        (("world/ground",), "grey box: the ground", False),
        (("world/simulated/robot", "world/simulated/tf"),
         "the same visuals, translucent orange: the simulated robot (MuJoCo; where the two agree the planned "
         "robot shows through)", True),
        (("world/simulated/com",), "orange ball at the height of the centre of mass: the simulated CoM", True),
        (("world/simulated/com_ground",), "purple dot on the ground, beside the planned one: the simulated CoM's "
         "ground projection", True),
        (("world/cop/measured",), "orange dot on the ground: the measured centre of pressure (CoP)", True),
        ((PUSH_ENTITY,), "red arrow pointing at the simulated base: a push while it acts (1 cm per N·s, at least "
         "5 cm)", True),
    ) + TERRAIN_MARKERS + REPLAN_MARKERS + COMMAND_MARKERS
    LEGEND = ("The view of the ground from above leaves the robots out and draws every footprint and the ZMP, "
              "CoP and CoM paths up to the time cursor. In the plots planned is the wide blue line under the "
              "simulated orange one; the joint torques have one colour per joint, the right leg's a lighter shade "
              "of the left's; in the state estimate's tab MuJoCo's value is the wide orange line under the "
              "estimate's thin black one.")

    def __init__(self, table, validation: Validation | None, robot):
        self._setup(table, validation, robot)
        self.meshes = {"planned": load_meshes(self.robot, "world/planned/robot", "planned/")}
        self.links = self.meshes["planned"].links
        self.pose = link_poses(self.robot, self._q(table.columns), self.links)
        self.contact = contacts(table, self.pose)
        self.legs = leg_joints(self.robot)
        # Left and right joint k side by side (the joint-angle grid has two columns).
        self.joint_names = [j for pair in zip(self.legs["left"], self.legs["right"]) for j in pair]
        self.sim_pose = None
        if validation is not None:
            # PlanFileError if a coordinate is missing
            q_sim = validation.trace.q(self.robot.coordinate_names)
            self.meshes["simulated"] = load_meshes(self.robot, "world/simulated/robot", "simulated/")
            self.sim_pose = link_poses(self.robot, q_sim, self.links)

    def _q(self, columns: dict) -> np.ndarray:
        return np.column_stack([columns[name] for name in self.robot.coordinate_names])

    def _zmp(self, columns, prefix: str, fallback=None) -> np.ndarray:
        """(T, 2) the ``<prefix>x`` and ``<prefix>y`` columns on the ground; a robot that does not
        move along y has no y column: 0."""
        out = []
        for a in "xy":
            c = columns.get(f"{prefix}{a}")
            if c is None and fallback is not None:
                c = fallback[:, len(out)]
            out.append(np.zeros(len(self.t)) if c is None else c)
        return np.column_stack(out)

    def _base(self, columns) -> dict:
        """name -> (T,) the plotted base coordinates (:func:`base_series`) of a plan or a trace."""
        out = {name: columns.get(name) for name, _ in base_series(self.robot) if name in ("base_x", "base_y", "base_z")}
        out["base_pitch"] = base_pitch(columns)
        if "y" in self.robot.root.horizontal:
            out["base_roll"] = base_rpy(columns)[:, 0]
        return out

    # ------------------------------------------------------------------ logging
    def log(self, rec) -> None:
        table, t = self.table, self.t
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._ground(rec)
        log_terrain(rec, self.meta, self.robot)  # treads and footsteps, from plan.json
        self._support(rec)
        self._robot(rec, "planned", self.pose, t)
        zmp_ref = self._zmp(table, "zmp_ref_")
        zmp = self._zmp(table, "zmp_", zmp_ref)
        self._points(rec, "world/zmp/desired", t, on_zmp_plane(on_ground(zmp_ref, 3 * LIFT), table),
                     ZMP_DESIRED, 0.025)
        self._points(rec, "world/zmp/planned", t, on_zmp_plane(on_ground(zmp, 4 * LIFT), table),
                     ZMP_PLANNED, 0.018)

        planned = ZMP_PLANNED
        base = self._base(table)
        for name, unit in base_series(self.robot):
            self._series(rec, f"plots/{name}/planned", t, base[name], planned, f"{name} planned [{unit}]", 3.5)
        for k, axis in enumerate(self.robot.root.horizontal):
            self._series(rec, f"plots/zmp_{axis}/desired", t, zmp_ref[:, k], ZMP_DESIRED, f"desired ZMP {axis} [m]",
                         1.0)
            self._series(rec, f"plots/zmp_{axis}/planned", t, zmp[:, k], planned, f"planned ZMP {axis} [m]", 3.5)
        for j in self.joint_names:
            self._series(rec, f"plots/joint_angles/{j}/planned", t, table.get(j), planned, f"{j} planned [rad]", 3.5)
        if self.validation is not None:
            self._log_validation(rec)
        rec.log("summary", rr.TextDocument(self.summary_markdown(), media_type=rr.MediaType.MARKDOWN), static=True)

    def _ground(self, rec) -> None:
        lo, hi = self.pose.extent()
        margin = 0.5
        center = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -0.005]
        half = [(hi[0] - lo[0]) / 2 + margin, max((hi[1] - lo[1]) / 2 + margin, 2 * self.robot.sole_width), 0.005]
        rec.log("world/ground", rr.Boxes3D(centers=[center], half_sizes=[half], colors=[GROUND],
                                           fill_mode=rr.components.FillMode.Solid), static=True)

    def _robot(self, rec, prefix: str, pose, t) -> None:
        meshes = self.meshes[prefix]
        meshes.log(rec, albedo=SIMULATED_TINT if prefix == "simulated" else None)
        times = self._times(t)
        for i, link in enumerate(pose.links):
            rec.send_columns(f"world/{prefix}/tf/{link}", indexes=times,
                             columns=link_transform_columns(meshes, link, pose.translations[:, i],
                                                            pose.quaternions[:, i]))
        self._points(rec, f"world/{prefix}/com", t, pose.com, COLORS[prefix][None], 0.03)
        self._points(rec, f"world/{prefix}/com_ground", t, on_ground(pose.com[:, :2], 2 * LIFT), COM_GROUND, 0.02)

    def _log_validation(self, rec) -> None:
        tr = self.sim
        ts = tr["t"]
        simulated = COLORS["simulated"][None]
        self._robot(rec, "simulated", self.sim_pose, ts)
        cop = np.column_stack([tr["cop_x"], tr["cop_y"]])
        self._points(rec, "world/cop/measured", ts, on_ground(cop, 5 * LIFT), COP_MEASURED, 0.02)
        base = self._base(tr)
        for name, unit in base_series(self.robot):
            self._series(rec, f"plots/{name}/simulated", ts, base[name], simulated, f"{name} simulated [{unit}]")
        for k, axis in enumerate(self.robot.root.horizontal):
            self._series(rec, f"plots/zmp_{axis}/measured_cop", ts, cop[:, k], COP_MEASURED,
                         f"measured CoP {axis} [m]")
        for side in SIDES:
            for j in self.legs[side]:
                self._series(rec, f"plots/joint_angles/{j}/simulated", ts, tr[j], simulated, f"{j} simulated [rad]")
                tau = tr.get(f"tau_{j}")
                if tau is not None:
                    self._series(rec, f"plots/joint_torques/{j}", ts, tau, self._torque_color(j), f"{j} torque [N m]")
            self._series(rec, f"plots/contact_force/{side}", ts, tr["fz_" + side], SIDE_SERIES[side],
                         f"{side} foot Fz [N]")
        self._log_estimate(rec)
        self._log_replans(rec)
        self._log_pushes(rec)
        self._log_fall(rec)

    def _log_estimate(self, rec) -> None:
        """The state estimator's DCM and base velocity against MuJoCo's, per horizontal axis, at its
        ticks (``estimate.csv``), when the replay had the stabilizer."""
        est = self.validation.estimate
        if est is None:
            return
        for a in self.robot.root.horizontal:
            for name, unit in ((f"dcm_{a}", "m"), (f"base_v{a}", "m/s")):
                for who, color, width in (("true", SIMULATED_SERIES, 2.5), ("est", ESTIMATED_SERIES, 1.2)):
                    self._series(rec, f"plots/estimate/{name}/{who}", est["t"], est[f"{who}_{name}"], color,
                                 f"{name} {'MuJoCo' if who == 'true' else 'estimated'} [{unit}]", width)

    # ------------------------------------------------------------------ layout
    def blueprint(self) -> rrb.Blueprint:
        lo, hi = self.pose.extent()
        mid = (lo + hi) / 2
        width = hi[0] - lo[0]
        # From the front right (+x, -y), above the hips: the steps forward and the sway sideways both show.
        eye = rrb.EyeControls3D(position=[mid[0] + 0.3 * width + 0.7, mid[1] - (0.4 * width + 1.6), 1.4],
                                look_target=[mid[0], mid[1], 0.6], eye_up=[0.0, 0.0, 1.0])
        scene3d = rrb.Spatial3DView(origin="world", name="walk: planned (meshes) and simulated (translucent orange)",
                                    eye_controls=eye)
        # The ground from above, without the robots (whose feet hide the ZMP): every footprint, ZMP,
        # CoP and CoM projection up to the time cursor.
        above = rrb.EyeControls3D(position=[mid[0], mid[1], max(1.2, 1.1 * width + 0.4)],
                                  look_target=[mid[0], mid[1], 0.0], eye_up=[1.0, 0.0, 0.0])
        ground = rrb.Spatial3DView(
            origin="world", name="ground from above: footprints, ZMP, CoP, CoM up to now",
            contents=["+ $origin/ground", "+ $origin/support/left", "+ $origin/support/right", "+ $origin/zmp/**",
                      "+ $origin/cop/**", "+ $origin/planned/com_ground", "+ $origin/simulated/com_ground",
                      "+ $origin/footsteps/**", "+ $origin/replans/**",
                      "+ $origin/commanded/**"],
            overrides={f"/world/{path}": rr.Points3D.from_fields(radii=[radius])
                       for path, radius in TRAIL_RADII.items()},
            eye_controls=above, line_grid=False,
            time_ranges=rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                             end=rrb.TimeRangeBoundary.cursor_relative()))
        table, sim = self.table, self._sim
        horizontal = self.robot.root.horizontal
        base = self._base(table)
        sim_base = self._base(self.sim) if self.sim is not None else {}

        def view(name: str, title: str):
            return self._view(f"plots/{name}", title, base[name], sim_base.get(name))

        zmp = {a: (table.get(f"zmp_ref_{a}"), table.get(f"zmp_{a}"), sim(f"cop_{a}")) for a in horizontal}
        overview = rrb.Vertical(
            *(view(f"base_{a}", f"base {a} [m]") for a in horizontal),
            *(self._view(f"plots/zmp_{a}", f"ZMP {a}: desired, planned, measured CoP [m]", *zmp[a])
              for a in horizontal),
            name="base and ZMP")
        tabs = [overview, *self._joint_angle_tabs()]
        if self.validation is not None:
            tabs.append(rrb.Vertical(*(
                self._view("plots/joint_torques", f"{side} leg torques (simulated) [N m]",
                           *(sim(f"tau_{j}") for j in self.legs[side]),
                           contents=[f"$origin/{j}" for j in self.legs[side]]) for side in SIDES),
                name="leg joint torques"))
        tabs.append(rrb.Vertical(
            view("base_z", "base height [m]"),
            *((view("base_roll", "base roll [rad]"),) if "base_roll" in base else ()),
            view("base_pitch", "base pitch [rad]"),
            *([self._view("plots/contact_force", "foot normal force [N]", sim("fz_left"), sim("fz_right"))]
              if self.validation is not None else []),
            name="base and contact"))
        est = self.validation.estimate if self.validation is not None else None
        if est is not None:  # the state estimate against MuJoCo's state
            tabs.append(rrb.Vertical(*(
                self._view(f"plots/estimate/{name}", f"{label} {a}: MuJoCo (wide) and estimated [{unit}]",
                           est[f"true_{name}"], est[f"est_{name}"])
                for a in horizontal
                for name, label, unit in ((f"dcm_{a}", "DCM", "m"), (f"base_v{a}", "base velocity", "m/s"))),
                name="state estimate"))
        if self.validation is not None:  # the replans, the commands' changes, the fall: one line each
            tabs.append(rrb.TextLogView(origin="events", name="events (replans, commands, fall)"))
        left = rrb.Vertical(scene3d, rrb.Horizontal(ground, rrb.TextDocumentView(origin="summary", name="summary")),
                            row_shares=[3, 2])
        return rrb.Blueprint(rrb.Horizontal(left, rrb.Tabs(*tabs, active_tab=0), column_shares=[3, 2]),
                             rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                             rrb.TimePanel(timeline=TIMELINE, state="collapsed"))
