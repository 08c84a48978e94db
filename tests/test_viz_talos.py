"""The Rerun recording of a 3D plan (Talos): the robot drawn with its URDF meshes.

Recordings are read back with Rerun's own reader. The walk is a short one (2 steps), planned once
for the module; the link transforms are checked against an independent Pinocchio forward
kinematics of the plan's columns, and the soles against the ground while they are in contact.
"""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pinocchio as pin
import pytest
import rerun as rr
from helpers import write_validation_folder
from viz_checks import check_fig7_size

from walkgen.errors import PlanFileError
from walkgen.models import load_robot
from walkgen.planner.plan import read_plan_csv

FLOAT32 = 2e-6  # [m] Rerun stores translations and quaternions as float32


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def short_talos_plan(tmp_path_factory):
    """(Plan, path to plan.csv) of a 2-step Talos walk (bvp planner)."""
    from walkgen.planner import WalkDescription, plan_walk

    plan = plan_walk(WalkDescription.for_robot("talos", steps=2), "bvp")
    out = tmp_path_factory.mktemp("talos_short")
    plan.write(out)
    return plan, out / "plan.csv"


def _fake_talos_validation(plan_csv, folder, fall_time=None):
    """A 3D validation folder in ``sim.csv`` format: the plan with small offsets (no simulator):
    the base moved and turned a little about z (a unit quaternion), the joints offset."""
    table = read_plan_csv(plan_csv)
    c, t = table.columns, table.t
    keep = np.ones(len(t), bool) if fall_time is None else t <= fall_time
    cols = {"t": t}
    yaw = 0.02 * np.sin(t)
    for name in table.coordinate_names:
        cols[name] = c[name].copy()
    cols["base_x"] = c["base_x"] + 0.01 * np.sin(t)
    cols["base_y"] = c["base_y"] - 0.005
    cols["base_qz"], cols["base_qw"] = np.sin(yaw / 2), np.cos(yaw / 2)  # the plan's base is level
    for name in table.coordinate_names[7:]:
        cols[name] = c[name] + 0.01 * np.sin(2 * t)
    cols["cop_x"] = c["zmp_x"] + 0.005 * np.sin(7 * t)
    cols["cop_y"] = c["zmp_y"] - 0.004
    cols["cop_x"][50:55] = np.nan  # no contact for a moment
    cols["fz_left"] = 450.0 * c["left_contact"]
    cols["fz_right"] = 450.0 * c["right_contact"]
    for name in table.coordinate_names[7:]:
        cols[f"tau_{name}"] = 20 * np.sin(3 * t + len(name))
    fall = None if fall_time is None else {"time_s": fall_time, "reason": "trunk_rolled_over", "message": "test"}
    summary = {"walked": fall_time is None, "fall": fall,
               "metrics": {"cop_x_rms_error_m": 0.004, "peak_torque_Nm": {"leg_left_4_joint": 130.0}}}
    return write_validation_folder(folder, plan_csv, cols, summary, keep)


@pytest.fixture(scope="module")
def fake_talos_validation(short_talos_plan, tmp_path_factory):
    return _fake_talos_validation(short_talos_plan[1], tmp_path_factory.mktemp("talos_fake_validation"))


@pytest.fixture(scope="module")
def talos_recording(short_talos_plan, fake_talos_validation, tmp_path_factory):
    """(path, read-back) of the recording of the short walk with its fake validation."""
    from walkgen.viz.recording import record_plan

    path = record_plan(short_talos_plan[1], fake_talos_validation,
                       tmp_path_factory.mktemp("talos_rrd") / "walk.rrd")
    return path, _Rrd(path)


# ---------------------------------------------------------------------- reading back
class _Rrd:
    """A recording read back with Rerun's reader: its entities at once; per entity, its times and
    component columns when first asked for (reading every chunk takes about a second)."""

    def __init__(self, path):
        from rerun.chunk import RrdReader

        self.reader = RrdReader(path)
        self.store = self.reader.store()
        self.entities = {str(p) for p in self.store.schema().entity_paths()}
        self._read = None

    @property
    def times(self) -> dict:
        """entity -> sorted unique times [ns] on the time line."""
        return self._chunks()[0]

    @property
    def static(self) -> dict:
        """entity -> {component: last static value (a list of instances)}."""
        return self._chunks()[1]

    @property
    def temporal(self) -> dict:
        """entity -> {component: (times [ns], values)}."""
        return self._chunks()[2]

    def _chunks(self):
        if self._read is not None:
            return self._read
        times: dict = {}
        static: dict = {}
        temporal: dict = {}
        for chunk in self.store.stream().collect().stream():
            rb = chunk.to_record_batch()
            path = str(chunk.entity_path)
            comps = [n for n in rb.schema.names if ":" in n]
            if chunk.is_static:
                for name in comps:
                    last = rb.column(name)[rb.num_rows - 1]
                    # Mesh files: their sizes in bytes, not the bytes.
                    value = [len(blob) for blob in last.values] if name.endswith(":blob") else last.as_py()
                    static.setdefault(path, {})[name] = value
                continue
            t = rb.column("time").cast("int64").to_numpy()
            times[path] = np.unique(np.concatenate([times.get(path, t[:0]), t]))
            for name in comps:
                prev_t, prev_v = temporal.setdefault(path, {}).get(name, (t[:0], []))
                temporal[path][name] = (np.concatenate([prev_t, t]), prev_v + rb.column(name).to_pylist())
        self._read = times, static, temporal
        return self._read

    def column(self, entity: str, component: str):
        """(times [ns], (T, ...) array) of one single-instance component; empty rows left out."""
        t, values = self.temporal[entity][component]
        order = [k for k in np.argsort(t, kind="stable") if values[k]]
        return t[order], np.array([values[k][0] for k in order], dtype=float)

    def under(self, prefix: str) -> set:
        return {p for p in self.entities if p.startswith(prefix)}


def _plan_times_ns(plan_csv):
    return np.round(read_plan_csv(plan_csv).t * 1e9).astype(np.int64)


def _urdf_mesh_links():
    """Links of the Talos URDF with a mesh visual, read from the file itself."""
    import xml.etree.ElementTree as ET

    root = ET.parse(load_robot("talos").urdf.urdf).getroot()
    return {link.get("name") for link in root.iter("link")
            if any(v.find("geometry/mesh") is not None for v in link.findall("visual"))}


# ---------------------------------------------------------------------- the recording
@pytest.mark.xdist_group("talos_recording")
def test_talos_recording_has_the_meshes_and_one_sample_per_plan_sample(short_talos_plan, talos_recording):
    from walkgen.viz.recording import joint_entities, leg_joints, plan_entities, validation_entities

    plan, plan_csv = short_talos_plan
    path, rrd = talos_recording
    assert rrd.reader.blueprints(), "the recording carries no blueprint"
    robot = load_robot("talos")
    legs = leg_joints(robot)
    assert [len(legs[s]) for s in ("left", "right")] == [6, 6]
    tree = rr.urdf.UrdfTree.from_file_path(load_robot("talos").urdf.urdf)
    links = {tree.root_link().name} | {j.child_link for j in tree.joints()}
    expected = {f"/{p}" for p in (*plan_entities(robot), *validation_entities(robot),
                                  *joint_entities(legs["left"] + legs["right"], sorted(links), True))}
    assert expected <= rrd.entities, f"missing entities: {sorted(expected - rrd.entities)}"
    # Every mesh visual of the URDF, in both copies, as an Asset3D with its mesh bytes.
    mesh_links = _urdf_mesh_links()
    assert len(mesh_links) > 40
    for copy in ("planned", "simulated"):
        meshes = {p for p in rrd.under(f"/world/{copy}/robot/visual_geometries/")
                  if "Asset3D:blob" in rrd.static.get(p, {})}
        assert {p.split("/")[-2] for p in meshes} == mesh_links, copy
        assert all(rrd.static[p]["Asset3D:blob"][0] > 1000 for p in meshes)
    assert not rrd.under("/world/planned/robot/collision_geometries"), "collision meshes are not drawn"
    # One sample per plan sample, on one time line, and nothing else on it.
    t_plan = _plan_times_ns(plan_csv)
    for entity in ("/world/planned/tf/leg_left_6_link", "/world/planned/tf/base_link", "/world/simulated/tf/base_link",
                   "/world/support/left", "/world/zmp/desired", "/world/zmp/planned", "/world/cop/measured",
                   "/world/planned/com_ground", "/plots/base_y/planned", "/plots/zmp_y/measured_cop",
                   "/plots/joint_angles/leg_right_4_joint/simulated", "/plots/joint_torques/leg_left_4_joint"):
        assert np.array_equal(rrd.times[entity], t_plan), f"{entity}: not one sample per plan sample"
    assert np.array_equal(np.unique(np.concatenate(list(rrd.times.values()))), t_plan)
    # Posture joints (arms, head) are not plotted: the plots are the legs'.
    assert not rrd.under("/plots/joint_angles/arm_left_1_joint")


@pytest.mark.xdist_group("talos_recording")
def test_meshes_sit_in_the_frames_the_transforms_place(talos_recording):
    """Each mesh's CoordinateFrame is a frame that a transform places in the world."""
    from walkgen.viz.meshes import WORLD_FRAME

    _, rrd = talos_recording
    for copy in ("planned", "simulated"):
        placed = {}
        for entity in rrd.under(f"/world/{copy}/tf/"):
            _, child = rrd.temporal[entity]["Transform3D:child_frame"]
            _, parent = rrd.temporal[entity]["Transform3D:parent_frame"]
            assert {p[0] for p in parent} == {WORLD_FRAME}
            placed[entity] = {c[0] for c in child}
            assert placed[entity] == {f"{copy}/{entity.rsplit('/', 1)[1]}"}, entity
        frames = set().union(*placed.values())
        for entity in rrd.under(f"/world/{copy}/robot/visual_geometries/"):
            frame = rrd.static[entity]["CoordinateFrame:frame"][0]
            assert frame in frames, f"{entity} is in frame {frame!r}, which nothing places"


@pytest.mark.xdist_group("talos_recording")
def test_link_transforms_are_the_plans_forward_kinematics(short_talos_plan, talos_recording):
    """The soles' logged placements equal Pinocchio's sole frames, and rest on the ground in contact."""
    _, plan_csv = short_talos_plan
    _, rrd = talos_recording
    table = read_plan_csv(plan_csv)
    robot = load_robot("talos")
    model, data = robot.model, robot.model.createData()
    q = np.column_stack([table.columns[n] for n in robot.coordinate_names])
    picks = np.linspace(0, len(table.t) - 1, 9).astype(int)
    for side in ("left", "right"):
        frame = robot.sole_frames[side]
        _, pos = rrd.column(f"/world/planned/tf/{frame}", "Transform3D:translation")
        _, quat = rrd.column(f"/world/planned/tf/{frame}", "Transform3D:quaternion")
        for k in picks:
            pin.framesForwardKinematics(model, data, q[k])
            placement = data.oMf[model.getFrameId(frame)]
            assert np.max(np.abs(pos[k] - placement.translation)) < FLOAT32, (side, k)
            expected = pin.Quaternion(placement.rotation).coeffs()  # x y z w
            assert min(np.max(np.abs(quat[k] - expected)), np.max(np.abs(quat[k] + expected))) < FLOAT32
        on = table.get(f"{side}_contact") > 0.5
        assert on.any() and (~on).any()
        assert np.max(np.abs(pos[on, 2])) < FLOAT32, f"{side} sole off the ground while in contact"
        assert pos[~on, 2].max() > 0.01, f"{side} sole never lifts"
    # The base: the plan's own columns.
    _, base = rrd.column("/world/planned/tf/base_link", "Transform3D:translation")
    assert np.max(np.abs(base - q[:, :3])) < FLOAT32


@pytest.mark.xdist_group("talos_recording")
def test_support_areas_turn_with_the_foot_and_cover_the_sole(short_talos_plan, talos_recording):
    _, plan_csv = short_talos_plan
    _, rrd = talos_recording
    table = read_plan_csv(plan_csv)
    robot = load_robot("talos")
    for side in ("left", "right"):
        times, centers = rrd.column(f"/world/support/{side}", "Boxes3D:centers")
        _, half = rrd.column(f"/world/support/{side}", "Boxes3D:half_sizes")
        _, sole = rrd.column(f"/world/planned/tf/{robot.sole_frames[side]}", "Transform3D:translation")
        idx = np.searchsorted(_plan_times_ns(plan_csv), times)
        assert np.array_equal(idx, np.flatnonzero(table.get(f"{side}_contact") > 0.5)), "drawn exactly in contact"
        assert np.allclose(half[:, :2], [robot.sole_length / 2, robot.sole_width / 2])
        assert np.max(np.abs(centers[:, :2] - sole[idx, :2])) < 1e-6


@pytest.mark.xdist_group("talos_recording")
def test_simulated_robot_is_a_translucent_copy(talos_recording):
    from walkgen.viz.recording import SIMULATED_TINT

    _, rrd = talos_recording
    meshes = [p for p in rrd.under("/world/simulated/robot/visual_geometries/") if "Asset3D:blob" in rrd.static[p]]
    assert meshes
    for p in meshes:
        rgba = rrd.static[p]["Asset3D:albedo_factor"][0]
        assert rgba == int.from_bytes(bytes(SIMULATED_TINT), "big"), p
    assert SIMULATED_TINT[3] < 255
    planned = [p for p in rrd.under("/world/planned/robot/visual_geometries/") if "Asset3D:blob" in rrd.static[p]]
    colours = {rrd.static[p].get("Asset3D:albedo_factor", [None])[0] for p in planned}
    assert int.from_bytes(bytes(SIMULATED_TINT), "big") not in colours, "the planned robot keeps the URDF colours"


@pytest.mark.xdist_group("talos_recording")
def test_summary_names_the_robot_and_skips_per_joint_tables(talos_recording):
    _, rrd = talos_recording
    text = rrd.static["/summary"]["TextDocument:text"][0]
    assert "talos" in text and "walked: **yes**" in text
    assert "peak_torque_Nm: per joint" in text and "130" not in text


def test_without_plan_json_the_robot_is_named_by_the_caller(short_talos_plan, tmp_path, capsys):
    from walkgen.cli import main
    from walkgen.viz.recording import record_plan

    plan_csv = tmp_path / "plan.csv"
    shutil.copy(short_talos_plan[1], plan_csv)  # no plan.json
    assert main(["view", str(plan_csv)]) == 2  # nothing is guessed from the columns
    err = capsys.readouterr().err
    assert "does not say which robot" in err and "--robot" in err and "Traceback" not in err
    rrd = _Rrd(record_plan(plan_csv, robot="talos"))
    assert (tmp_path / "walk.rrd").is_file()
    assert "talos" in rrd.static["/summary"]["TextDocument:text"][0]
    assert rrd.under("/world/planned/robot/visual_geometries/") and not rrd.under("/world/simulated")
    assert np.array_equal(rrd.times["/world/planned/tf/leg_right_6_link"], _plan_times_ns(plan_csv))


def test_a_plan_json_of_another_plan_is_refused(short_talos_plan, tmp_path):
    from walkgen.viz.kinematics import robot_for_plan

    plan_csv = tmp_path / "plan.csv"
    shutil.copy(short_talos_plan[1], plan_csv)
    (tmp_path / "plan.json").write_text(json.dumps({"robot": {"name": "paper_biped"}}))
    with pytest.raises(PlanFileError, match="does not belong .* records no plan_csv_sha256"):
        read_plan_csv(plan_csv)
    stale = json.loads(short_talos_plan[1].with_name("plan.json").read_text())
    stale["plan_csv_sha256"] = "0" * 64
    (tmp_path / "plan.json").write_text(json.dumps(stale))
    with pytest.raises(PlanFileError, match="written for another plan.csv"):
        read_plan_csv(plan_csv)
    (tmp_path / "plan.json").unlink()
    table = read_plan_csv(plan_csv)
    cols = [c for c in table.columns if c != "leg_left_4_joint"]
    with (tmp_path / "cut.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(cols)
        writer.writerows(np.column_stack([table.columns[c] for c in cols]))
    with pytest.raises(PlanFileError, match="leg_left_4_joint"):
        robot_for_plan(read_plan_csv(tmp_path / "cut.csv"), "talos")


def test_fall_is_an_event_and_the_simulated_robot_stops(short_talos_plan, tmp_path):
    from walkgen.viz.recording import record_plan

    folder = _fake_talos_validation(short_talos_plan[1], tmp_path / "fell", fall_time=1.5)
    rrd = _Rrd(record_plan(short_talos_plan[1], folder, tmp_path / "fell.rrd"))
    assert "/events" in rrd.entities
    sim = rrd.times["/world/simulated/tf/base_link"]
    assert sim[-1] <= 1.5e9 and len(sim) < len(rrd.times["/world/planned/tf/base_link"])


def test_view_command_on_a_talos_plan(short_talos_plan, fake_talos_validation, default_plan, tmp_path, capsys):
    from walkgen.cli import main

    out = tmp_path / "view.rrd"
    assert main(["view", str(short_talos_plan[1]), "--validation", str(fake_talos_validation), "-o", str(out)]) == 0
    assert out.is_file() and "rerun" in capsys.readouterr().out
    # A planar validation on a 3D plan (and the reverse) is bad input, said in one line.
    from walkgen.planner.plan import PLANAR_REQUIRED
    from walkgen.viz.trace import SIM_REQUIRED

    header = (*PLANAR_REQUIRED[:10], *SIM_REQUIRED[1:])
    planar = write_validation_folder(tmp_path / "planar_validation", short_talos_plan[1],
                                     {c: np.zeros(3) for c in header}, {"walked": True})
    assert main(["view", str(short_talos_plan[1]), "--validation", str(planar), "-o", str(out)]) == 2
    assert "not a run of robot 'talos'" in capsys.readouterr().err
    # The validation of another plan is refused by its recorded plan hash, before anything is drawn.
    assert main(["view", str(default_plan[1]), "--validation", str(fake_talos_validation), "-o", str(out)]) == 2
    assert "is of another plan" in capsys.readouterr().err


@pytest.mark.xdist_group("talos_main_job")
def test_recording_of_the_real_replay(talos_main_job):
    """The MuJoCo replay of the short walk, as ``walkgen validate`` writes it, records too: the main
    job writes that replay's validation folder (``result.write``) and records the plan with it
    (``record_plan(plan.csv, validation_dir=out)``), so its walk.rrd is that recording (one Talos
    replay and one recording for this test and the main job's)."""
    from walkgen.viz.recording import validation_entities

    out, _, _ = talos_main_job
    assert (out / "validation.json").is_file() and (out / "sim.csv").is_file()
    rrd = _Rrd(out / "walk.rrd")
    assert {f"/{p}" for p in validation_entities(load_robot("talos"))} <= rrd.entities
    t_plan = _plan_times_ns(out / "plan.csv")
    assert np.array_equal(np.unique(np.concatenate(list(rrd.times.values()))), t_plan)
    assert np.array_equal(rrd.times["/plots/joint_torques/leg_left_4_joint"], t_plan)


# ---------------------------------------------------------------------- figures and the main job
@pytest.fixture(scope="module")
def talos_figures(talos_main_job):
    """(name -> PNG path, the Figures as saved) of the figures of the main job's short Talos walk and
    its real replay: checked as files and as matplotlib figures by the two tests below (drawn once,
    by the main job, not a second time for them)."""
    from walkgen.viz.figures import FIGURES

    out, _, figs = talos_main_job
    return {name: out / file for name, (file, _) in FIGURES.items()}, list(figs.values())


@pytest.mark.xdist_group("talos_main_job")
def test_figures_of_a_3d_plan_have_y_panels(talos_figures):
    import matplotlib.image

    from walkgen.viz.figures import FIGURES, SPATIAL_HEIGHT, pixel_size

    paths, _ = talos_figures
    assert set(paths) == set(FIGURES)
    for name, path in paths.items():
        pixels = matplotlib.image.imread(path)
        if name == "fig7":  # the width is fitted to the walk
            check_fig7_size(pixels.shape[1], pixels.shape[0], True, horizontal=("x", "y"))
        else:
            assert pixels.shape[1::-1] == pixel_size(name, True, horizontal=("x", "y")), name
        rgba = np.round(pixels * 255).astype(np.uint8).reshape(-1, pixels.shape[2])
        packed = rgba[:, :3].astype(np.uint32) @ np.array([1 << 16, 1 << 8, 1], np.uint32)
        assert len(np.unique(packed)) > 50, f"{name}: few distinct colours, looks blank"
    for name in SPATIAL_HEIGHT:  # the figures with a y panel are taller than the planar ones
        assert pixel_size(name, True, horizontal=("x", "y"))[1] > pixel_size(name, True)[1]


@pytest.fixture(scope="module")
def talos_main_job(tmp_path_factory):
    """(output folder, CompletedProcess, the matplotlib Figures as saved) of
    ``scripts/plan_and_validate.py --robot talos --steps 2``: plan, replay, figures and recording
    of a 3D walk, run once for the tests that read its files and figures.

    Through the script's main(argv) in this process; test_viz runs the script in a process of its own."""
    import contextlib
    from pathlib import Path

    from helpers import run_script_main

    import walkgen.viz.figures as figures

    script = Path(__file__).resolve().parents[1] / "scripts" / "plan_and_validate.py"
    cwd = tmp_path_factory.mktemp("talos_main_job")
    saved, save = {}, figures._save

    def keep(fig, path):  # as viz_checks.drawn_figures, by file name
        saved[Path(path).name] = fig
        return save(fig, path)

    with contextlib.chdir(cwd), pytest.MonkeyPatch.context() as mp:
        mp.setattr(figures, "_save", keep)
        proc = run_script_main(script, "--robot", "talos", "--steps", "2", "-o", "out")
    return cwd / "out", proc, saved


def _main_job_figure(talos_main_job, name: str):
    """The matplotlib Figure of figure ``name`` as the Talos main job saved it."""
    from walkgen.viz.figures import FIGURES

    return talos_main_job[2][FIGURES[name][0]]


@pytest.mark.xdist_group("talos_main_job")
def test_main_job_with_talos(talos_main_job):
    """scripts/plan_and_validate.py --robot talos: plan, replay, figures and recording of a 3D walk."""
    out, proc, _ = talos_main_job
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in ("plan.csv", "validation.json", "sim.csv", "walk.rrd", "fig4_desired_zmp.png",
                 "fig7_stick_diagram.png", "validation_cop_zmp.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert "base_qw" in (out / "plan.csv").read_text().splitlines()[0]
    rrd = _Rrd(out / "walk.rrd")
    assert rrd.under("/world/planned/robot/visual_geometries/") and rrd.under("/world/simulated/robot/")
    assert "on talos" in proc.stderr


@pytest.mark.xdist_group("talos_main_job")
def test_talos_fig5_legends_cover_no_data(talos_main_job):
    from viz_checks import check_fig5_legends, first_apex

    from walkgen.viz.figures import _PlanData

    table = read_plan_csv(talos_main_job[0] / "plan.csv")
    check_fig5_legends(_main_job_figure(talos_main_job, "fig5"), first_apex(table, _PlanData(table).pose))


@pytest.mark.xdist_group("talos_main_job")
def test_talos_validation_base_shows_roll_and_pitch_in_radians(talos_main_job):
    """On the main job's figure of its real replay."""
    from walkgen.viz.kinematics import base_rpy
    from walkgen.viz.trace import read_validation

    validation = read_validation(talos_main_job[0])
    axes = _main_job_figure(talos_main_job, "validation_base").axes[1]
    assert axes.get_ylabel() == "base roll, pitch [rad]"
    lines = {ln.get_label(): ln for ln in axes.lines}
    rpy = base_rpy(validation.trace)
    assert np.allclose(lines["simulated roll (MuJoCo)"].get_ydata(), rpy[:, 0])
    assert np.allclose(lines["simulated pitch (MuJoCo)"].get_ydata(), rpy[:, 1])


@pytest.mark.xdist_group("talos_main_job")
def test_talos_fig7_is_cropped_to_the_walk_and_its_legend_is_off_the_robot(talos_main_job):
    from viz_checks import check_fig7_layout

    check_fig7_layout(_main_job_figure(talos_main_job, "fig7"))


@pytest.mark.xdist_group("talos_recording")
def test_talos_torques_markers_and_plot_axes(short_talos_plan, fake_talos_validation, talos_recording):
    from viz_checks import check_markers_explained, check_plot_views, check_torque_colors, read_series

    from walkgen.viz.recording import leg_joints, make_scene
    from walkgen.viz.scene import PLOT_HEIGHT
    from walkgen.viz.trace import read_validation

    path, rrd = talos_recording
    values, colors = read_series(path)
    check_torque_colors(colors, leg_joints(load_robot("talos")))
    scene = make_scene(read_plan_csv(short_talos_plan[1]), read_validation(fake_talos_validation))
    summary = rrd.static["/summary"]["TextDocument:text"][0]
    check_markers_explained(scene, rrd.entities, summary)
    check_plot_views(scene.blueprint(), values, PLOT_HEIGHT)


@pytest.mark.xdist_group("talos_main_job")
def test_no_legend_covers_data_in_any_talos_figure(talos_figures):
    from viz_checks import check_no_legend_covers_data

    _, figs = talos_figures
    from walkgen.viz.figures import FIGURES

    assert len(figs) == len(FIGURES)  # every figure, the footsteps' too
    check_no_legend_covers_data(figs)
