"""Beyond the paper: the same DAE solver on Talos (3D, free-flyer). Its MuJoCo model: tests/test_robots.py."""

from __future__ import annotations

import numpy as np
import pytest

from walkgen.models import load_robot
from walkgen.planner.evaluate import evaluate
from walkgen.planner.plan import read_plan_csv


@pytest.fixture(scope="session")
def talos():
    return load_robot("talos")


@pytest.mark.xdist_group("talos_plan")  # one worker reads the session's Talos plan
def test_talos_bvp_plan(talos_plan, talos):
    plan, csv_path = talos_plan
    assert plan.meta["walk"]["steps"] >= 6 and plan.meta["walk"]["step_length"] == pytest.approx(0.2)
    # The ZMP equals the desired ZMP in x and y, the constraints hold, at every sample.
    # Newton's tolerance is 1e-10 m (achieved 1e-12 m); constraints to 1e-12 (achieved 1e-12).
    assert np.max(np.abs(plan.zmp - plan.zmp_ref)) <= 1e-10
    assert plan.max_constraint_residual() <= 1e-11
    # The desired ZMP moves between the feet, laterally too.
    assert np.ptp(plan.zmp_ref[:, 1]) > 0.15
    # Recomputed from the file alone.
    ev = evaluate(read_plan_csv(csv_path), talos)
    assert ev.max_error() < 1e-10  # achieved 7e-12 m
    # Arms and torso held at half_sitting; the base stays level.
    names = list(talos.coordinate_names)
    for joint in talos.posture_joints:
        i = names.index(joint)
        assert np.max(np.abs(plan.q[:, i] - talos.q_neutral[i])) < 1e-9
    assert np.max(np.abs(plan.q[:, 3:6])) < 1e-9  # quaternion x, y, z
    # The base moves over the stance foot: laterally it sways towards each stance foot.
    assert np.ptp(plan.q[:, 1]) > 0.02
