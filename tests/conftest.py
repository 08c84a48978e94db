"""Shared fixtures: plans are expensive, so each walk is planned once per test session."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ.get("PYTEST_XDIST_WORKER"):
    # One BLAS thread per xdist worker: the workers already fill the cores, and OpenBLAS threads
    # spinning against the other worker made numpy-heavy tests (ivp, preview) 5-20x slower.
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")


def _plan(tmp_path_factory, name: str, **walk):
    from walkgen.planner import WalkDescription, plan_walk

    plan = plan_walk(WalkDescription(**walk), "bvp")
    out = tmp_path_factory.mktemp(name)
    plan.write(out)
    return plan, out / "plan.csv"


@pytest.fixture(scope="session")
def default_plan(tmp_path_factory):
    """(Plan, path to plan.csv) of the default walk (the paper's robot and walk, 4 steps)."""
    return _plan(tmp_path_factory, "default")


@pytest.fixture(scope="session")
def ten_step_plan(tmp_path_factory):
    """(Plan, path to plan.csv) of a 10-step walk."""
    return _plan(tmp_path_factory, "ten", steps=10)


@pytest.fixture(scope="session")
def paper_robot():
    from walkgen.models import load_robot

    return load_robot()


@pytest.fixture(scope="session")
def talos_plan(tmp_path_factory):
    """(Plan, path to plan.csv) of Talos' default walk (6 steps of 0.2 m, bvp planner)."""
    from walkgen.planner import WalkDescription, plan_walk

    plan = plan_walk(WalkDescription.for_robot("talos"), "bvp")
    out = tmp_path_factory.mktemp("talos")
    plan.write(out)
    return plan, out / "plan.csv"


@pytest.fixture(scope="session")
def g1_plan(tmp_path_factory):
    """(Plan, path to plan.csv) of the G1's default walk (6 steps of 0.15 m, bvp planner)."""
    from walkgen.planner import WalkDescription, plan_walk

    plan = plan_walk(WalkDescription(robot="g1"), "bvp")
    out = tmp_path_factory.mktemp("g1")
    plan.write(out)
    return plan, out / "plan.csv"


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
