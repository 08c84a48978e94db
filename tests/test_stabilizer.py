"""The walking stabilizer (what it measures, that nominal walks stay walked and followed, that it
saves a push the open loop does not survive), the command delay and the unseen dip. Real MuJoCo
replays of the paper biped and Talos."""

from __future__ import annotations

import numpy as np
import pytest

from walkgen.errors import ConfigError
from walkgen.validation.perturbations import Perturbation


@pytest.fixture(scope="module")
def short_table(short_plan):
    """The paper biped's 2-step walk of 0.25 m steps, half a second of standing at each end, read
    back from its files."""
    from walkgen.planner.plan import read_plan_csv

    return read_plan_csv(short_plan[1])


@pytest.fixture(scope="module")
def short_open_loop(short_table):
    """The open-loop replay of the short walk, unperturbed."""
    return _validate(short_table)


def _validate(table, stabilizer=None, perturbations=(), seed=0):
    """The replay, settling 0.3 s after the plan (the walk is what these tests look at)."""
    from walkgen.validation import ReplayOptions, validate_plan_table

    return validate_plan_table(table, ReplayOptions(stabilizer=stabilizer, settle=0.3), perturbations=perturbations,
                               seed=seed)


# ---------------------------------------------------------------------- what it measures
@pytest.mark.parametrize("robot", ["paper", "talos"])
def test_the_estimate_gives_the_com_relative_to_the_feet_without_the_base_position(short_table, talos_plan, robot):
    """From the attitude and the encoders alone (the estimator's configuration with the base at the
    origin), the CoM and the soles relative to the anchor are the true ones, wherever the base
    really is: checked on the plan's configurations with the base moved by up to a metre, against
    Pinocchio on the full configuration."""
    import pinocchio as pin

    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation.estimator import StateEstimator
    from walkgen.validation.reference import build_reference
    from walkgen.validation.robots import replay_robot_for
    from walkgen.validation.stabilizer import Stabilizer

    table = short_table if robot == "paper" else read_plan_csv(talos_plan[1])
    rr = replay_robot_for(table)
    ref = build_reference(table, rr, rr.load_model(None, timestep=0.001, armature=0.0), 1e-5)
    stab = Stabilizer(ref, np.full(len(rr.actuated), 1000.0))
    est = StateEstimator(ref, stab.omega, 0.005)
    data = rr.model.createData()
    rng = np.random.default_rng(0)
    for k in range(0, ref.t.size, 97):
        q = ref.q[k].copy()
        q[:2 if rr.planar else 3] += rng.uniform(-1.0, 1.0, 2 if rr.planar else 3)  # where the base really is
        est.R = est._rotation_of(q)  # the attitude, as if estimated exactly
        w = rng.dirichlet([1.0, 1.0])
        r, rel, _, _ = stab._relative(est._configuration(np.zeros(3), q[rr.q_index]), w)
        c = pin.centerOfMass(rr.model, data, q)
        pin.updateFramePlacements(rr.model, data)
        soles = np.array([data.oMf[stab.sole_ids[j]].translation for j in range(2)])
        a = w @ soles
        np.testing.assert_allclose(r, (c - a)[:stab.dim], atol=1e-12)
        np.testing.assert_allclose(rel, (soles - a)[:, :stab.dim], atol=1e-12)


def test_bad_stabilizer_gains_are_named():
    from walkgen.validation import ReplayOptions
    from walkgen.validation.stabilizer import StabilizerGains

    with pytest.raises(ConfigError, match="unknown stabilizer gain 'gain'"):
        ReplayOptions(stabilizer={"gain": 1.0})
    with pytest.raises(ConfigError, match="'dcm' must be at least 1"):
        StabilizerGains(dcm=0.5)
    with pytest.raises(ConfigError, match="'cop_time' must be positive"):
        StabilizerGains(cop_time=0.0)


# ---------------------------------------------------------------------- nominal walks
def test_the_stabilizer_keeps_a_nominal_walk_walked_and_followed(short_stabilized, short_open_loop):
    """The 0.25 m-step walk: walked, followed, and the CoP no further from the plan's ZMP than open
    loop by more than 1 mm RMS (the paper's default walk and Talos': ``test_validate.py``; every
    footstep example: ``scripts/examples_table.py``)."""
    closed = short_stabilized  # _validate(short_table, stabilizer=True)
    assert closed.walked and closed.followed_plan, closed.tracking_issue
    assert closed.metrics["cop_rms_error_m"] < short_open_loop.metrics["cop_rms_error_m"] + 1e-3
    assert closed.options["stabilizer"]["dcm"] >= 1.0  # recorded with the result


# ---------------------------------------------------------------------- delay, dip
def test_a_command_delay_delays_the_motion(short_table, short_open_loop):
    """The walk starts from rest, so a 20 ms delay of the commands shifts the whole replay by 20 ms."""
    delayed = _validate(short_table, perturbations=[Perturbation.make("delay", time=0.02)])
    nominal = short_open_loop
    shift = int(round(0.02 / short_table.dt))
    n = nominal.sim.walk_samples - shift
    x, xd = nominal.sim.q[:n, 0], delayed.sim.q[shift:shift + n, 0]
    assert np.max(np.abs(xd - x)) < 2e-4  # the same motion, 20 ms later
    assert np.max(np.abs(delayed.sim.q[:n, 0] - x)) > 5e-3  # and not the same at the same time


def test_a_dip_under_a_footstep_is_where_the_foot_lands(short_table):
    from walkgen.validation.robots import SIDE_ORDER

    step = next(f for f in short_table.meta["footsteps"] if f["step"] == 1)
    side = SIDE_ORDER.index(step["foot"])
    result = _validate(short_table, perturbations=[Perturbation.make("dip", depth=0.01, step=1)])
    k = int(np.searchsorted(result.sim.t, step["touch_down_s"] + 0.3))  # it lands late, 1 cm lower
    assert result.sim.foot_contact[k, side]
    assert -0.012 < result.sim.sole[k, side, 2] < -0.008  # in the dip, 1 cm below the floor
    before = int(np.searchsorted(result.sim.t, step["lift_off_s"]))
    assert np.all(result.sim.foot_contact[before]) and np.all(np.abs(result.sim.sole[before, :, 2]) < 1e-3)
    with pytest.raises(ConfigError, match="one dip per replay"):
        _validate(short_table, perturbations=[Perturbation.make("dip", depth=0.01, step=1),
                                              Perturbation.make("dip", depth=0.01, step=2)])


def test_sensor_noise_is_drawn_from_the_seed(short_table, short_open_loop):
    """The same seed, the same noisy replay; another seed, another; an open loop reads no sensor."""
    noise = [Perturbation.make("sensor_noise", scale=3.0)]
    a = _validate(short_table, stabilizer=True, perturbations=noise)
    b = _validate(short_table, stabilizer=True, perturbations=noise)
    c = _validate(short_table, stabilizer=True, perturbations=noise, seed=1)
    np.testing.assert_array_equal(a.sim.q, b.sim.q)
    timing = ("total_time_s", "wall_time_s", "real_time_factor_x")
    assert {k: v for k, v in a.metrics.items() if k not in timing} == \
        {k: v for k, v in b.metrics.items() if k not in timing}  # the estimator's errors too
    assert np.max(np.abs(c.sim.q - a.sim.q)) > 1e-6  # the noise is drawn from the seed, and acts
    assert a.walked and c.walked  # three times the robot's own noise does not make it fall
    open_loop = _validate(short_table, perturbations=noise)
    np.testing.assert_array_equal(open_loop.sim.q, short_open_loop.sim.q)
