"""``walkgen dataset`` (issue 22 item 5): a grid of velocity commands planned into a folder of
reference motions. The arrays are checked against the plans they come from (q and v the plan's at
the output times, contacts and their phases from the footsteps' timing, the base twist against
finite differences of the base pose, the command in force), resuming skips what is done, a real
local Ray instance gives the local files, bad files are exit 2 before any planning, a plan that
fails is recorded and counted (exit 1), SIGINT exits 130 with whole files, and the API takes a
path, a mapping or a description object alike."""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import once_per_session
from helpers import run_main
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import walkgen
from walkgen.batch import read_records
from walkgen.cli import main
from walkgen.errors import ConfigError, WalkgenError
from walkgen.planner.dataset import (
    ENTRIES_FILE,
    INDEX_CSV,
    INDEX_JSON,
    DatasetDescription,
    load_dataset,
    run_dataset,
)
from walkgen.planner.reference_motion import ARRAYS, output_stride, reference_motion

WALKGEN = str(Path(sys.executable).parent / "walkgen")
#: two forward speeds and a schedule that changes speed mid-walk, short stands: three ~3 s walks,
#: the schedule's (4 footsteps) by receding horizons of 3
TINY = """robot = "paper_biped"
rate = 50
horizon = 3
[walk]
stand_before = 0.4
stand_after = 0.4
[grid]
vx = [0.2, 0.4]
duration = 1.6
[[schedule]]
name = "fast, then slow"
duration = 2.4
command = [{t = 0, vx = 0.4}, {t = 0.8, vx = 0.15}]
"""


def _load(path: Path) -> tuple[dict, dict]:
    """(arrays, header) of a reference motion file, by numpy alone (no pickle)."""
    with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    return arrays, json.loads(str(arrays.pop("header")))


def _files(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted((folder / "plans").glob("*.npz"))}


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    """(dataset file, folder) of the tiny dataset, planned by the command line with --jobs 2 (once
    per session: the tests that change a folder work on a copy)."""
    def make():
        tmp = tmp_path_factory.mktemp("dataset")
        path = tmp / "tiny.toml"
        path.write_text(TINY)
        r = run_main("dataset", path, "-o", tmp / "out", "--jobs", "2", "-q")
        assert r.returncode == 0, r.stderr
        assert "3 plans run, 0 already in" in r.stdout and "3 of 3 entries planned, 0 failed" in r.stdout
        return path, tmp / "out"

    return once_per_session(tmp_path_factory, "dataset_tiny", make)


# ---------------------------------------------------------------------- the arrays against the plans
def test_the_arrays_are_the_plans_at_the_output_rate(tiny):
    from walkgen.planner import plan_walk
    from walkgen.planner.walk import WalkDescription

    _, out = tiny
    index = json.loads((out / INDEX_JSON).read_text())
    assert [e["status"] for e in index["entries"]] == ["ok"] * 3
    assert [e["horizon"] for e in index["entries"]] == [None, None, 3]
    for e in index["entries"]:
        path = out / e["file"]
        assert hashlib.sha256(path.read_bytes()).hexdigest() == e["file_sha256"]
        arrays, head = _load(path)
        assert set(arrays) == set(ARRAYS) and set(head["arrays"]) == set(ARRAYS)
        assert head["rate_hz"] == 50 and head["stride"] == 4 and head["inputs_sha256"] == e["inputs_sha256"]
        for name, info in head["arrays"].items():
            assert info["shape"] == list(arrays[name].shape) and info["units"]
        plan = plan_walk(WalkDescription.from_record(head["walk"]), "bvp", horizon=e["horizon"])  # planned here
        np.testing.assert_array_equal(arrays["t"], plan.t[::4])
        np.testing.assert_allclose(np.diff(arrays["t"]), 0.02, atol=1e-12)
        np.testing.assert_array_equal(arrays["q"], plan.q[::4])
        np.testing.assert_array_equal(arrays["v"], plan.v[::4])
        assert list(arrays["joint_names"]) == list(plan.coordinate_names[3:])
        np.testing.assert_array_equal(arrays["joint_positions"], plan.q[::4, 3:])
        np.testing.assert_array_equal(arrays["joint_velocities"], plan.v[::4, 3:])
        np.testing.assert_array_equal(arrays["contact"], plan.contact[::4])
        assert np.max(np.abs(arrays["zmp"] - arrays["zmp_ref"])[:, 0]) < 1e-9
        # the base of the planar robot: (x, 0, z) pitched about +y
        np.testing.assert_allclose(arrays["base_position"][:, [0, 2]], plan.q[::4, :2], atol=1e-15)
        assert np.all(arrays["base_position"][:, 1] == 0)
        pitch = 2 * np.arctan2(arrays["base_quaternion"][:, 1], arrays["base_quaternion"][:, 3])
        np.testing.assert_allclose(pitch, plan.q[::4, 2], atol=1e-12)
        # every array at the output rate is the plan's own at every sample, taken every 4th
        full = reference_motion(plan, _robot("paper_biped"), 1, plan_walk_schedule(head))
        for name in ARRAYS:
            np.testing.assert_array_equal(arrays[name], full[name][::4] if full[name].ndim and
                                          len(full[name]) == plan.t.size else full[name])


def plan_walk_schedule(head):
    from walkgen.planner.commands import CommandSchedule

    return CommandSchedule.from_input(head["commands"]["command"], head["commands"]["duration"])


def _robot(name):
    from walkgen.models.registry import load_robot

    return load_robot(name)


def test_contacts_and_phases_follow_the_footsteps_and_the_command_its_schedule(tiny):
    """Written out per row from the footstep records in the header: a foot swings strictly between
    its lift-off and its touchdown; its phase runs 0 -> 1 over each contact and swing interval."""
    _, out = tiny
    for e in json.loads((out / INDEX_JSON).read_text())["entries"]:
        arrays, head = _load(out / e["file"])
        end = head["walk"]["stand_before"]  # the commands' clock starts after standing
        steps = [f for f in head["footsteps"] if f["step"] > 0]
        assert list(arrays["feet"]) == ["left", "right"]
        for i, foot in enumerate(arrays["feet"]):
            swings = [(f["lift_off_s"], f["touch_down_s"]) for f in steps if f["foot"] == foot]
            last = float(arrays["t"][-1])
            for k, t in enumerate(arrays["t"]):
                swing = [s for s in swings if s[0] + 1e-9 < t < s[1] - 1e-9]
                assert arrays["contact"][k, i] == (not swing)
                if swing:
                    lo, hi = swing[0]
                else:
                    lo = max([0.0] + [s[1] for s in swings if s[1] <= t + 1e-9])
                    hi = min([last] + [s[0] for s in swings if s[0] >= t - 1e-9 and s[0] > lo])
                assert arrays["contact_phase"][k, i] == pytest.approx((t - lo) / (hi - lo), abs=1e-9)
        assert any(arrays["contact_phase"][:, 0] == 1.0) and not np.all(arrays["contact"])
        commands = head["commands"]
        for k, t in enumerate(arrays["t"] - end):
            running = 0 <= t < commands["duration"] - 1e-9
            live = [c for c in commands["command"] if c["t"] <= t + 1e-9] if running else []
            want = [live[-1]["vx"], live[-1]["vy"], live[-1]["wz"]] if live else [0.0, 0.0, 0.0]
            np.testing.assert_array_equal(arrays["command"][k], want)


@pytest.fixture(scope="session")
def talos_turn(tmp_path_factory):
    """(DatasetRun, arrays, header) of one Talos walk turning left at 200 Hz (every plan sample)."""
    def make():
        out = tmp_path_factory.mktemp("talos_dataset") / "out"
        run = walkgen.dataset({"robot": "talos", "rate": 200, "walk": {"stand_before": 0.4, "stand_after": 0.4},
                               "grid": {"vx": 0.1, "wz": 0.15, "duration": 2.0}}, out, jobs=1)
        return (run, *_load(out / run.index["entries"][0]["file"]))

    return once_per_session(tmp_path_factory, "dataset_talos_turn", make)


def _twist_errors(m: dict, h: float) -> tuple[float, float]:
    """[m/s], [rad/s] the largest difference of the base twist and the central differences of the
    base pose: position, and the rotation between the neighbouring samples (world axes,
    log3(R_{k+1} R_{k-1}^T) / 2h)."""
    import pinocchio as pin

    from walkgen.geometry import quaternion_matrix

    p, quat = m["base_position"], m["base_quaternion"]
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-12)
    assert np.min(np.einsum("ij,ij->i", quat[1:], quat[:-1])) > 0.99  # continuous in sign
    R = quaternion_matrix(quat)
    fd_lin = (p[2:] - p[:-2]) / (2 * h)
    fd_ang = np.array([pin.log3(R[k + 1] @ R[k - 1].T) for k in range(1, len(R) - 1)]) / (2 * h)
    return (float(np.max(np.abs(m["base_linear_velocity"][1:-1] - fd_lin))),
            float(np.max(np.abs(m["base_angular_velocity"][1:-1] - fd_ang))))


def test_the_base_twist_is_the_derivative_of_the_base_pose(talos_turn, default_plan):
    """Talos turning (a free flyer, from its file) and the paper biped (the planar root, at every
    sample of its plan), through the same code: the twist is the derivative of the pose, in world axes."""
    _, arrays, head = talos_turn
    assert head["stride"] == 1 and np.max(np.abs(arrays["base_angular_velocity"][:, 2])) > 0.1
    assert np.max(np.abs(arrays["base_linear_velocity"][:, 1])) > 0.01  # sideways sway and the turn
    lin, ang = _twist_errors(arrays, 0.005)
    # measured 1.0e-6 m/s (the SE(3) logarithm's coupling of turn and translation, O(h^2)) and 1e-13 rad/s
    assert lin < 3e-6 and ang < 1e-11, (lin, ang)
    plan, _ = default_plan
    m = reference_motion(plan, _robot("paper_biped"), 1)
    lin, ang = _twist_errors(m, 0.005)
    assert lin < 1e-12 and ang == 0.0, (lin, ang)  # x, z prismatic: the plan's v is their central difference
    np.testing.assert_array_equal(m["joint_positions"], plan.q[:, 3:])
    np.testing.assert_array_equal(m["contact"], plan.contact)


# ---------------------------------------------------------------------- a 3D robot's dataset
def test_a_talos_entry_turns_as_commanded(talos_turn):
    """The base turns by the commanded rate times its time; the file's arrays name Talos' joints."""
    run, arrays, head = talos_turn
    assert (run.entries, run.ok, run.failed, run.planned) == (1, 1, 0, 1) and run.complete
    assert head["robot"]["name"] == "talos" and arrays["q"].shape[1] == 39 and arrays["v"].shape[1] == 38
    assert len(arrays["joint_names"]) == 32 and arrays["joint_names"][0] == "leg_left_1_joint"
    np.testing.assert_array_equal(arrays["joint_positions"], arrays["q"][:, 7:])
    np.testing.assert_array_equal(arrays["joint_velocities"], arrays["v"][:, 6:])
    np.testing.assert_array_equal(arrays["base_position"], arrays["q"][:, :3])
    w = arrays["base_angular_velocity"]
    yaw = np.sum(0.5 * (w[1:, 2] + w[:-1, 2]) * 0.005)  # the yaw rate integrated over the walk
    assert yaw == pytest.approx(0.15 * 2.0, abs=1e-9)  # commanded: 0.15 rad/s for 2 s
    assert np.max(np.abs(arrays["zmp"] - arrays["zmp_ref"])) < 1e-9
    assert np.all(arrays["command"][(arrays["t"] > 0.41) & (arrays["t"] < 2.39)] == [0.1, 0.0, 0.15])


# ---------------------------------------------------------------------- resuming, Ray
def test_resuming_plans_only_what_is_missing(tiny, tmp_path):
    path, out = tiny
    part = tmp_path / "part"
    shutil.copytree(out, part)
    before = _files(part)
    records = [json.loads(x) for x in (part / ENTRIES_FILE).read_text().splitlines()]
    gone = records[1]
    (part / gone["file"]).unlink()  # a file lost (the record says it was there)
    with (part / ENTRIES_FILE).open("a") as f:
        f.write('{"id": "cut sh')  # an interruption in the middle of a line
    stamps = {p: p.stat().st_mtime_ns for p in (part / "plans").glob("*.npz")}
    gone = subprocess.Popen(["true"])  # a worker's temporary, the worker gone
    gone.wait()
    dead = gone.pid
    stale = part / "plans" / f".{Path(records[0]['file']).name}.{dead}.x1y2.tmp"
    stale.write_bytes(b"half a file")
    r = run_main("dataset", path, "-o", part, "-q")
    assert r.returncode == 0, r.stderr
    assert "1 plans run, 2 already in" in r.stdout
    assert _files(part) == before  # the same bytes again
    assert not stale.exists()
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # the others untouched
    assert all(line.endswith("}") for line in (part / ENTRIES_FILE).read_text().splitlines())
    r = run_main("dataset", path, "-o", part, "-q")
    assert "0 plans run, 3 already in" in r.stdout and r.returncode == 0
    run = walkgen.dataset(path, part, max_entries=0)  # the API, on the same folder: nothing to do
    assert (run.planned, run.skipped, run.ok) == (0, 3, 3)


def test_max_entries_leaves_the_rest_pending(tiny, tmp_path):
    path, _ = tiny
    run = walkgen.dataset(path, tmp_path / "out", max_entries=1, jobs=1)
    assert (run.planned, run.ok, run.pending, run.complete) == (1, 1, 2, False)
    statuses = [e["status"] for e in json.loads((tmp_path / "out" / INDEX_JSON).read_text())["entries"]]
    assert statuses == ["ok", "pending", "pending"]
    rows = list(csv.DictReader((tmp_path / "out" / INDEX_CSV).open()))
    assert [r["status"] for r in rows] == statuses and rows[0]["vx"] == "0.2" and rows[2]["commands"]


@pytest.mark.long  # starts a Ray instance (make test-long)
@pytest.mark.xdist_group("small_sweep")  # with the sweep's Ray test: one Ray instance at a time
def test_a_dataset_on_a_local_ray_instance_gives_the_local_files(tiny, tmp_path):
    """A real Ray instance started here, one entry planned as its task (the other two recorded by
    the local run): the same bytes as the local run's file."""
    ray = pytest.importorskip("ray")
    path, out = tiny
    remote = tmp_path / "ray"
    shutil.copytree(out, remote)
    lines = (remote / ENTRIES_FILE).read_text().splitlines(keepends=True)
    (remote / ENTRIES_FILE).write_text("".join(lines[1:]))
    (remote / json.loads(lines[0])["file"]).unlink()
    ray.init(address="local", num_cpus=1, include_dashboard=False, log_to_driver=False)  # its own, whatever runs
    try:
        run = run_dataset(load_dataset(path), remote, show_progress=False, ray_address="auto")
    finally:
        ray.shutdown()
    assert (run.planned, run.skipped, run.ok) == (1, 2, 3)
    assert _files(remote) == _files(out)


@pytest.mark.long  # signals a process group and waits for it (make test-long)
def test_a_signal_stops_the_run_at_once_and_keeps_whole_files(tmp_path):
    """SIGINT to the process group (a terminal's Ctrl-C) while both workers plan: exit 130 within
    2 s (it hung at exit, 1 run in 2, while the workers sent the files' bytes back through the
    pool's pipe), no traceback, every file whole; resumed, it goes on and the ended workers'
    temporaries are removed."""
    path = tmp_path / "big.toml"
    speeds = ", ".join(f"{0.1 + 0.003 * i:.3f}" for i in range(100))
    path.write_text(f"rate = 50\n[walk]\nstand_before = 0.4\nstand_after = 0.4\n[grid]\nvx = [{speeds}]\n"
                    f"duration = 1.6\n")
    out = tmp_path / "out"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen([WALKGEN, "dataset", str(path), "-o", str(out), "--jobs", "2", "-q"], env=env,
                            start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 120
        while not ((out / ENTRIES_FILE).exists() and (out / ENTRIES_FILE).read_text().count("\n") >= 1):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < end, "no plan finished"
            time.sleep(0.02)
        start = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        latency = time.monotonic() - start
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert proc.returncode == 130, err
    assert latency < 2.0 and "Traceback" not in err and "plans of this run are recorded" in err
    records = [json.loads(x) for x in (out / ENTRIES_FILE).read_text().splitlines()]
    assert 1 <= len(records) < 100
    for rec in records:
        _load(out / rec["file"])  # whole
    for p in (out / "plans").iterdir():  # every file under its own name is whole (a temporary is hidden)
        assert p.name.startswith(".") and p.suffix == ".tmp" or _load(p)
    run = walkgen.dataset(path, out, max_entries=1, jobs=1)
    assert run.planned == 1 and run.ok == len(records) + 1
    assert not list((out / "plans").glob(".*.tmp"))  # the ended workers' temporaries are gone


# ---------------------------------------------------------------------- failures
def test_plans_that_fail_are_recorded_and_counted(tmp_path):
    """Too low a base (0.6 m) takes the hips beyond their limit: found after solving, so each
    entry is planned, recorded as failed with the planner's message, and the command exits 1
    saying how many; they are not planned again unless asked."""
    path = tmp_path / "low.toml"
    path.write_text("rate = 50\n[walk]\nbase_height = 0.6\nstand_before = 0.4\nstand_after = 0.4\n"
                    "[grid]\nvx = [0.1, 0.2]\nduration = 1.6\n")
    r = run_main("dataset", path, "-o", tmp_path / "out", "-q")
    assert r.returncode == 1
    assert "2 of 2 plans failed" in r.stderr and "beyond its limit" in r.stdout
    index = json.loads((tmp_path / "out" / INDEX_JSON).read_text())
    for e in index["entries"]:
        assert e["status"] == "failed" and e["error"] == "JointLimitError" and "'l_hip'" in e["message"]
        assert e["file"] is None
    assert not list((tmp_path / "out" / "plans").iterdir())
    r = run_main("dataset", path, "-o", tmp_path / "out", "-q")
    assert r.returncode == 1 and "0 plans run, 2 already in" in r.stdout
    r = run_main("dataset", path, "-o", tmp_path / "out", "-q", "--retry-failed")
    assert r.returncode == 1 and "2 plans run, 0 already in" in r.stdout


def test_a_plan_that_fails_on_a_bug_is_recorded_and_the_others_are_planned(tmp_path, capsys, monkeypatch):
    """An error that is not a WalkgenError in one entry (a fault put into the vx = 0.4 m/s walk's
    reading: the workers are forked from this process, so they plan with it) is that entry's
    failed record, named an internal error, with its traceback; the other entries are planned and
    the command exits 1, listing it; --retry-failed without the fault plans it."""
    import walkgen.planner.dataset as dataset_module

    real = dataset_module.WalkDescription

    class Faulty:
        @staticmethod
        def from_mapping(walk, source=None):
            if source and source.startswith("vx=0.4"):  # the worker's reading, not the file's check
                raise KeyError("a fault put into this entry")
            return real.from_mapping(walk, source=source)

    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    monkeypatch.setattr(dataset_module, "WalkDescription", Faulty)
    assert main(["dataset", str(path), "-o", str(tmp_path / "out"), "--jobs", "1", "-q"]) == 1
    out = capsys.readouterr()
    assert "1 of 3 plans failed" in out.err and "internal error (KeyError: 'a fault put into this entry')" in out.out
    records = {r["name"]: r for r in read_records(tmp_path / "out" / ENTRIES_FILE)}
    crash = records["vx=0.4 vy=0 wz=0 duration=1.6"]
    assert crash["status"] == "failed" and crash["internal_error"] and crash["error"] == "KeyError"
    assert "raise KeyError" in crash["traceback"]
    assert [r["status"] for n, r in sorted(records.items()) if n != crash["name"]] == ["ok", "ok"]
    monkeypatch.setattr(dataset_module, "WalkDescription", real)
    assert main(["dataset", str(path), "-o", str(tmp_path / "out"), "-q", "--retry-failed"]) == 0
    assert "1 plans run, 2 already in" in capsys.readouterr().out


# ---------------------------------------------------------------------- bad files
@pytest.mark.parametrize("body, cause", [
    ("[grid]\nvx = 0.2\nduration = 1.6\n", "missing key 'rate'"),
    ("rate = 30\n[grid]\nvx = 0.2\nduration = 1.6\n",
     "the nearest are 33.3333 Hz (every 6th sample) and 28.5714 Hz (every 7th sample)"),
    ("rate = 400\n[grid]\nvx = 0.2\nduration = 1.6\n", "above the plans' sample rate (200 Hz)"),
    ("rate = 0\n[grid]\nvx = 0.2\nduration = 1.6\n", "'rate' [Hz] must be positive"),
    ("rate = 50\n", "no command to plan"),
    ("rate = 50\nspeed = 1\n[grid]\nvx = 0.2\nduration = 1.6\n", "unknown key 'speed'"),
    ("rate = 50\n[grid]\nvx = 0.2\n", "[grid] needs 'duration'"),
    ("rate = 50\n[grid]\nvx = []\nduration = 1.6\n", "[grid] vx is an empty list"),
    ("rate = 50\n[grid]\nvx = 'fast'\nduration = 1.6\n", "[grid] vx (value 1) must be a finite number"),
    ("rate = 50\n[grid]\nvx = 0.2\nvz = 1\nduration = 1.6\n", "[grid] unknown key 'vz'"),
    ("rate = 50\n[grid]\nvx = [0.2, 3.0]\nduration = 1.6\n",
     "vx=3 vy=0 wz=0 duration=1.6: command 1 (t = 0 s: vx = 3 m/s"),
    ("rate = 50\n[grid]\nvx = [0.2, 0.9]\nduration = 1.6\n", "vx=0.9 vy=0 wz=0 duration=1.6: footstep 1"),
    ("rate = 50\n[grid]\nvx = 0.2\nwz = 0.1\nduration = 1.6\n", "is planar"),
    ("rate = 50\n[grid]\nvx = [0.2, 0.2]\nduration = 1.6\n", "the same walk as 'vx=0.2 vy=0 wz=0 duration=1.6'"),
    ("rate = 50\nhorizon = 5\n[grid]\nvx = 0.2\nduration = 1.6\n", "horizon = 5 would change nothing"),
    ("rate = 50\nhorizon = 0\n[grid]\nvx = 0.2\nduration = 1.6\n", "'horizon' must be a number of footsteps"),
    ("rate = 50\n[walk]\nsteps = 3\n[grid]\nvx = 0.2\nduration = 1.6\n", "[walk] 'steps'"),
    ("rate = 50\n[walk]\nstand_befor = 1\n[grid]\nvx = 0.2\nduration = 1.6\n",
     "[walk] unknown key 'stand_befor'; the keys of a dataset's [walk]: base_height,"),
    ("rate = 50\n[walk]\nsingle_support = 0.6025\n[grid]\nvx = 0.2\nduration = 1.6\n", "not a whole number"),
    ("rate = 50\nrobot = 'atlas'\n[grid]\nvx = 0.2\nduration = 1.6\n", "robot 'atlas'"),
    ("rate = 50\n[[schedule]]\nduration = 2\n", "schedule 1 ('schedule 1'): missing key 'command'"),
    ("rate = 50\n[[schedule]]\nname = 'a'\nduration = 2\ncommand = [{t = 0, vx = 0.2}]\n[[schedule]]\nname = 'a'\n"
     "duration = 2\ncommand = [{t = 0, vx = 0.3}]\n", "schedule 2: the name 'a' is another schedule's"),
    ("rate = 50\n[[schedule]]\nduration = 2\ncommand = [{t = 1, vx = 0.2}]\n",
     "bad.toml': schedule 1 ('schedule 1'): command 1 (t = 1 s"),
    ("rate = 50\n[[schedule]]\nname = 'x'\ncommand = [{vx = 0.2, vq = 1}]\nduration = 2\n", "unknown key 'vq'"),
    ("rate = 50\n[grid\n", "is not valid TOML"),
    # the memory check before the checks that go over every sample (they took longer than 300 s here)
    ("rate = 50\n[grid]\nvx = 0.1\nduration = 100000.0\n", "this walk has 20000601 nodes; planning it needs"),
])
def test_bad_dataset_files_exit_2_before_any_planning(tmp_path, body, cause):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    r = run_main("dataset", path, "-o", tmp_path / "out")
    assert r.returncode == 2, r.stdout + r.stderr
    assert cause in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_bad_options_exit_2(tiny, tmp_path):
    path, _ = tiny
    assert run_main("dataset", path, "-o", tmp_path / "o", "--jobs", "0").returncode == 2
    assert run_main("dataset", path, "-o", tmp_path / "o", "--max-entries", "-1").returncode == 2
    (tmp_path / "file").write_text("")
    r = run_main("dataset", path, "-o", tmp_path / "file")
    assert r.returncode == 2 and "is an existing file" in r.stderr
    r = run_main("dataset", path, "-o", tmp_path / "o", "--ray", "127.0.0.1:1")
    assert r.returncode == 2 and "cannot connect to the Ray cluster at '127.0.0.1:1'" in r.stderr
    assert not (tmp_path / "o").exists()
    r = run_main("dataset", path, "-o", tmp_path / "o", "--ray", "auto", "--jobs", "2")
    assert r.returncode == 2 and "jobs = 2 with Ray would change nothing" in r.stderr
    for kwargs in ({"jobs": 0}, {"jobs": 1.5}, {"max_entries": -1}, {"ray": 3}, {"retry_failed": "yes"},
                   {"ray": "auto", "jobs": 1}):
        with pytest.raises(ConfigError):
            walkgen.dataset(path, tmp_path / "o", **kwargs)
    with pytest.raises(ConfigError, match="not int"):
        walkgen.dataset(42, tmp_path / "o")


grid_value = st.one_of(st.none(), st.booleans(), st.text(max_size=3), st.floats(allow_nan=True),
                       st.floats(-0.5, 0.6), st.lists(st.floats(-0.2, 0.6), max_size=2),
                       st.lists(st.one_of(st.text(max_size=2), st.integers(-2, 3)), max_size=2))
top_value = st.one_of(grid_value, st.integers(-5, 300), st.sampled_from(["talos", "g1", "paper_biped", "x.toml"]),
                      st.dictionaries(st.sampled_from(["stand_after", "steps", "sample_period", "x"]),
                                      st.one_of(st.floats(0.0, 1.0), st.integers(0, 3)), max_size=2))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(top=st.dictionaries(st.sampled_from(["robot", "rate", "horizon", "walk", "schedule", "junk"]), top_value,
                           max_size=3),
       grid=st.one_of(st.none(), st.dictionaries(st.sampled_from(["vx", "vy", "wz", "duration", "x"]), grid_value,
                                                 max_size=4)))
def test_any_dataset_mapping_is_checked_or_a_walkgen_error(top, grid):
    """Whatever the keys and values, checking a dataset gives a dataset or a WalkgenError with a
    message (nothing is planned): and a description that loads reads back equal from its dict."""
    data = {**top, **({} if grid is None else {"grid": grid})}
    try:
        description = DatasetDescription.from_mapping(data)
        assert DatasetDescription.from_mapping(description.to_dict()) == description
        description.check()
    except WalkgenError as exc:
        assert str(exc)


toml_value = st.sampled_from(["50", "0", "-3", "30", "1e9", "nan", "inf", "true", '"x"', '"talos"', '"g1"', "[]",
                              "[0.1, 0.2]", "[0.1, 0.1]", '["a"]', "{}", "3", "1.6", "0.005", "0.0033"])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_dataset_file_loads_or_is_a_walkgen_error(tmp_path_factory, data):
    """Dataset files made of plausible and implausible lines, read as the command line reads them."""
    text = "".join(f"{k} = {data.draw(toml_value)}\n" for k in data.draw(
        st.lists(st.sampled_from(["rate", "robot", "horizon", "junk"]), unique=True, max_size=3)))
    for table, keys in (("[walk]", ["stand_after", "sample_period", "steps", "x"]),
                        ("[grid]", ["vx", "vy", "wz", "duration", "x"]),
                        ("[[schedule]]", ["name", "duration", "command", "x"])):
        if data.draw(st.booleans()):
            text += table + "\n" + "".join(f"{k} = {data.draw(toml_value)}\n" for k in data.draw(
                st.lists(st.sampled_from(keys), unique=True, max_size=4)))
    path = tmp_path_factory.mktemp("dataset_file") / "d.toml"
    path.write_text(text)
    try:
        load_dataset(path)
    except WalkgenError as exc:
        assert str(exc)


# ---------------------------------------------------------------------- the API's doors
def test_a_path_a_mapping_and_a_description_are_the_same_dataset(tiny, tmp_path):
    path, out = tiny
    from_file = DatasetDescription.from_toml(path)
    as_dict = from_file.to_dict()
    assert DatasetDescription.from_mapping(as_dict) == from_file
    again = DatasetDescription.from_mapping(json.loads(json.dumps(as_dict)))  # through JSON too
    assert again == from_file
    ids = [e.id for e in load_dataset(path).entries]
    assert [e.id for e in load_dataset(as_dict).entries] == ids
    assert [e.id for e in load_dataset(from_file).entries] == ids
    assert [e["id"] for e in json.loads((out / INDEX_JSON).read_text())["entries"]] == ids
    for spec in (path, as_dict, from_file):  # each door, on the planned folder: all there already
        run = walkgen.dataset(spec, out)
        assert (run.planned, run.skipped, run.ok, run.complete) == (0, 3, 3, True)
    changed = DatasetDescription.from_mapping({**as_dict, "rate": 100})
    assert changed != from_file and not set(e.id for e in changed.check().entries) & set(ids)


def test_output_stride_names_a_sample_period_that_keeps_the_rate():
    from walkgen.planner.walk import WalkDescription

    assert output_stride(50, 0.005) == 4 and output_stride(200, 0.005) == 1
    walk = WalkDescription()
    with pytest.raises(ConfigError, match=r"sample_period = 0\.0047619047619 s \(210 Hz\) to keep 30 Hz"):
        output_stride(30, 0.005, walk)
    period = 0.0047619047619
    assert output_stride(30, period) == 7
    for bad in (0, -1, float("nan"), True, "50"):
        with pytest.raises(ConfigError, match="rate must be a positive number"):
            output_stride(bad, 0.005)


def test_continuous_quaternions_flip_only_the_jumps():
    from walkgen.geometry import continuous_quaternions

    q = np.array([[0, 0, 0, 1.0], [0, 0, -0.1, -0.995], [0, 0, 0.2, 0.98], [0, 0, 0.3, 0.954]])
    out = continuous_quaternions(q)
    np.testing.assert_array_equal(out, [[0, 0, 0, 1.0], [0, 0, 0.1, 0.995], [0, 0, 0.2, 0.98], [0, 0, 0.3, 0.954]])
    assert continuous_quaternions(q[:1]).tolist() == q[:1].tolist()


def test_the_docs_loading_example_runs_with_numpy_alone(tiny):
    """docs/dataset.md's loading example, on the tiny dataset, in a Python of its own: it runs, and
    imports neither walkgen nor Pinocchio; the docs' array table lists every array of the format."""
    _, out = tiny
    doc = (Path(__file__).resolve().parents[1] / "docs" / "dataset.md").read_text()
    code = doc.split("Loading, with numpy alone:\n\n```python\n", 1)[1].split("```", 1)[0]
    code = code.replace('Path("out/dataset_talos")', f"Path({str(out)!r})")
    code += "import sys\nassert not [m for m in sys.modules if m.split('.')[0] in ('walkgen', 'pinocchio')]\n"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count(" 50.0 (") == 3 and "l_hip" in r.stdout
    for name in ARRAYS:
        assert f"| `{name}` |" in doc


@pytest.mark.parametrize("name, entries, horizons", [("paper_biped_grid", 9, 3), ("talos_grid", 27, 0),
                                                     ("g1_schedules", 2, 2)])
def test_the_example_datasets_pass_every_check(name, entries, horizons):
    """examples/datasets/*.toml as far as the checks made before planning (planning them is the
    measurement in docs/dataset.md)."""
    path = Path(__file__).resolve().parents[1] / "examples" / "datasets" / f"{name}.toml"
    dataset = load_dataset(path)
    assert len(dataset.entries) == entries and sum(e.horizon is not None for e in dataset.entries) == horizons
    assert len({e.id for e in dataset.entries}) == entries
