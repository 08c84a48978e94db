"""Recordings and figures of the paper's planar biped and of Talos (3D, drawn with its URDF meshes):
recordings read back with Rerun's own reader, PNGs checked pixel by pixel.

Talos' walk is a short one (2 steps), planned once for the module; its link transforms are
checked against an independent Pinocchio forward kinematics of the plan's columns, and the soles
against the ground while they are in contact. The checks that are the same for both robots are
parametrized by robot; a robot's own checks are tests of their own.
"""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
import struct

import numpy as np
import pinocchio as pin
import pytest
import rerun as rr
from helpers import write_validation_folder
from viz_checks import check_fig7_size

from walkgen.errors import PlanFileError
from walkgen.models import load_robot
from walkgen.models.description import SIDES
from walkgen.planner.plan import read_plan_csv


# ---------------------------------------------------------------------- fixtures
def _fake_validation(plan_csv, folder, fall_time=None, of=None):
    """A validation folder in ``sim.csv`` format: the plan with small offsets (no simulator needed),
    recorded as the validation of ``of`` (default: of ``plan_csv``)."""
    table = read_plan_csv(plan_csv)
    c = table.columns
    keep = np.ones(len(table.t), bool) if fall_time is None else table.t <= fall_time
    cols = {"t": c["t"]}
    for name in table.coordinate_names:
        cols[name] = c[name] + (0.01 * np.sin(c["t"]) if name != "base_z" else -0.003)
    cols["cop_x"] = c["zmp_x"] + 0.005 * np.sin(7 * c["t"])
    cols["cop_y"] = np.zeros(len(table.t))
    cols["cop_x"][100:105] = np.nan  # no contact for a moment
    cols["fz_left"] = 180.0 * c["left_contact"]
    cols["fz_right"] = 180.0 * c["right_contact"]
    for name in table.coordinate_names[3:]:
        cols[f"tau_{name}"] = 20 * np.sin(3 * c["t"] + len(name))
    summary = {"walked": fall_time is None, "fall_time": fall_time,
               "fall_reason": None if fall_time is None else "trunk_too_low",
               "metrics": {"cop_zmp_rms_m": 0.0035}}
    return write_validation_folder(folder, of or plan_csv, cols, summary, keep)


@pytest.fixture(scope="module")
def fake_validation(default_plan, tmp_path_factory):
    return _fake_validation(default_plan[1], tmp_path_factory.mktemp("fake_validation"))


@pytest.fixture(scope="module")
def fell_validation(default_plan, tmp_path_factory):
    return _fake_validation(default_plan[1], tmp_path_factory.mktemp("fell_validation"), fall_time=2.5)


# ---------------------------------------------------------------------- reading back
def _read_rrd(path):
    """entity path -> sorted unique times [ns] on the ``time`` line (None for static-only entities)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    store = reader.store()
    times: dict = {p: None for p in store.schema().entity_paths()}
    for chunk in store.stream().collect().stream():
        if chunk.is_static:
            continue
        col = chunk.to_record_batch().column("time").cast("int64").to_numpy()
        prev = times.get(chunk.entity_path)
        times[chunk.entity_path] = np.unique(col if prev is None else np.concatenate([prev, col]))
    return reader, times


def _png(path):
    """(width, height, distinct RGBA values) of a PNG, with its signature and header checked."""
    import matplotlib.image

    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert raw[12:16] == b"IHDR"
    width, height = struct.unpack(">II", raw[16:24])
    pixels = matplotlib.image.imread(path)
    assert pixels.shape[:2] == (height, width)
    return width, height, _distinct_values(pixels), pixels


def _distinct_values(pixels):
    """How many distinct pixel values (rows of channels) an image has. An 8-bit PNG's channels are
    k/255: packed into one integer per pixel they sort ~10x faster than np.unique(axis=0) on rows."""
    flat = pixels.reshape(-1, pixels.shape[2])
    levels = np.round(flat * 255)
    if flat.shape[1] > 4 or not np.array_equal((levels / 255).astype(flat.dtype), flat):
        return len(np.unique(flat, axis=0))  # not 8-bit: row by row
    packed = levels.astype(np.uint32) @ (np.uint32(1) << np.arange(0, 8 * flat.shape[1], 8, dtype=np.uint32))
    return len(np.unique(packed))


class _Columns(dict):
    """component -> (times [ns], values (a list of instances per row)) of one entity, each component's
    chunks turned into Python lists when first asked for (most of a recording's are never read)."""

    def __init__(self):
        super().__init__()
        self.chunks: dict = {}

    def add(self, name: str, t: np.ndarray, column) -> None:
        self.chunks.setdefault(name, []).append((t, column))
        self[name] = None  # (the key exists: ``in`` and iteration see it)

    def __getitem__(self, name: str):
        value = super().__getitem__(name)
        if value is None:
            parts = self.chunks.pop(name)
            value = (np.concatenate([t for t, _ in parts]), [v for _, c in parts for v in c.to_pylist()])
            self[name] = value
        return value

    def get(self, name: str, default=None):
        return self[name] if name in self else default


def _plan_times_ns(plan_csv):
    return np.round(read_plan_csv(plan_csv).t * 1e9).astype(np.int64)


def _sim_times_ns(folder):
    """The sample times [ns] of a validation folder's sim.csv (the plan's, then the settling's)."""
    return np.round(np.loadtxt(folder / "sim.csv", delimiter=",", skiprows=1, usecols=0) * 1e9).astype(np.int64)


# ---------------------------------------------------------------------- recordings
def test_recording_with_validation_reads_back(default_plan, fake_validation, tmp_path):
    from walkgen.viz.recording import joint_entities, leg_joints, plan_entities, record_plan, validation_entities

    plan, plan_csv = default_plan
    robot = load_robot()
    path = record_plan(plan_csv, validation_dir=fake_validation, output=tmp_path / "walk.rrd")
    assert path == tmp_path / "walk.rrd" and path.stat().st_size > 0
    assert not list(tmp_path.glob(".*.tmp")), "atomic write left a temporary file"
    reader, times = _read_rrd(path)
    assert reader.blueprints(), "the recording carries no blueprint"
    legs = leg_joints(robot)
    links = ("trunk", *(f"{p}_{link}" for p in "lr" for link in ("thigh", "shank", "foot")))
    expected = {f"/{p}" for p in (*plan_entities(robot), *validation_entities(robot),
                                  *joint_entities(legs["left"] + legs["right"], links, validation=True))}
    assert expected <= set(times), f"missing entities: {sorted(expected - set(times))}"
    t_plan = _plan_times_ns(plan_csv)
    timed = {p: t for p, t in times.items() if t is not None}
    # the paper biped drawn from its URDF's boxes and cylinders, in both copies
    for copy in ("planned", "simulated"):
        assert {f"/world/{copy}/robot/visual_geometries/{link}/visual_0" for link in links} <= set(times)
    assert not any("base_y" in p or "zmp_y" in p or "base_roll" in p for p in times)  # it walks in a plane
    for entity in ("/world/planned/tf/trunk", "/world/planned/tf/l_foot", "/world/simulated/tf/r_shank",
                   "/world/zmp/desired", "/plots/base_x/planned", "/plots/base_x/simulated",
                   "/plots/joint_torques/l_knee"):
        assert np.array_equal(timed[entity], t_plan), f"{entity}: not one sample per plan sample"
    # One time line, and nothing on it but the plan's samples.
    assert np.array_equal(np.unique(np.concatenate(list(timed.values()))), t_plan)


def test_recording_without_validation_defaults_beside_plan(default_plan, tmp_path):
    from walkgen.viz.recording import plan_entities, record_plan, validation_entities

    plan_csv = tmp_path / "plan.csv"
    shutil.copy(default_plan[1], plan_csv)  # no plan.json: a plan made elsewhere, its robot named
    path = record_plan(plan_csv, robot="paper_biped")
    assert path == tmp_path / "walk.rrd"
    _, times = _read_rrd(path)
    assert {f"/{p}" for p in plan_entities(load_robot())} <= set(times)
    assert not any(p.startswith("/world/simulated") for p in times)
    assert not {f"/{p}" for p in validation_entities(load_robot())} & set(times)
    assert np.array_equal(times["/world/planned/tf/trunk"], _plan_times_ns(plan_csv))


#: robot -> (its plan's fixture, the fake validation folder of a fall at t [s], the base's link)
FALLS = {"paper_biped": ("default_plan", lambda csv_path, folder: _fake_validation(csv_path, folder, fall_time=2.5),
                         2.5, "trunk"),
         "talos": ("short_talos_plan", lambda csv_path, folder: _fake_talos_validation(csv_path, folder, 1.5), 1.5,
                   "base_link")}


@pytest.mark.parametrize("name", sorted(FALLS))
def test_recording_of_a_fall_has_an_event_and_a_shorter_simulation(request, name, tmp_path):
    from walkgen.viz.recording import record_plan

    plan_fixture, fake, fall_time, base = FALLS[name]
    plan_csv = request.getfixturevalue(plan_fixture)[1]
    _, times = _read_rrd(record_plan(plan_csv, fake(plan_csv, tmp_path / "fell"), tmp_path / "fell.rrd"))
    assert "/events" in times
    sim = times[f"/world/simulated/tf/{base}"]
    assert sim[-1] <= fall_time * 1e9 and len(sim) < len(times[f"/world/planned/tf/{base}"])


def test_recording_runs_through_the_settling_and_draws_the_push_and_a_late_fall(default_plan, tmp_path):
    """A replay goes on after the plan (settling): the simulated robot is drawn to its last sample,
    so a fall while settling is drawn and its event is at the fall, not at the plan's end; a push
    is an arrow pointing at the simulated base while it acts, and gone after."""
    from walkgen.validation.perturbations import Push
    from walkgen.viz.recording import record_plan

    plan_csv = default_plan[1]
    table = read_plan_csv(plan_csv)
    folder = _fake_validation(plan_csv, tmp_path / "late")
    cols = {}
    with open(folder / "sim.csv") as f:
        header = f.readline().strip().split(",")
    rows = np.loadtxt(folder / "sim.csv", delimiter=",", skiprows=1)
    dt, extra = float(table.dt), 60  # 0.3 s of settling at the plan's period
    more = np.repeat(rows[-1:], extra, axis=0)
    more[:, 0] = table.t[-1] + dt * np.arange(1, extra + 1)
    rows = np.vstack([rows, more])
    for k, name in enumerate(header):
        cols[name] = rows[:, k]
    fall = float(table.t[-1] + 0.2)
    push = Push(impulse=12.0, direction="backward", step=2)
    t0, t1 = push.window(table.meta)
    summary = {"walked": False, "fall_time": fall, "fall_reason": "trunk_too_low",
               "metrics": {"cop_zmp_rms_m": 0.0035},
               "options": {"perturbations": [push.to_dict(), Push(impulse=0.0, direction="left", step=1).to_dict()]}}
    folder = write_validation_folder(tmp_path / "late", plan_csv, cols, summary)
    rrd = _Rrd(record_plan(plan_csv, folder, tmp_path / "late.rrd"))
    t_sim = np.round(cols["t"] * 1e9).astype(np.int64)
    assert np.array_equal(rrd.times["/world/simulated/tf/trunk"], t_sim)
    assert np.array_equal(rrd.times["/plots/base_x/simulated"], t_sim)
    assert np.array_equal(rrd.times["/world/planned/tf/trunk"], _plan_times_ns(plan_csv))  # the plan ends
    events = rrd.temporal["/events"]["TextLog:text"]
    at_fall = [t for t, text in zip(*events) if "fell" in str(text)]
    assert len(at_fall) == 1 and 0 <= at_fall[0] * 1e-9 - fall < dt, (at_fall, fall)  # in the settling
    # the push: an arrow at each sample of its window, cleared at the next one, pointing backward
    arrows = rrd.temporal["/world/perturbations/push"]
    t_arrow, vectors = arrows["Arrows3D:vectors"]
    acting = (cols["t"] >= t0 - 1e-9) & (cols["t"] < t1 - 1e-9)
    assert np.array_equal(np.unique(t_arrow), t_sim[acting])
    assert all(v[0][0] < 0 and v[0][1] == 0 for v in vectors)  # backward, 1 cm per N·s
    assert np.isclose(np.linalg.norm(vectors[0][0]), 0.12)
    assert rrd.times["/world/perturbations/push"][-1] == t_sim[np.flatnonzero(acting)[-1] + 1]  # the clear
    assert any("push 12 N·s backward" in str(text) for _, text in zip(*events))
    assert not any("push 0 N·s" in str(text) for _, text in zip(*events))  # a 0 N·s push pushes nothing: not drawn


def test_view_command(default_plan, fake_validation, tmp_path, capsys):
    from walkgen.cli import main

    out = tmp_path / "view.rrd"
    assert main(["view", str(default_plan[1]), "--validation", str(fake_validation), "-o", str(out)]) == 0
    assert out.is_file() and "rerun" in capsys.readouterr().out
    assert main(["view", str(default_plan[1]), "--validation", str(tmp_path / "nowhere")]) == 2
    assert "nowhere" in capsys.readouterr().err
    (tmp_path / "afile").write_text("x")
    assert main(["view", str(default_plan[1]), "--validation", str(tmp_path / "afile"), "-o", str(out)]) == 2
    assert "'afile' is a file, not a folder" in capsys.readouterr().err.replace(str(tmp_path) + "/", "")
    # the two options ask opposite things: refused, not the plan drawn alone in silence
    assert main(["view", str(default_plan[1]), "--validation", str(fake_validation), "--no-validation", "-o",
                 str(tmp_path / "both.rrd")]) == 2
    assert "--no-validation ask for opposite things" in capsys.readouterr().err
    assert not (tmp_path / "both.rrd").exists()


def test_validation_folder_errors(tmp_path):
    from walkgen.viz.trace import read_validation

    with pytest.raises(PlanFileError, match="does not exist"):
        read_validation(tmp_path / "missing")
    (tmp_path / "validation.json").write_text("{}")
    with pytest.raises(PlanFileError, match="sim.csv"):
        read_validation(tmp_path)
    (tmp_path / "sim.csv").write_text("t,base_x\n0,0\n")
    with pytest.raises(PlanFileError, match="sim.csv' is not the simulated run"):
        read_validation(tmp_path)
    digest = hashlib.sha256((tmp_path / "sim.csv").read_bytes()).hexdigest()
    (tmp_path / "validation.json").write_text(json.dumps({"files": {"sim_csv_sha256": digest}}))
    with pytest.raises(PlanFileError, match="missing columns"):
        read_validation(tmp_path)
    with pytest.raises(PlanFileError, match="records no plan hash"):
        read_validation(tmp_path, plan_sha256="0" * 64)


# ---------------------------------------------------------------------- geometry
def test_link_geometry_comes_from_the_model(paper_robot):
    from walkgen.models import PAPER_BIPED as desc
    from walkgen.viz.kinematics import link_segments, stick_pose

    pose = stick_pose(paper_robot, paper_robot.q_neutral)
    lengths = {s.name: float(np.linalg.norm(p[1] - p[0])) for s, p in zip(pose.segments, pose.points[0])}
    assert lengths["l_hip"] == pytest.approx(desc.thigh.length)
    assert lengths["r_knee"] == pytest.approx(desc.shank.length)
    assert lengths["l_ankle"] == pytest.approx(desc.foot.length)
    assert lengths["base_pitch"] + lengths["base_pitch_upper"] == pytest.approx(desc.trunk.length)
    assert lengths["left_sole"] == pytest.approx(paper_robot.sole_length)
    sides = {s.name: s.side for s in link_segments(paper_robot)}
    assert sides["base_pitch"] is None and sides["l_knee"] == "left" and sides["r_ankle"] == "right"
    for side in SIDES:  # the soles rest on the ground in the neutral posture
        assert pose.soles[side][0, 2] == pytest.approx(0.0, abs=1e-9)


# ---------------------------------------------------------------------- figures
def _check_figures(paths, with_validation):
    from walkgen.viz.figures import pixel_size

    for name, path in paths.items():
        width, height, distinct, _ = _png(path)
        if name == "fig7":  # the width is fitted to the walk
            check_fig7_size(width, height, with_validation)
        else:
            assert (width, height) == pixel_size(name, with_validation), name
        assert distinct > 50, f"{name}: only {distinct} distinct pixel values, looks blank"


def test_figures_without_validation(default_plan, tmp_path):
    from walkgen.viz.figures import FIGURES, VALIDATION_FIGURES, write_figures

    paths = write_figures(read_plan_csv(default_plan[1]), tmp_path)
    assert set(paths) == set(FIGURES) - set(VALIDATION_FIGURES)
    _check_figures(paths, with_validation=False)
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.fixture(scope="module")
def fell_figures(default_plan, fell_validation, tmp_path_factory):
    """(name -> PNG path, the Figures as saved) of write_figures on the default plan with the fake
    validation of a fall: made once, checked as files and as matplotlib figures by two tests."""
    from viz_checks import written_and_drawn_figures

    return written_and_drawn_figures(tmp_path_factory.mktemp("fell_figures"), default_plan[1], fell_validation)


@pytest.mark.xdist_group("fell_figures")
def test_figures_with_validation(fell_figures):
    from walkgen.viz.figures import FIGURES

    paths, _ = fell_figures
    assert set(paths) == set(FIGURES)
    assert all(p.name == FIGURES[n][0] for n, p in paths.items())
    _check_figures(paths, with_validation=True)


def test_stick_diagram_shows_the_robot_moving(default_plan, tmp_path):
    """Leg-coloured (saturated) pixels fill both halves of the walk's panel, not one spot."""
    from walkgen.viz.figures import fig7_stick_diagram

    _, _, _, pixels = _png(fig7_stick_diagram(read_plan_csv(default_plan[1]), tmp_path / "fig7.png"))
    rgb = pixels[..., :3]
    coloured = (rgb.max(axis=2) - rgb.min(axis=2)) > 0.3
    columns = np.flatnonzero(coloured.any(axis=0))
    width = coloured.shape[1]
    left, right = coloured[:, : width // 2].sum(), coloured[:, width // 2:].sum()
    assert min(left, right) > 0.3 * max(left, right), (left, right)
    assert columns.max() - columns.min() > 0.6 * width


def test_a_plan_with_only_the_required_columns(default_plan, tmp_path):
    """Plans made elsewhere: no plan.json, no planned ZMP, no CoM, no contact flags."""
    from walkgen.planner.plan import PLANAR_REQUIRED
    from walkgen.viz.figures import write_figures
    from walkgen.viz.recording import record_plan
    from walkgen.viz.trace import read_validation

    table = read_plan_csv(default_plan[1])
    columns = PLANAR_REQUIRED[:-1]
    with (tmp_path / "plan.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        writer.writerows(np.column_stack([table.columns[c] for c in columns]))
    minimal = read_plan_csv(tmp_path / "plan.csv")
    validation = _fake_validation(default_plan[1], tmp_path / "validation", of=tmp_path / "plan.csv")
    with pytest.raises(PlanFileError, match="does not say which robot"):  # nothing guessed from the columns
        write_figures(minimal, tmp_path, read_validation(validation))
    _check_figures(write_figures(minimal, tmp_path, read_validation(validation), robot="paper_biped"),
                   with_validation=True)
    _, times = _read_rrd(record_plan(tmp_path / "plan.csv", validation, robot="paper_biped"))
    assert len(times["/world/support/left"]) == len(table.t)


# ---------------------------------------------------------------------- the main job and its real replay
def _run_demo(python, *args, cwd):
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "plan_and_validate.py"
    return python.run([str(script), *args], cwd=cwd, env={"MUJOCO_GL": "egl", "MPLBACKEND": "Agg"})


@pytest.fixture(scope="module")
def main_job(tmp_path_factory, preloaded_python):
    """(folder it ran in, CompletedProcess) of ``scripts/plan_and_validate.py -o out``, the main job in
    a process of its own: the default walk planned, replayed in MuJoCo, drawn and recorded, once for
    the two tests below (its figures and recording are those of a real replay)."""
    cwd = tmp_path_factory.mktemp("main_job")
    return cwd, _run_demo(preloaded_python, "-o", "out", cwd=cwd)


@pytest.mark.xdist_group("preloaded_python")
def test_main_job_leaves_every_file_and_exits_0_when_walked(main_job):
    tmp_path, proc = main_job
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = tmp_path / "out"
    for name in ("plan.csv", "plan.json", "validation.json", "sim.csv", "walk.rrd", "fig4_desired_zmp.png",
                 "fig5_prescribed_motions.png", "fig6_hip_x.png", "fig7_stick_diagram.png",
                 "validation_cop_zmp.png", "validation_base.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
        assert str(out / name).replace(str(tmp_path) + "/", "") in proc.stdout, f"{name} not listed"
    assert json.loads((out / "validation.json").read_text())["walked"] is True
    assert "verdict" in proc.stdout and "[1/5] planning" in proc.stderr
    assert not list(out.glob(".*.tmp"))


@pytest.mark.xdist_group("preloaded_python")
def test_recording_and_figures_of_the_real_validation(default_plan, main_job):
    """The figures and the recording of the main job's real MuJoCo replay of the default walk."""
    from walkgen.viz.figures import FIGURES
    from walkgen.viz.recording import validation_entities
    from walkgen.viz.trace import read_validation

    cwd, proc = main_job
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = cwd / "out"
    validation = read_validation(out)
    assert validation.walked == json.loads((out / "validation.json").read_text())["walked"]
    _check_figures({name: out / file for name, (file, _) in FIGURES.items()}, with_validation=True)
    _, times = _read_rrd(out / "walk.rrd")
    assert {f"/{p}" for p in validation_entities(load_robot())} <= set(times)
    t_plan = _plan_times_ns(out / "plan.csv")
    assert np.array_equal(t_plan, _plan_times_ns(default_plan[1]))  # the default walk, planned again
    # One time line: the plan's samples, and the replay's, which go on through the settling.
    t_sim = _sim_times_ns(out)
    assert t_sim[-1] > t_plan[-1] and np.array_equal(t_sim[:len(t_plan)], t_plan)
    assert np.array_equal(times["/world/simulated/tf/trunk"], t_sim)
    assert np.array_equal(np.unique(np.concatenate([t for t in times.values() if t is not None])), t_sim)


def _run_demo_here(*args, cwd, monkeypatch):
    """The main job through its ``main(argv)`` in this process (the real process is run above)."""
    from pathlib import Path

    from helpers import run_script_main

    monkeypatch.chdir(cwd)
    return run_script_main(Path(__file__).resolve().parents[1] / "scripts" / "plan_and_validate.py", *args)


def test_main_job_bad_input_exits_2_without_traceback(tmp_path, monkeypatch):
    proc = _run_demo_here("--steps", "1", "-o", "out", cwd=tmp_path, monkeypatch=monkeypatch)
    assert proc.returncode == 2
    assert "steps" in proc.stderr and "Traceback" not in proc.stderr
    (tmp_path / "walk.toml").write_text("stride = 1\n")
    proc = _run_demo_here("walk.toml", cwd=tmp_path, monkeypatch=monkeypatch)
    assert proc.returncode == 2 and "stride" in proc.stderr and "Traceback" not in proc.stderr


def test_spawn_without_a_display_is_a_clear_error(default_plan, monkeypatch):
    import sys

    from walkgen.errors import WalkgenError
    from walkgen.viz.recording import record_plan

    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is for Linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(WalkgenError, match="no display"):
        record_plan(default_plan[1], spawn=True)


# ---------------------------------------------------------------------- module structure
VIZ_MODULES = ("walkgen.viz", "walkgen.viz.figures", "walkgen.viz.kinematics", "walkgen.viz.meshes",
               "walkgen.viz.recording", "walkgen.viz.scene", "walkgen.viz.trace")


def _imports_of(module: str) -> set:
    """The modules ``module`` names in its import statements (lazy ones in functions included)."""
    import ast
    import importlib.util

    tree = ast.parse(open(importlib.util.find_spec(module).origin).read())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_the_scene_module_does_not_import_the_recording():
    """One recording module for every robot, built on the shared scene module, not the other way."""
    assert "walkgen.viz.recording" not in _imports_of("walkgen.viz.scene")
    assert "walkgen.viz.scene" in _imports_of("walkgen.viz.recording")


#: Run in a fresh interpreter: the third-party libraries the viz modules import (through walkgen's
#: other packages too: SciPy's subpackages are most of a child's import time) are loaded once,
#: then each module is imported in a forked child of its own, in which no walkgen module is loaded
#: yet (the part of a fresh interpreter that matters to an import cycle). Prints module -> the
#: child's traceback ("" when the import succeeded) as JSON.
_FRESH_IMPORTS = """
import importlib, json, os, sys, traceback
import numpy, scipy, matplotlib.figure, pinocchio, rerun, rerun.blueprint, mujoco
import scipy.integrate, scipy.interpolate, scipy.linalg, scipy.optimize, scipy.sparse.csgraph, scipy.sparse.linalg
import scipy.spatial.transform
out = {}
for module in sys.argv[1:]:
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        try:
            assert not [m for m in sys.modules if m.split(".")[0] == "walkgen"], "walkgen already imported"
            importlib.import_module(module)
            msg = ""
        except BaseException:
            msg = traceback.format_exc() or "failed"
        with os.fdopen(w, "w") as f:
            f.write(msg)
        os._exit(0)
    os.close(w)
    with os.fdopen(r) as f:
        msg = f.read()
    _, status = os.waitpid(pid, 0)
    out[module] = msg if status == 0 else msg + f"child exited with status {status}"
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def fresh_imports():
    """module -> traceback ("" if fine) of importing each of VIZ_MODULES first (see _FRESH_IMPORTS)."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", _FRESH_IMPORTS, *VIZ_MODULES], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


@pytest.mark.xdist_group("fresh_imports")
@pytest.mark.parametrize("module", VIZ_MODULES)
def test_each_viz_module_imports_alone_in_a_fresh_interpreter(fresh_imports, module):
    """A cycle shows as an ImportError (a partly initialised module) when the import starts at the wrong end."""
    assert fresh_imports[module] == "", fresh_imports[module][-2000:]


# ---------------------------------------------------------------------- what the figures show
def test_fig5_legends_cover_no_data(default_plan, monkeypatch, tmp_path):
    from viz_checks import check_fig5_legends, drawn_figures, first_apex

    from walkgen.viz.figures import _PlanData, fig5_prescribed_motions

    table = read_plan_csv(default_plan[1])
    [fig] = drawn_figures(monkeypatch, fig5_prescribed_motions, table, tmp_path / "fig5.png")
    check_fig5_legends(fig, first_apex(table, _PlanData(table).pose))


def test_validation_base_shows_the_pitch_in_radians(default_plan, fake_validation, monkeypatch, tmp_path):
    from viz_checks import drawn_figures

    from walkgen.viz.figures import validation_base
    from walkgen.viz.kinematics import base_pitch
    from walkgen.viz.trace import read_validation

    table, validation = read_plan_csv(default_plan[1]), read_validation(fake_validation)
    [fig] = drawn_figures(monkeypatch, validation_base, table, validation, tmp_path / "base.png")
    pitch_axes = fig.axes[1]
    assert "[rad]" in pitch_axes.get_ylabel() and "deg" not in pitch_axes.get_ylabel()
    simulated = [ln for ln in pitch_axes.lines if ln.get_label() == "simulated (MuJoCo)"][0]
    expected = base_pitch(validation.trace)
    assert np.ptp(expected) > 1e-3  # the fake replay pitches, so degrees would differ
    assert np.allclose(simulated.get_ydata(), expected)


def test_fig7_is_cropped_to_the_walk_and_its_legend_is_off_the_robot(default_plan, fake_validation, monkeypatch,
                                                                      tmp_path):
    from viz_checks import check_fig7_layout, drawn_figures

    from walkgen.viz.figures import fig7_stick_diagram
    from walkgen.viz.trace import read_validation

    table = read_plan_csv(default_plan[1])
    for validation in (None, read_validation(fake_validation)):
        [fig] = drawn_figures(monkeypatch, fig7_stick_diagram, table, tmp_path / "fig7.png", validation)
        check_fig7_layout(fig)


# ---------------------------------------------------------------------- what the recording shows
def test_torques_have_one_colour_per_joint(default_plan, fake_validation, tmp_path):
    from viz_checks import check_torque_colors, read_series

    from walkgen.viz.recording import record_plan
    from walkgen.viz.scene import LEG_JOINT_COLORS, SAGITTAL_JOINTS

    _, colors = read_series(record_plan(default_plan[1], fake_validation, tmp_path / "walk.rrd"))
    legs = {side: [f"{side[0]}_{j}" for j in ("hip", "knee", "ankle")] for side in SIDES}
    check_torque_colors(colors, legs)
    # The same colours as a 6-joint leg's hip pitch, knee and ankle pitch (Talos' recording).
    assert [colors[f"/plots/joint_torques/{j}"][0] for j in legs["left"]] == [LEG_JOINT_COLORS[k]
                                                                              for k in SAGITTAL_JOINTS]


@pytest.mark.parametrize("with_validation", [True, False])
def test_every_marker_is_explained_and_every_plot_has_labelled_axes(default_plan, fake_validation, tmp_path,
                                                                   with_validation):
    from rerun.chunk import RrdReader
    from viz_checks import check_markers_explained, check_plot_views, read_series

    from walkgen.viz.recording import make_scene, record_plan
    from walkgen.viz.scene import PLOT_HEIGHT
    from walkgen.viz.trace import read_validation

    table = read_plan_csv(default_plan[1])
    validation = read_validation(fake_validation) if with_validation else None
    path = record_plan(default_plan[1], fake_validation, tmp_path / "walk.rrd", with_validation=with_validation)
    scene = make_scene(table, validation)
    entities = {str(p) for p in RrdReader(path).store().schema().entity_paths()}
    summary = scene.summary_markdown()
    check_markers_explained(scene, entities, summary)
    values, _ = read_series(path)
    check_plot_views(scene.blueprint(), values, PLOT_HEIGHT)


def test_plot_ranges_label_nearly_constant_and_small_series():
    from viz_checks import labelled_ticks

    from walkgen.viz.scene import PLOT_HEIGHT, plot_range

    t = np.linspace(0, 9, 901)
    cases = {"constant base height": np.full_like(t, 0.843), "hip yaw round-off": 2e-17 * np.sin(t),
             "lateral sway": 0.07 * np.sin(t), "knee": 0.8 + 0.5 * np.sin(t) ** 2, "zero": np.zeros_like(t),
             "force": 500 * (np.sin(t) > 0)}
    for name, values in cases.items():
        lo, hi = plot_range(values, None)
        assert lo <= values.min() and values.max() <= hi, name
        assert labelled_ticks(lo, hi, PLOT_HEIGHT) >= 2, (name, lo, hi)
        assert hi - lo >= 0.02, (name, lo, hi)
    # Rerun's own fit of a sway of +-0.07 m labels only "0" at this height: the reader's complaint.
    assert labelled_ticks(-0.07, 0.07, PLOT_HEIGHT) == 1
    assert plot_range(np.full(3, np.nan)) is None


#: robot -> the fixture of (name -> PNG path, the Figures as saved) of all its figures with a validation:
#: the paper biped's with the fake validation of a fall, Talos' of its main job's real replay
#: (with the xdist group of the tests that share it)
ALL_FIGURES = {"paper_biped": ("fell_figures", "fell_figures"), "talos": ("talos_figures", "talos_main_job")}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xdist_group(ALL_FIGURES[n][1]))
                                  for n in sorted(ALL_FIGURES)])
def test_no_legend_covers_data_in_any_figure(request, name):
    from viz_checks import check_no_legend_covers_data

    from walkgen.viz.figures import FIGURES

    _, figs = request.getfixturevalue(ALL_FIGURES[name][0])
    assert len(figs) == len(FIGURES)  # every figure, the footsteps' too
    check_no_legend_covers_data(figs)


def test_the_paper_biped_is_drawn_from_its_urdf_and_the_simulated_copy_is_tinted(default_plan, fake_validation,
                                                                                 tmp_path):
    """Its URDF's boxes (trunk, feet) and cylinders (thighs, shanks) in both copies; the simulated
    copy in the translucent tint, the planned one in the URDF's colours."""
    from walkgen.viz.recording import SIMULATED_TINT, record_plan

    rrd = _Rrd(record_plan(default_plan[1], fake_validation, tmp_path / "walk.rrd"))
    tint = int.from_bytes(bytes(SIMULATED_TINT), "big")
    for link, shape in (("trunk", "Boxes3D"), ("l_foot", "Boxes3D"), ("r_thigh", "Cylinders3D"),
                        ("l_shank", "Cylinders3D")):
        planned = rrd.static[f"/world/planned/robot/visual_geometries/{link}/visual_0"]
        simulated = rrd.static[f"/world/simulated/robot/visual_geometries/{link}/visual_0"]
        assert f"{shape}:colors" in planned and planned[f"{shape}:colors"][0] != tint, link
        assert simulated[f"{shape}:colors"][0] == tint, link


# ---------------------------------------------------------------------- Talos: a 3D robot with meshes
FLOAT32 = 2e-6  # [m] Rerun stores translations and quaternions as float32


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def short_talos_plan(tmp_path_factory):
    """(Plan, path to plan.csv) of a 2-step Talos walk (bvp planner), planned once per session (a
    test that asks for it by name, the fall's recording, may run on either worker)."""
    from conftest import _plan

    from walkgen.planner import WalkDescription

    return _plan(tmp_path_factory, "talos_short", WalkDescription.for_robot("talos", steps=2))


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
            columns = temporal.setdefault(path, _Columns())
            for name in comps:
                columns.add(name, t, rb.column(name))
        self._read = times, static, temporal
        return self._read

    def column(self, entity: str, component: str):
        """(times [ns], (T, ...) array) of one single-instance component; empty rows left out."""
        t, values = self.temporal[entity][component]
        order = [k for k in np.argsort(t, kind="stable") if values[k]]
        return t[order], np.array([values[k][0] for k in order], dtype=float)

    def under(self, prefix: str) -> set:
        return {p for p in self.entities if p.startswith(prefix)}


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
    assert "talos" in text and "- verdict: **walked" in text  # the verdict's words (it said "walked: yes")
    assert "peak_torque_Nm: a table" in text and "130" not in text
    assert "sand-coloured boxes" not in text and "black arrow" not in text  # no treads, no commands: not listed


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
    t_plan, t_sim = _plan_times_ns(out / "plan.csv"), _sim_times_ns(out)
    assert t_sim[-1] > t_plan[-1] and np.array_equal(t_sim[:len(t_plan)], t_plan)  # and on through the settling
    assert np.array_equal(np.unique(np.concatenate(list(rrd.times.values()))), t_sim)
    assert np.array_equal(rrd.times["/plots/joint_torques/leg_left_4_joint"], t_sim)
    assert np.array_equal(rrd.times["/world/planned/tf/base_link"], t_plan)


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


def test_a_figure_s_title_says_the_verdict_s_words():
    """A walk off the plan is titled so, not "walked" (the verdict says "walked, but off the plan")."""
    from walkgen.viz.figures import _status
    from walkgen.viz.trace import Validation

    def title(**summary):
        return _status(Validation("folder", summary, None))

    assert title(walked=True, followed_plan=True) == "simulation: walked"
    assert title(walked=True, followed_plan=False) == "simulation: walked, but off the plan"
    assert title(walked=True, followed_plan=True, saturation="hip for 0.1 s") == "simulation: walked, but saturated"
    assert title(walked=False, fall={"time_s": 2.5, "reason": "trunk_tilted"}) == \
        "simulation: FELL at t = 2.50 s (trunk_tilted)"


# ---------------------------------------------------------------------- a pushed walk, with and without replanning
def test_the_dcm_is_twice_the_diverging_motion_and_none_of_the_converging_one():
    """ξ = c + ċ/ω of the linear pendulum's two modes, c = a e^{ωt} + b e^{-ωt}: 2 a e^{ωt}."""
    from walkgen.viz.recovery import dcm

    omega, t = 3.3, np.linspace(0.0, 1.0, 2001)
    up, down = 0.01 * np.exp(omega * t), 0.05 * np.exp(-omega * t)
    com = np.column_stack([up + down, -(up + down), np.full_like(t, 0.9)])
    xi = dcm(t, com, omega)
    assert np.allclose(xi[1:-1, 0], 2 * up[1:-1], atol=2e-6) and np.allclose(xi[1:-1, 1], -2 * up[1:-1], atol=2e-6)
    assert np.allclose(xi[:, 2], 0.9)


def test_the_recovery_figure_draws_where_the_soles_stood_the_tracked_footsteps_and_every_replan(short_talos_plan,
                                                                                               tmp_path):
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    from walkgen.validation.perturbations import Push
    from walkgen.viz.kinematics import stick_pose
    from walkgen.viz.recovery import MIN_STANCE, draw_recovery, recovery_figure, stood
    from walkgen.viz.trace import read_validation

    plan_csv = short_talos_plan[1]
    table, robot = read_plan_csv(plan_csv), load_robot("talos")
    folder = _fake_talos_validation(plan_csv, tmp_path / "pushed")
    summary = json.loads((folder / "validation.json").read_text())
    last = table.meta["footsteps"][-1]
    moved = {**last, "y": last["y"] - 0.05}
    summary["options"] = {"perturbations": [Push(impulse=20.0, direction="right", step=1).to_dict()]}
    summary["replans"] = [{"t_s": 1.0, "effect_t_s": 1.1, "reason": "dcm_band", "outcome": "replanned",
                           "footsteps_after": [moved]},
                          {"t_s": 1.3, "reason": "touchdown", "outcome": "refused"}]
    (folder / "validation.json").write_text(json.dumps(summary))
    validation = read_validation(folder, table.sha256)
    # Where the soles stood: one stance per stretch of the plan's contact of at least MIN_STANCE, under the sole
    pose = stick_pose(robot, validation.trace.q(robot.coordinate_names))
    stances = stood(robot, validation, pose)
    for side in SIDES:
        on = table.columns[f"{side}_contact"] > 0.5
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        spans = [(table.t[a], table.t[b - 1]) for a, b in zip(edges[::2], edges[1::2])
                 if table.t[b - 1] - table.t[a] >= MIN_STANCE]
        mine = [(t0, t1) for s, _, _, t0, t1 in stances if s == side]
        assert np.allclose(mine, spans), side
    fig = Figure()
    top, along = fig.subplots(2, 1)
    draw_recovery((top, along), table, validation, robot, "pushed")

    def centre(patch):  # a rectangle drawn by _rect: its centre in data coordinates
        return (patch.get_transform() - top.transData).transform([[0.5, 0.5]])[0]

    outlined = [centre(p) for p in top.patches if isinstance(p, Rectangle) and not p.get_fill() and p.get_lw() > 1]
    # the footsteps the loop tracked: the plan's, the one the replan moved where it moved it
    steps = [fs for fs in table.meta["footsteps"] if fs["step"] >= 1]
    assert len(outlined) == len(steps)
    assert any(np.allclose(c, [moved["x"], moved["y"]]) for c in outlined)
    assert not any(np.allclose(c, [last["x"], last["y"]]) for c in outlined)
    lines = [ln for ln in along.get_lines() if len(ln.get_xdata()) == 2 and ln.get_xdata()[0] == ln.get_xdata()[1]]
    assert sorted(float(ln.get_xdata()[0]) for ln in lines) == [1.1, 1.3]  # in effect at 1.1; kept at 1.3
    png = recovery_figure([("stabilizer", table, validation, robot), ("replanning", table, validation, robot)],
                          tmp_path / "recovery.png")
    width, height, distinct, _ = _png(png)
    assert (width, height) == (1430, 935) and distinct > 100


def test_the_recording_of_a_stabilized_replay_plots_its_state_estimate(default_plan, tmp_path):
    """A stabilized replay (at the robot's sensor noise) writes estimate.csv; its recording plots the
    estimated DCM and base velocity over MuJoCo's, at the estimator's ticks, in a tab of their own whose
    plots have labelled axes."""
    from rerun.chunk import RrdReader
    from viz_checks import check_plot_views, read_series, time_series_views

    import walkgen
    from walkgen.viz.recording import make_scene, record_plan
    from walkgen.viz.scene import PLOT_HEIGHT
    from walkgen.viz.trace import read_validation

    plan_csv = tmp_path / "plan.csv"
    shutil.copy(default_plan[1], plan_csv)
    shutil.copy(default_plan[1].with_name("plan.json"), tmp_path / "plan.json")
    walkgen.validate(plan_csv, stabilizer=True, perturbations=[{"kind": "sensor_noise", "scale": 1}]).write(tmp_path)
    validation = read_validation(tmp_path)
    est = validation.estimate
    assert est is not None and {"est_dcm_x", "true_dcm_x", "est_base_vx", "true_base_vx"} <= set(est)
    path = record_plan(plan_csv, tmp_path, tmp_path / "walk.rrd")
    entities = {str(p) for p in RrdReader(path).store().schema().entity_paths()}
    assert {"/plots/estimate/dcm_x/est", "/plots/estimate/dcm_x/true", "/plots/estimate/base_vx/est"} <= entities
    _, times = _read_rrd(path)
    assert np.array_equal(times["/plots/estimate/dcm_x/est"], np.unique(np.round(est["t"] * 1e9).astype(np.int64)))
    scene = make_scene(read_plan_csv(plan_csv), validation)
    views = {str(v.origin).strip("/") for v, _ in time_series_views(scene.blueprint())}
    assert {"plots/estimate/dcm_x", "plots/estimate/base_vx"} <= views
    values, _ = read_series(path)
    check_plot_views(scene.blueprint(), values, PLOT_HEIGHT)
