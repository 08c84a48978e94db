"""Beyond the paper: the same DAE solver on Talos (3D, free-flyer), and its MuJoCo model."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from walkgen.models import load_robot
from walkgen.planner.evaluate import evaluate
from walkgen.planner.plan import read_plan_csv


@pytest.fixture(scope="session")
def talos():
    return load_robot("talos")


def test_mujoco_model_matches_pinocchio(talos):
    import mujoco

    from walkgen.models.talos_mujoco import TalosMapping, load_talos_mujoco

    pm, pd = talos.model, talos.model.createData()
    m = load_talos_mujoco()
    d = mujoco.MjData(m)
    mp = TalosMapping.between(pm, m)
    assert m.nv == pm.nv and m.nu == pm.nv - 6
    assert sum(m.body_mass) == pytest.approx(pin.computeTotalMass(pm), abs=1e-9)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = pin.neutral(pm)
        q[:3] = rng.normal(size=3)
        q[3:7] = pin.Quaternion(pin.exp3(rng.normal(size=3))).coeffs()
        q[7:] = rng.uniform(-0.5, 0.5, pm.nq - 7)
        v = rng.normal(size=pm.nv)
        d.qpos[:], d.qvel[:] = mp.qpos(q), mp.qvel(q, v)
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        pin.framesForwardKinematics(pm, pd, q)
        for side in ("left", "right"):
            frame = pd.oMf[pm.getFrameId(f"{side}_sole_link")]
            assert np.max(np.abs(d.site(f"{side}_sole").xpos - frame.translation)) < 1e-9
            assert np.max(np.abs(d.site(f"{side}_sole").xmat.reshape(3, 3) - frame.rotation)) < 1e-9
        assert np.max(np.abs(d.subtree_com[0] - pin.centerOfMass(pm, pd, q))) < 1e-9
        pin.computeCentroidalMomentum(pm, pd, q, v)
        assert np.max(np.abs(d.subtree_linvel[0] * sum(m.body_mass) - pd.hg.linear)) < 1e-9
        assert np.max(np.abs(mp.q(mp.qpos(q)) - q)) < 1e-15


def test_foot_boxes_sit_on_the_soles(talos):
    """The box's bottom face is the sole frame, so a planned sole at z = 0 touches the floor."""
    import mujoco

    from walkgen.models.talos_mujoco import FOOT_GEOMS, TalosMapping, load_talos_mujoco

    m = load_talos_mujoco()
    d = mujoco.MjData(m)
    d.qpos[:] = TalosMapping.between(talos.model, m).qpos(talos.q_neutral)
    mujoco.mj_kinematics(m, d)
    for side, name in FOOT_GEOMS.items():
        g = d.geom(name)
        bottom = g.xpos - g.xmat.reshape(3, 3)[:, 2] * m.geom(name).size[2]
        assert np.linalg.norm(bottom - d.site(f"{side}_sole").xpos) < 1e-9
        assert 2 * m.geom(name).size[0] == pytest.approx(talos.sole_length)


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
