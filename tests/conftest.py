"""Shared fixtures: plans are expensive, so each walk is planned once per test session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

#: The property tests (Hypothesis) draw new examples at every local run. On CI (the CI variable,
#: set where .ci/run runs) they draw the same ones every run, so that a run's verdict is the code's
#: and not the draw's: an escape found locally is fixed and kept as an @example.
settings.register_profile("ci", derandomize=True, database=None)
if os.environ.get("CI"):
    settings.load_profile("ci")

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ.get("PYTEST_XDIST_WORKER"):
    # One BLAS thread per xdist worker: the workers already fill the cores, and OpenBLAS threads
    # spinning against the other worker made numpy-heavy tests (ivp, preview) 5-20x slower.
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")


#: Modules of quick tests, run after the others. pytest-xdist's loadgroup hands out the xdist
#: groups first (largest first), then the other tests in collection order as workers free up:
#: with the quick ones last, the long tests start early and the quick ones fill in at the end,
#: so that both workers finish at about the same time instead of one waiting on a long last test.
QUICK_MODULES = frozenset({"test_atomic.py", "test_cli.py", "test_derivatives.py", "test_mjcf.py", "test_model.py",
                           "test_outputs.py", "test_planner.py", "test_preview.py"})


def pytest_collection_modifyitems(session, config, items):
    """Collect QUICK_MODULES last (a stable sort: the order within each part is unchanged), and put
    the tests of a module that use one of its module-scoped fixtures in one xdist group (unless
    they are in a group already): a module fixture is computed once per worker that runs a test
    using it, and split between the two workers, a replay or a plan made for a module's tests
    was made twice."""
    items.sort(key=lambda item: item.path.name in QUICK_MODULES)
    for item in items:
        if next(item.iter_markers("xdist_group"), None) is not None or not hasattr(item, "_fixtureinfo"):
            continue
        defs = item._fixtureinfo.name2fixturedefs
        if any(d.scope == "module" and Path(d.baseid.split("::")[0]).name == item.path.name
               for name in item.fixturenames for d in defs.get(name, ())):
            item.add_marker(pytest.mark.xdist_group(f"module:{item.path.stem}"))


def once_per_session(tmp_path_factory, name: str, make):
    """``make()``, computed once per test session by whichever xdist worker asks first, and read
    back (pickled) by the other workers, which wait for it instead of computing it again.

    A session fixture alone is computed once per *worker*; with plans used by tests on both workers,
    each plan was made twice. ``make`` must return plain data (a Plan pickles; a MuJoCo model does not)
    and files it writes must be under ``tmp_path_factory`` (one tree per session, shared by the workers)."""
    import fcntl
    import pickle

    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the session's folder, above each worker's own
    path = root / f"once_{name}.pickle"
    with open(root / f"once_{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if path.exists():
            return pickle.loads(path.read_bytes())
        value = make()
        path.write_bytes(pickle.dumps(value))
        return value


def _plan(tmp_path_factory, name: str, walk=None, **keys):
    """(Plan, path to plan.csv) of ``walk`` (default: ``WalkDescription(**keys)``), bvp planner, once per session."""
    def make():
        from walkgen.planner import WalkDescription, plan_walk

        plan = plan_walk(walk if walk is not None else WalkDescription(**keys), "bvp")
        out = tmp_path_factory.mktemp(name)
        plan.write(out)
        return plan, out / "plan.csv"

    return once_per_session(tmp_path_factory, name, make)


@pytest.fixture(scope="session")
def default_plan(tmp_path_factory):
    """(Plan, path to plan.csv) of the default walk (the paper's robot and walk, 4 steps)."""
    return _plan(tmp_path_factory, "default")


def _replay(tmp_path_factory, name: str, plan_csv):
    """The default replay (``validate_plan_file``, open loop) of ``plan_csv``, once per session."""
    def make():
        from walkgen.validation import validate_plan_file

        return validate_plan_file(plan_csv)

    return once_per_session(tmp_path_factory, f"replay_{name}", make)


@pytest.fixture(scope="session")
def default_result(tmp_path_factory, default_plan):
    """The ValidationResult of the default walk's replay (PD + feed-forward, open loop)."""
    return _replay(tmp_path_factory, "default", default_plan[1])


@pytest.fixture(scope="session")
def talos_result(tmp_path_factory, talos_plan):
    """The ValidationResult of Talos' default walk's replay (PD + feed-forward, open loop)."""
    return _replay(tmp_path_factory, "talos", talos_plan[1])


@pytest.fixture(scope="session")
def short_plan(tmp_path_factory):
    """(Plan, path to plan.csv) of the paper biped's 2-step walk of 0.25 m steps, half a second of
    standing at each end (the stabilizer's and the estimator's tests)."""
    return _plan(tmp_path_factory, "short", steps=2, step_length=0.25, stand_before=0.5, stand_after=0.5)


@pytest.fixture(scope="session")
def short_stabilized(tmp_path_factory, short_plan):
    """The stabilized replay of ``short_plan`` read back from its files, noiseless sensors, settling
    0.3 s after the plan (seed 0), once per session."""
    def make():
        from walkgen.planner.plan import read_plan_csv
        from walkgen.validation import ReplayOptions, validate_plan_table

        return validate_plan_table(read_plan_csv(short_plan[1]), ReplayOptions(stabilizer=True, settle=0.3))

    return once_per_session(tmp_path_factory, "short_stabilized", make)


@pytest.fixture(scope="session")
def ten_step_plan(tmp_path_factory):
    """(Plan, path to plan.csv) of a 10-step walk."""
    return _plan(tmp_path_factory, "ten", steps=10)


@pytest.fixture(scope="session")
def romeo_plan(tmp_path_factory):
    """(folder, CompletedProcess) of ``walkgen plan --robot tests/robots/romeo.toml --steps 3 -o FOLDER``
    (its output printed, not -q), by the command line's entry point in this process: planned once for
    the tests of the limits and of the robot files that both need it (xdist group "romeo")."""
    from pathlib import Path

    from helpers import run_main

    out = tmp_path_factory.mktemp("romeo") / "romeo"
    return out, run_main("plan", "--robot", Path(__file__).resolve().parent / "robots" / "romeo.toml",
                         "--steps", "3", "-o", out)


@pytest.fixture(scope="session")
def paper_robot():
    from walkgen.models import load_robot

    return load_robot()


@pytest.fixture(scope="session")
def talos_plan(tmp_path_factory):
    """(Plan, path to plan.csv) of Talos' default walk (6 steps of 0.2 m, bvp planner)."""
    from walkgen.planner import WalkDescription

    return _plan(tmp_path_factory, "talos", WalkDescription.for_robot("talos"))


@pytest.fixture(scope="session")
def g1_plan(tmp_path_factory):
    """(Plan, path to plan.csv) of the G1's default walk (6 steps of 0.15 m, bvp planner)."""
    return _plan(tmp_path_factory, "g1", robot="g1")


@pytest.fixture(scope="session")
def ivp_divergence():
    """The DivergenceError of the ivp planner on the default walk (computed once: it takes seconds).

    Tests that use it are in the xdist group "ivp", so that one worker computes it once.
    """
    from walkgen.errors import DivergenceError
    from walkgen.planner import WalkDescription, plan_walk

    with pytest.raises(DivergenceError) as info:
        plan_walk(WalkDescription(), "ivp")
    return info.value


@pytest.fixture(scope="session")
def preloaded_python(tmp_path_factory):
    """:class:`helpers.PreloadedPython`: scripts run in processes of their own, without loading the
    heavy libraries each time. Its tests share the xdist group "preloaded_python" (one per session)."""
    from helpers import PreloadedPython

    py = PreloadedPython(tmp_path_factory.mktemp("preloaded_python"))
    yield py
    py.close()
