"""The paper biped's MuJoCo model, built from its URDF with a planar root like every robot's
(:mod:`walkgen.models.urdf_mujoco`): its qpos is the plan's q, its feet are the 0.20 m boxes of
Table 1's soles, its contact-free dynamics are Pinocchio's, only robot-floor pairs collide and
the contact settings reach it. (Masses, inertias and kinematics of every robot against
Pinocchio: ``test_robots.py``.)
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from walkgen.errors import ConfigError
from walkgen.geometry import GRAVITY
from walkgen.models import PAPER_BIPED, load_robot
from walkgen.models.paper_biped import LEG_JOINTS, PLANAR_COORDINATES
from walkgen.models.urdf_mujoco import FLOOR_GEOM, ContactParams, build_spec, foot_geoms, load_mujoco_robot

TOL = 1e-9


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def models(robot):
    return robot.model, load_mujoco_robot(robot)


def random_configurations(n: int, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.5, 1.5, size=(n, 9))
    q[:, 1] += 0.8
    q[:, [4, 7]] = rng.uniform(0.05, 2.5, size=(n, 2))  # knees within their range: no joint stop acts
    return q


def test_joint_names_are_the_plan_coordinates(models):
    _, m = models
    assert tuple(m.joint(j).name for j in range(m.njnt)) == PLANAR_COORDINATES
    assert tuple(m.actuator(a).name for a in range(m.nu)) == LEG_JOINTS
    assert [m.joint(j).type[0] for j in range(3)] == [mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_SLIDE,
                                                     mujoco.mjtJoint.mjJNT_HINGE]


def test_feet_are_boxes_of_the_described_size(models):
    _, m = models
    for geom in foot_geoms().values():
        assert m.geom(geom).type == mujoco.mjtGeom.mjGEOM_BOX
        np.testing.assert_allclose(2 * m.geom(geom).size, [PAPER_BIPED.sole_length, PAPER_BIPED.foot_width,
                                                           PAPER_BIPED.foot.length], atol=1e-15)


def test_gravity_matches(models):
    pm, m = models
    np.testing.assert_allclose(m.opt.gravity, pm.gravity.linear, atol=TOL)
    assert GRAVITY == pytest.approx(-pm.gravity.linear[2], abs=TOL)


def test_mass_matrix_and_inverse_dynamics_match(models):
    """Contact-free dynamics: M(q) by mj_fullM vs crba, mj_inverse vs rnea at random (q, v, a)."""
    pm, m = models
    pd, d = pm.createData(), mujoco.MjData(m)
    m_free = load_mujoco_robot(load_robot())
    m_free.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    d_free = mujoco.MjData(m_free)
    rng = np.random.default_rng(11)
    M = np.zeros((m.nv, m.nv))
    for q in random_configurations(20, seed=3):
        v, a = rng.normal(size=9), rng.normal(size=9)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        np.testing.assert_allclose(M, pin.crba(pm, pd, q), atol=TOL)
        d_free.qpos[:], d_free.qvel[:], d_free.qacc[:] = q, v, a
        mujoco.mj_inverse(m_free, d_free)
        np.testing.assert_allclose(d_free.qfrc_inverse, pin.rnea(pm, pd, q, v, a), atol=TOL)


def test_only_robot_floor_pairs_collide(models):
    _, m = models
    floor = m.geom(FLOOR_GEOM)
    for g in range(m.ngeom):
        if g == floor.id:
            continue
        with_floor = (m.geom_contype[g] & floor.conaffinity[0]) or (floor.contype[0] & m.geom_conaffinity[g])
        assert with_floor, m.geom(g).name
        for h in range(m.ngeom):
            if h != floor.id and h != g:
                assert not ((m.geom_contype[g] & m.geom_conaffinity[h]) or (m.geom_contype[h] & m.geom_conaffinity[g]))


def test_contact_parameters_reach_the_model(robot):
    c = ContactParams(friction=0.7, solref_timeconst=0.01, solref_dampratio=0.9, solimp=(0.9, 0.95, 0.002))
    m = load_mujoco_robot(robot, c, timestep=0.002)
    floor = m.geom(FLOOR_GEOM)
    assert floor.friction[0] == pytest.approx(0.7)
    np.testing.assert_allclose(floor.solref, [0.01, 0.9])
    np.testing.assert_allclose(floor.solimp[:3], [0.9, 0.95, 0.002])
    assert m.opt.timestep == pytest.approx(0.002)


def test_bad_contact_parameters_are_named(robot):
    with pytest.raises(ConfigError, match="twice the timestep"):
        build_spec(robot, ContactParams(solref_timeconst=0.001), timestep=0.001)
    with pytest.raises(ConfigError, match="condim"):
        ContactParams(condim=2)


def test_armature_changes_the_joint_torques_only_not_the_ground_reaction(models):
    """Armature adds to the leg joints' own rows of M: the root rows of the inverse dynamics,
    i.e. the ground reaction and the ZMP a motion needs, are those of the description's robot."""
    pm, _ = models
    pd = pm.createData()
    armature = 0.05
    m = load_mujoco_robot(load_robot(), armature=armature)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    for q in random_configurations(10, seed=9):
        v, a = rng.normal(size=9), rng.normal(size=9)
        d.qpos[:], d.qvel[:], d.qacc[:] = q, v, a
        mujoco.mj_inverse(m, d)
        tau = pin.rnea(pm, pd, q, v, a)
        np.testing.assert_allclose(d.qfrc_inverse[:3], tau[:3], atol=TOL)
        np.testing.assert_allclose(d.qfrc_inverse[3:], tau[3:] + armature * a[3:], atol=TOL)


def test_the_actuators_alone_saturate_at_the_effort_limits(robot):
    """The URDF's effort limits (which MuJoCo's import makes joint force ranges) act through the
    actuators only: a replay without torque limits has none."""
    m = load_mujoco_robot(robot)
    assert not m.jnt_actfrclimited.any() and not m.actuator_forcelimited.any()
    m = load_mujoco_robot(robot, effort_limits={"l_hip": 150.0, "r_knee": 200.0})
    assert not m.jnt_actfrclimited.any()
    assert [m.actuator(a).name for a in range(m.nu) if m.actuator_forcelimited[a]] == ["l_hip", "r_knee"]
    np.testing.assert_allclose(m.actuator("r_knee").forcerange, [-200.0, 200.0])


def test_replay_models_are_compiled_once_and_handed_out_as_copies(robot):
    """ReplayRobot.load_model keeps the compiled model: a second call with the same inputs gives a
    copy of it (what a perturbation changes in one replay's model is not in the next one's), and
    each input it depends on (timestep, armature, terrain, effort limits, contact) gives a model of its own."""
    from walkgen.models.terrain import Box
    from walkgen.validation.robots import replay_robot

    rr = replay_robot(robot)
    first = rr.load_model(None, timestep=0.001, armature=0.0)
    mass = first.body_mass.copy()
    first.body_mass[:] *= 2.0
    first.opt.gravity[:] = 0.0
    second = rr.load_model(None, timestep=0.001, armature=0.0)
    assert second is not first
    np.testing.assert_array_equal(second.body_mass, mass)
    assert second.opt.gravity[2] == pytest.approx(-GRAVITY)
    fresh = build_spec(robot, None, timestep=0.001, armature=0.0).compile()
    for field in ("body_mass", "body_inertia", "dof_armature", "geom_size", "actuator_gainprm"):
        np.testing.assert_array_equal(getattr(second, field), getattr(fresh, field), err_msg=field)

    tread = Box(center=(0.5, 0.0, 0.025), half_size=(0.2, 0.3, 0.025))
    knee = {LEG_JOINTS[1]: 50.0}
    variants = {"timestep": (rr.load_model(None, timestep=0.002, armature=0.0), lambda m: m.opt.timestep == 0.002),
                "armature": (rr.load_model(None, timestep=0.001, armature=0.05),
                             lambda m: m.dof_armature.max() == 0.05),
                "terrain": (rr.load_model(None, timestep=0.001, armature=0.0, terrain=[tread]),
                            lambda m: m.ngeom == fresh.ngeom + 1),
                "effort limits": (rr.load_model(None, timestep=0.001, armature=0.0, effort_limits=knee),
                                  lambda m: bool(m.actuator_forcelimited.any())),
                "contact": (rr.load_model(ContactParams(friction=0.5), timestep=0.001, armature=0.0),
                            lambda m: m.geom_friction[:, 0].min() == 0.5)}
    for name, (m, changed) in variants.items():
        assert changed(m) and not changed(second), name
