"""walkgen plan from the command line: summary, exit codes, clear errors, nothing half-written."""

from __future__ import annotations

import json

import pytest
from helpers import run_main

from walkgen.planner.plan import PLANAR_REQUIRED

#: The other cases call the same entry point in this process (a process each re-imports Pinocchio).
walkgen = run_main


@pytest.mark.xdist_group("preloaded_python")
def test_plan_writes_csv_and_json(tmp_path, preloaded_python):
    """The real command line, ``python -m walkgen.cli``, in a process of its own."""
    out = tmp_path / "out"
    r = preloaded_python.walkgen("plan", "--steps", "2", "-o", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    header = (out / "plan.csv").read_text().splitlines()[0].split(",")
    assert tuple(header[: len(PLANAR_REQUIRED)]) == PLANAR_REQUIRED
    meta = json.loads((out / "plan.json").read_text())
    assert meta["walk"]["steps"] == 2 and meta["method"] == "bvp"
    assert meta["summary"]["max_zmp_error_m"] < 1e-10
    assert {"pinocchio", "numpy", "scipy"} <= set(meta["versions"])
    assert "max |zmp_x - zmp_ref_x|" in r.stdout and "newton iterations" in r.stdout


def test_config_file_and_overrides(tmp_path):
    cfg = tmp_path / "walk.toml"
    cfg.write_text("steps = 3\nstep_length = 0.2\nsingle_support = 0.8\n")
    r = walkgen("plan", str(cfg), "--step-length", "0.25", "-o", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    walk = json.loads((tmp_path / "o" / "plan.json").read_text())["walk"]
    assert (walk["steps"], walk["step_length"], walk["single_support"]) == (3, 0.25, 0.8)


def _assert_user_error(r, out, *fragments):
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr
    for f in fragments:
        assert f in r.stderr, r.stderr
    assert not out.exists() or not any(out.iterdir())


def test_unreachable_step_is_named(tmp_path):
    out = tmp_path / "o"
    r = walkgen("plan", "--step-length", "0.9", "-o", str(out))
    _assert_user_error(r, out, "step 1", "out of reach by")
    excess = float(r.stderr.split("out of reach by ")[1].split(" m")[0])
    assert 0.05 < excess < 0.2  # 0.9 m against two legs' reach at 0.843 m


@pytest.mark.parametrize("text,fragments", [
    ("stpes = 4\n", ["unknown key 'stpes'", "valid keys:", "steps", "step_length"]),
    ("single_support = -0.6\n", ["single_support", "positive"]),
    ("double_support = 0\n", ["double_support", "positive"]),
    ("steps = 'four'\n", ["steps", "integer"]),
    ("steps = [\n", ["not valid TOML"]),
])
def test_malformed_config(tmp_path, text, fragments):
    cfg = tmp_path / "walk.toml"
    cfg.write_text(text)
    out = tmp_path / "o"
    _assert_user_error(walkgen("plan", str(cfg), "-o", str(out)), out, *fragments)


def test_missing_config(tmp_path):
    out = tmp_path / "o"
    _assert_user_error(walkgen("plan", str(tmp_path / "nope.toml"), "-o", str(out)), out, "does not exist")


@pytest.mark.xdist_group("ivp")
def test_ivp_divergence_exits_1_with_time_and_cause(tmp_path):
    """The command line runs the real forward integration (no stand-in) and reports its runaway."""
    out = tmp_path / "o"
    r = walkgen("plan", "--method", "ivp", "-o", str(out))
    assert r.returncode == 1
    assert "Traceback" not in r.stderr
    assert "diverged at t = 1." in r.stderr and "leg" in r.stderr
    assert not out.exists()


def test_a_plan_replayed_on_another_robot_or_without_its_plan_json_says_why(default_plan, tmp_path):
    """`validate --robot` naming another robot than plan.json's: the message says whose plan it is
    (it listed the missing columns only); a replanned plan.csv alone (no plan.json: no first
    velocity) is replayed from rest, and the replay says so first."""
    import shutil

    import walkgen

    plan, csv_path = default_plan
    r = run_main("validate", str(csv_path), "--robot", "g1", "-o", str(tmp_path / "v"))
    assert r.returncode == 2 and "its plan.json says it is for robot 'paper_biped'" in r.stderr
    alone = tmp_path / "alone"
    alone.mkdir()
    walkgen.replan(plan, 2.1).write(tmp_path / "replanned")
    shutil.copy(tmp_path / "replanned" / "plan.csv", alone / "plan.csv")
    said = []
    walkgen.validate(alone / "plan.csv", robot="paper_biped", progress=said.append)
    assert any("starts at t = 2.100 s and has no plan.json" in line for line in said)
    said.clear()
    walkgen.validate(tmp_path / "replanned" / "plan.csv", progress=said.append)
    assert not any("has no plan.json" in line for line in said)


def test_validate_draws_the_figures_when_asked(default_plan, tmp_path):
    """`walkgen validate --figures`: the validation and every figure it allows, into the output folder
    (figures of a validation needed walkgen.viz.write_figures or a script); without it, none."""
    from walkgen.outputs import FIGURE_FILES

    _, csv_path = default_plan
    r = run_main("validate", str(csv_path), "--figures", "-o", str(tmp_path / "with"), "-q")
    assert r.returncode == 0, r.stderr
    assert set(FIGURE_FILES.values()) <= {p.name for p in (tmp_path / "with").iterdir()}
    r = run_main("validate", str(csv_path), "-o", str(tmp_path / "without"), "-q")
    assert r.returncode == 0 and not [p for p in (tmp_path / "without").iterdir() if p.suffix == ".png"]
