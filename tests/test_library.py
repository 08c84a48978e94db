"""walkgen as a library: one installed name, the API of the README, the examples, the docs.

- Installing walkgen next to unrelated packages named ``models`` or ``planner`` breaks neither.
- The README's API example runs as written, and the scripts in ``examples/`` run.
- Every module is in the API reference, and nothing in the repository points at files it lacks.
"""

from __future__ import annotations

import os
import pkgutil
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import walkgen

ROOT = Path(__file__).resolve().parents[1]


def _run(args, cwd, env=None, timeout=300):
    return subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def test_import_walkgen_is_light_and_the_api_is_lazy():
    code = ("import sys, walkgen; heavy = [m for m in ('mujoco', 'pinocchio', 'rerun', 'matplotlib') "
            "if m in sys.modules]; assert not heavy, heavy; walkgen.plan; assert 'pinocchio' in sys.modules; "
            "print(sorted(set(walkgen.__all__) - set(dir(walkgen))))")
    r = _run(["-c", code], cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"  # __all__ names only what exists


@pytest.mark.long  # a pip install into a fresh virtual environment (make test-long)
def test_installs_beside_unrelated_models_and_planner_packages(tmp_path):
    """A wheel of walkgen, installed into a folder that already has top-level ``models`` and
    ``planner`` packages of someone else's, leaves both importable and walkgen working."""
    wheel_dir, site, src = tmp_path / "wheel", tmp_path / "site", tmp_path / "src"
    # Built from a copy: setuptools writes build/ and *.egg-info into the tree it builds.
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "build", "*.egg-info", "out",
                                                             "bench_out", "_build", "__pycache__"))
    r = _run(["-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheel_dir), str(src)], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("models", "planner"):
        (site / name).mkdir(parents=True)
        (site / name / "__init__.py").write_text(f"WHO = 'the user\\'s own {name}'\n")
    wheel = next(wheel_dir.glob("walkgen-*.whl"))
    r = _run(["-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    import zipfile

    top = {name.split("/")[0] for name in zipfile.ZipFile(wheel).namelist()}
    assert {t for t in top if not t.endswith(".dist-info")} == {"walkgen"}  # nothing generic is installed
    assert (site / "walkgen" / "validation" / "replay.py").is_file() and (site / "walkgen" / "models").is_dir()
    code = ("import models, planner, walkgen, walkgen.planner, walkgen.validation, walkgen.viz; "
            f"assert walkgen.__file__.startswith({str(site)!r}), walkgen.__file__; "
            "print(models.WHO, '|', planner.WHO); print(walkgen.plan(steps=2).max_zmp_error())")
    # Run away from the source tree, with the wheel's copy first on the path.
    r = _run(["-c", code], cwd=tmp_path, env={"PYTHONPATH": str(site)})
    assert r.returncode == 0, r.stderr[-2000:]
    who, err = r.stdout.strip().splitlines()
    assert who == "the user's own models | the user's own planner"
    assert float(err) < 1e-9


@pytest.mark.xdist_group("preloaded_python")
def test_the_readme_api_example_runs_as_written(tmp_path, preloaded_python):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    example = next(b for b in blocks if "walkgen.validate(" in b)
    r = preloaded_python.run(["-c", example], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert {p.name for p in (tmp_path / "out").iterdir()} == {"plan.csv", "plan.json", "validation.json", "sim.csv"}


@pytest.mark.xdist_group("preloaded_python")
@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "examples").glob("*.py")))
def test_example_runs(script, tmp_path, preloaded_python):
    r = preloaded_python.run([str(ROOT / "examples" / script), str(tmp_path / "out")], cwd=tmp_path)
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr


#: each script under scripts/ and input it must refuse at once: (arguments, words the message must name).
#: ``FILE`` is an existing file where a folder (or a file's folder) is asked for.
BAD_SCRIPT_INPUTS = {
    "bench.py": [(["--quick", "-o", "FILE"], "existing file")],
    "bench_long_walks.py": [(["--horizon", "0"], "--horizon"), (["-o", "FILE"], "existing file")],
    "bench_planner.py": [(["--repeat", "0"], "--repeat"), (["--quick", "-o", "FILE"], "existing file")],
    "bench_replan.py": [(["--robots", "nosuch"], "unknown robot 'nosuch'"), (["--repeat", "x"], "--repeat"),
                        (["-o", "FILE"], "existing file")],
    "bench_talos.py": [(["--repeat", "-1"], "--repeat"), (["-o", "FILE"], "existing file")],
    "bench_validate.py": [(["--repeat", "0"], "--repeat"), (["-o", "FILE"], "existing file")],
    "examples_table.py": [(["-o", "FILE"], "existing file")],
    "plan_and_validate.py": [(["--robot", "nosuch"], "unknown robot 'nosuch'")],
    "push_recovery.py": [(["--robot", "nosuch"], "unknown robot 'nosuch'"), (["--impulse", "-1"], "impulse"),
                         (["-o", "FILE"], "existing file"), (["--figure", "FILE/x.png"], "existing file"),
                         (["--direction", "up"], "--direction"), (["--impulse", "0"], "pushes nothing"),
                         (["--figure", "x.xyz"], "no figure format")],
    "replan_budget_pushes.py": [(["--jobs", "0"], "--jobs"), (["-o", "FILE/x.json"], "existing file")],
    "robustness_table.py": [(["no/such/sweep"], "robustness.json does not exist"),
                            (["FILE", "--columns"], "trials.jsonl does not exist")],
    "sensor_noise_table.py": [(["--jobs", "0"], "--jobs")],
    "stairs_capture.py": [(["-o", "FILE/x.json"], "existing file")],
    "walk_on_command.py": [(["--robots", "nosuch"], "unknown robot 'nosuch'"),
                           (["--robots", "g1", "--commands", "no/such.toml"], "does not exist"),
                           (["--robots", "g1", "-o", "FILE"], "existing file")],
}
#: scripts that take no user input to refuse (tools of the repository's own checks)
SCRIPTS_WITHOUT_INPUT = {"lint_layers.py", "mutate_stabilizer.py"}


def test_every_script_has_its_bad_inputs_listed():
    scripts = {p.name for p in (ROOT / "scripts").glob("*.py")}
    assert sorted(scripts - SCRIPTS_WITHOUT_INPUT - set(BAD_SCRIPT_INPUTS)) == []
    assert sorted(set(BAD_SCRIPT_INPUTS) - scripts) == []


@pytest.mark.xdist_group("preloaded_python")
@pytest.mark.parametrize("script,args,named", [(s, a, n) for s, cases in BAD_SCRIPT_INPUTS.items() for a, n in cases],
                         ids=lambda v: " ".join(v) if isinstance(v, list) else str(v))
def test_a_script_refuses_bad_input_at_once_with_exit_2_and_no_traceback(script, args, named, tmp_path,
                                                                         preloaded_python):
    """Bad input to a script: one message naming the cause, exit 2, before any long work, nothing written."""
    (tmp_path / "FILE").write_text("in the way\n")
    args = [a.replace("FILE", str(tmp_path / "FILE")) for a in args]
    r = preloaded_python.run([str(ROOT / "scripts" / script), *args], cwd=tmp_path)
    assert r.returncode == 2, (r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr and named in r.stderr, r.stderr[-2000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["FILE"]  # nothing made, nothing half-written


def test_api_errors_are_walkgen_errors():
    with pytest.raises(walkgen.ConfigError, match="unknown key 'stepz'"):
        walkgen.plan(stepz=3)
    with pytest.raises(walkgen.ConfigError, match="a walk is a TOML path, a mapping or a WalkDescription"):
        walkgen.plan(42)
    with pytest.raises(walkgen.PlanFileError, match="does not exist"):
        walkgen.validate("no/such/plan.csv")
    with pytest.raises(walkgen.ConfigError, match="walkgen.validate"):
        walkgen.validate("no/such/plan.csv", stiffness=3)


def test_every_module_is_in_the_api_reference():
    documented = set()
    for rst in (ROOT / "docs" / "api").glob("*.rst"):
        documented |= set(re.findall(r"^\.\. automodule:: (\S+)", rst.read_text(), flags=re.M))
    modules = {m.name for m in pkgutil.walk_packages(walkgen.__path__, "walkgen.")}
    for pkg in ("planner", "validation", "models", "viz"):
        sub = __import__(f"walkgen.{pkg}", fromlist=["_"])
        modules |= {m.name for m in pkgutil.walk_packages(sub.__path__, f"walkgen.{pkg}.")}
    packages = {"walkgen.planner", "walkgen.validation", "walkgen.models", "walkgen.viz"}
    assert sorted(modules - packages - documented) == []
    assert sorted(documented - modules) == []


def test_the_repository_stands_alone():
    """No file points at the design notes or API notes that live outside the repository."""
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    if not tracked:
        pytest.fail("not a git checkout: cannot list the repository's files")
    pattern = re.compile(r"DESIGN\.md|API[- ]NOTES|API notes|\.\./shared")
    offenders = [f for f in tracked if f.endswith((".py", ".md", ".toml", ".rst", ".txt", ".cfg"))
                 and f != "tests/test_library.py" and pattern.search((ROOT / f).read_text(errors="replace"))]
    assert offenders == []


def test_every_walkgen_error_is_importable_from_walkgen():
    """A user catches what the API raises by its name in walkgen (ResourceError and RobotFileError were
    only in walkgen.errors)."""
    import walkgen.errors

    kinds = {n for n, c in vars(walkgen.errors).items() if isinstance(c, type) and issubclass(c, Exception)}
    assert kinds <= set(walkgen.__all__) and all(getattr(walkgen, n) is getattr(walkgen.errors, n) for n in kinds)
