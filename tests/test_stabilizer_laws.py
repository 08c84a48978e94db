"""The stabilizer's control laws one by one, on synthetic sensor inputs: the direction of each
response, its steady state and its time constant, so that a flipped sign or a dropped term of any
law fails here (``scripts/mutate_stabilizer.py`` flips them one at a time). The laws need no
MuJoCo; the last tests drive a real :class:`Stabilizer` of the paper biped (Pinocchio kinematics)
with constructed observations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from walkgen.geometry import rotation_z
from walkgen.validation.stabilizer import ControlLaws, Observation, StabilizerGains

DT = 0.005  #: [s] the default control period
OMEGA = 3.5  #: [1/s]
HALF = np.array([0.1, 0.05])  #: [m] half sole length, width


@pytest.fixture
def laws():
    return ControlLaws(StabilizerGains(), OMEGA, 2, HALF)


# ---------------------------------------------------------------------- DCM error
def test_the_dcm_error_adds_the_filtered_rate_over_omega(laws):
    """A CoM error growing at a constant rate v from rest: the filtered rate rises to v as a
    first-order filter of T_v (per tick by a share dt / (T_v + dt)), and xi_err = e + rate / omega;
    the first tick starts the filter at the rate it is given."""
    v = np.array([0.1, -0.05])
    alpha = DT / (laws.gains.velocity_filter + DT)
    xi, rate = laws.dcm_error(np.zeros(2), np.zeros(2), None, 0.0)  # first tick: at rest
    np.testing.assert_array_equal(xi, 0.0)
    for n in range(1, 61):
        err = v * n * DT
        xi, rate = laws.dcm_error(err, v, rate, DT)
        np.testing.assert_allclose(rate, v * (1 - (1 - alpha) ** n), rtol=1e-9)
    np.testing.assert_allclose(xi, err + v / OMEGA, rtol=1e-6)  # steady state
    xi, rate = laws.dcm_error(err, v, None, 0.0)
    np.testing.assert_allclose(xi, err + v / OMEGA, rtol=1e-12)


def test_dcm_feedback_makes_the_dcm_error_decay_at_omega_k_minus_one(laws):
    """On the LIP, xi_err' = omega (xi_err - (p_d - p_plan)): with p_d = p_plan + k xi_err the
    error decays as exp(-omega (k - 1) t); the desired ZMP is moved beyond the DCM error."""
    p_plan = np.array([0.02, -0.01])
    xi = np.array([0.01, -0.02])
    p_d = laws.dcm_feedback(p_plan, xi)
    np.testing.assert_allclose(p_d - p_plan, laws.gains.dcm * xi, rtol=1e-12)
    h, t_end = 1e-4, 0.2
    for _ in range(int(round(t_end / h))):
        xi = xi + h * OMEGA * (xi - (laws.dcm_feedback(p_plan, xi) - p_plan))
    expected = np.array([0.01, -0.02]) * math.exp(-OMEGA * (laws.gains.dcm - 1) * t_end)
    np.testing.assert_allclose(xi, expected, rtol=2e-3)


def test_the_measured_zmp_and_the_support_box(laws):
    fz = np.array([300.0, 100.0])
    rel = np.array([[0.0, 0.1], [0.2, -0.1]])
    cop = np.array([[0.01, 0.0], [-0.02, 0.01]])
    np.testing.assert_allclose(laws.measured_zmp(fz, rel, cop),
                               (300 * np.array([0.01, 0.1]) + 100 * np.array([0.18, -0.09])) / 400, rtol=1e-12)
    lo, hi = laws.support(rel)
    m = laws.gains.margin
    np.testing.assert_allclose(lo, [-0.1 + m, -0.1 - 0.05 + m])
    np.testing.assert_allclose(hi, [0.2 + 0.1 - m, 0.1 + 0.05 - m])


# ---------------------------------------------------------------------- CoM admittance
def test_the_zmp_error_filter_is_first_order_of_t_z(laws):
    step = np.array([0.02, -0.01])
    a = DT / (laws.gains.zmp_filter + DT)
    f = np.zeros(2)
    np.testing.assert_array_equal(laws.zmp_error_filter(f, step, 0.0), f)  # the first tick: nothing
    for n in range(1, 11):
        f = laws.zmp_error_filter(f, step, DT)
        np.testing.assert_allclose(f, step * (1 - (1 - a) ** n), rtol=1e-12)


def test_the_dead_band_acts_in_double_support_only(laws):
    b = laws.gains.zmp_deadband
    e = np.array([b + 0.01, -(b + 0.02)])
    np.testing.assert_array_equal(laws.deadband(e, double_support=False), e)
    np.testing.assert_allclose(laws.deadband(e, double_support=True), [0.01, -0.02], atol=1e-15)
    np.testing.assert_array_equal(laws.deadband(np.array([b / 2, -b / 2]), double_support=True), 0.0)


def test_com_admittance_moves_the_base_against_the_zmp_error_to_its_steady_state(laws):
    """A constant ZMP error e (desired ahead of measured): the base offset goes to -K_z T_c e with
    time constant T_c; with no foot on the ground it returns to zero with T_c; it stays within
    com_limit."""
    g = laws.gains
    e = np.array([0.01, -0.005])
    dx = np.zeros(2)
    n_tc = int(round(g.com_leak / DT))
    for _ in range(n_tc):
        dx = laws.com_admittance(dx, e, DT)
    steady = -g.com_admittance * g.com_leak * e
    np.testing.assert_allclose(dx, steady * (1 - (1 - DT / g.com_leak) ** n_tc), rtol=1e-9)
    assert np.all(np.sign(dx) == -np.sign(e))
    for _ in range(9 * n_tc):
        dx = laws.com_admittance(dx, e, DT)
    np.testing.assert_allclose(dx, steady * (1 - (1 - DT / g.com_leak) ** (10 * n_tc)), rtol=1e-9)
    np.testing.assert_allclose(dx, steady, rtol=1e-4)  # there after 10 T_c
    for _ in range(n_tc):
        dx = laws.com_admittance(dx, None, DT)
    np.testing.assert_allclose(dx, steady * (1 - DT / g.com_leak) ** n_tc * (1 - (1 - DT / g.com_leak) ** (10 * n_tc)),
                               rtol=1e-6)
    big = laws.com_admittance(np.zeros(2), np.array([100.0, -100.0]), DT)
    np.testing.assert_array_equal(big, [-g.com_limit, g.com_limit])


# ---------------------------------------------------------------------- foot damping
def test_the_desired_cop_follows_the_desired_zmp_within_the_sole(laws):
    m = laws.gains.margin
    np.testing.assert_allclose(laws.desired_cop(np.array([0.01, 0.0]), np.array([0.02, -0.01])), [0.03, -0.01])
    np.testing.assert_allclose(laws.desired_cop(np.zeros(2), np.array([1.0, -1.0])), [0.1 - m, -(0.05 - m)])


@pytest.mark.parametrize("dim", [1, 2])
def test_foot_damping_drives_the_cop_to_the_desired_one_with_t_cop(dim):
    """A foot on an ankle of stiffness kp: turning it by theta moves its CoP by kp theta / F_z
    (toe-down pitch: forward; a roll lifting the left edge: right). With K_f = 1 / (kp T_cop) the
    CoP goes to (cop_d - cop_0) T_f / (T_cop + T_f) from where it was, with the time constant
    T_cop T_f / (T_cop + T_f); in the air the angles decay with T_f. A planar robot (dim 1) has no
    roll."""
    g = StabilizerGains()
    laws = ControlLaws(g, OMEGA, dim, HALF)
    kp, fz = 1000.0, 400.0
    k_f = 1.0 / (kp * g.cop_time)
    cop0, cop_d = np.array([0.0, 0.0])[:dim], np.array([0.02, 0.01])[:dim]
    plant = np.array([[0.0, 1.0], [-1.0, 0.0]])[:dim] * kp / fz  # CoP shift per (roll, pitch)
    theta = np.zeros(2)
    rate = 1.0 / g.cop_time + 1.0 / g.foot_leak
    gap = []
    for _ in range(int(round(1.0 / DT))):
        cop = cop0 + plant @ theta
        gap.append(cop - cop0)
        theta = laws.foot_damping(theta, fz, cop_d, cop, k_f, DT)
    share = (1.0 / g.cop_time) / rate
    np.testing.assert_allclose(cop0 + plant @ theta, cop0 + share * (cop_d - cop0), rtol=1e-9)
    n = 4  # ticks: (1 - dt rate)^n of the gap is left
    np.testing.assert_allclose(gap[n], share * (cop_d - cop0) * (1 - (1 - DT * rate) ** n), rtol=1e-9)
    assert theta[1] > 0 and (theta[0] < 0 if dim == 2 else theta[0] == 0.0)
    air = laws.foot_damping(theta, None, None, cop, k_f, DT)
    np.testing.assert_allclose(air, theta * (1 - DT / g.foot_leak), rtol=1e-12)
    big = laws.foot_damping(np.zeros(2), fz, cop_d, cop0 - 10.0, k_f, 1.0)
    assert abs(big[1]) == g.foot_limit


# ---------------------------------------------------------------------- step adjustment
def test_the_step_goes_where_the_dcm_error_will_be_at_touchdown(laws):
    g = laws.gains
    xi = np.array([0.02, 0.01])
    np.testing.assert_allclose(laws.step_adjustment(xi, np.zeros(2), 0.0, side=0), g.step_adjustment * xi)
    np.testing.assert_allclose(laws.step_adjustment(xi, np.zeros(2), -0.1, side=0), g.step_adjustment * xi)
    later = laws.step_adjustment(xi, np.zeros(2), 0.2, side=0)  # it grows as exp(omega t) until then
    np.testing.assert_allclose(later, g.step_adjustment * xi * math.exp(OMEGA * 0.2), rtol=1e-12)
    dp = np.array([0.015, 0.005])
    # a ZMP offset dp holds the DCM error at dp: it does not grow, whatever the time left
    np.testing.assert_allclose(laws.step_adjustment(dp, dp, 0.3, side=0), g.step_adjustment * dp, rtol=1e-12)
    grown = laws.step_adjustment(xi, dp, 0.1, side=0)
    np.testing.assert_allclose(grown, g.step_adjustment * ((xi - dp) * math.exp(OMEGA * 0.1) + dp), rtol=1e-12)


def test_the_step_stays_within_its_limits_and_does_not_cross(laws):
    g = laws.gains
    far = np.array([1.0, 1.0])
    # the left foot (side 0) may go left (+y) up to step_limit, right (inward) up to step_inward
    np.testing.assert_allclose(laws.step_adjustment(far, np.zeros(2), 0.0, side=0), [g.step_limit, g.step_limit])
    np.testing.assert_allclose(laws.step_adjustment(-far, np.zeros(2), 0.0, side=0), [-g.step_limit, -g.step_inward])
    np.testing.assert_allclose(laws.step_adjustment(far, np.zeros(2), 0.0, side=1), [g.step_limit, g.step_inward])
    np.testing.assert_allclose(laws.step_adjustment(-far, np.zeros(2), 0.0, side=1), [-g.step_limit, -g.step_limit])


def test_the_swing_offset_blends_to_the_target_by_ninety_percent_of_the_swing():
    lift, target = np.array([0.01, 0.0]), np.array([0.05, -0.02])
    t0, t1 = 1.0, 1.4
    np.testing.assert_allclose(ControlLaws.swing_offset(lift, target, t0, t0, t1), lift)
    np.testing.assert_allclose(ControlLaws.swing_offset(lift, target, t0 + 0.45 * 0.4, t0, t1),
                               (lift + target) / 2, rtol=1e-12)
    np.testing.assert_allclose(ControlLaws.swing_offset(lift, target, t0 + 0.9 * 0.4, t0, t1), target, rtol=1e-12)
    np.testing.assert_allclose(ControlLaws.swing_offset(lift, target, t1 - 1e-3, t0, t1), target, rtol=1e-12)


def test_the_swing_pose_lifts_a_low_swing_sole_and_levels_it_but_never_pushes_it_down(laws):
    """Height and tilt of the swing sole in the stance sole's frame against the plan's: a sole 1 mm
    low is lifted by k_h mm, its tilt error undone times k_h; a sole higher than planned is not
    pushed down (it may be on the ground already: pressing it would load it before its time)."""
    k = laws.gains.swing_pose
    dz, turn = laws.swing_pose(0.004, 0.003, np.array([0.0, 1e-3]), np.array([2e-3, 0.0]))
    assert dz == pytest.approx(k * 1e-3, rel=1e-12)
    np.testing.assert_allclose(turn, k * np.array([-2e-3, 1e-3]), rtol=1e-12)
    dz, turn = laws.swing_pose(0.003, 0.004, np.zeros(2), np.zeros(2))
    assert dz == 0.0 and not turn.any()


# ---------------------------------------------------------------------- the laws in a real stabilizer
@pytest.fixture(scope="module")
def stabilizer_on_plan(default_plan):
    """A function making a fresh :class:`Stabilizer` of the paper biped's default walk, with its
    reference."""
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation.reference import build_reference
    from walkgen.validation.robots import replay_robot_for
    from walkgen.validation.stabilizer import Stabilizer

    table = read_plan_csv(default_plan[1])
    rr = replay_robot_for(table)
    ref = build_reference(table, rr, rr.load_model(None, timestep=0.001, armature=0.0), 1e-5)
    return lambda: Stabilizer(ref, np.full(len(rr.actuated), 1000.0)), ref


def _estimate(stab, ref, k, fz, velocity=None):
    """A state estimate of the plan's configuration at sample k (no position: the base at the
    origin), the robot at rest unless ``velocity`` (CoM, m/s) is given, the feet loaded with ``fz``
    (in contact where above zero)."""
    from walkgen.validation.estimator import Estimate

    rr = stab.rr
    q = ref.q[k].copy()
    q[:2 if rr.planar else 3] = 0.0
    zero = np.zeros(3)
    return Estimate(q=q, q_local=q, rotation=np.eye(3), base_position=zero, base_velocity=zero,
                    angular_velocity=zero, contact=np.asarray(fz) > 0, force=np.column_stack([np.zeros((2, 2)), fz]),
                    cop=np.zeros((2, 2)), soles=np.zeros((2, 3)), sole_velocity=np.zeros((2, 3)), com=zero,
                    com_velocity=zero if velocity is None else np.asarray(velocity, dtype=float), dcm=zero)


def test_the_observation_is_the_com_error_from_the_plan_and_the_loaded_feet(stabilizer_on_plan):
    """The estimate of the plan's configuration at a later sample read at an earlier time: the CoM
    error is how far the plan's CoM (from the anchor) moves in between; its rate the estimated CoM
    velocity less the plan's; a foot is in stance when the estimator has it in contact."""
    make, ref = stabilizer_on_plan
    stab = make()
    k = ref.t.size // 2
    later = k + 10
    o = stab.observe(_estimate(stab, ref, later, np.array([300.0, 0.0])), float(ref.t[k]), 0.0)
    w = stab.w[k]
    r_later = stab._relative(ref.q[later], w)[0]
    rate = -stab.r_plan_dot[k] - stab.w_dot[k] @ stab._relative(ref.q[later], w)[3][:, :1]
    np.testing.assert_allclose(o.xi_err, r_later - stab.r_plan[k] + rate / stab.omega, atol=1e-12)
    assert abs(o.xi_err[0]) > 1e-3  # the plan moves in 50 ms
    assert list(o.stance) == [True, False]
    moving = make().observe(_estimate(stab, ref, later, np.array([300.0, 0.0]), velocity=[0.1, 0.0, 0.0]),
                            float(ref.t[k]), 0.0)
    np.testing.assert_allclose(moving.xi_err - o.xi_err, 0.1 / stab.omega, rtol=1e-9)  # + c_dot / omega


def _observation(stab, ref, k, xi_err, fz, cop):
    q = _estimate(stab, ref, k, fz).q_local
    _, rel, _, _ = stab._relative(q, stab.w[k])
    return Observation(q=q, rel=rel, xi_err=np.atleast_1d(xi_err), fz=fz, cop=cop[:, :stab.dim],
                       stance=np.asarray(fz) > 0)


def _sole_from_base(stab, q):
    """Sole positions (2, 3) and pitch angles (2,) relative to the base, for configuration q."""
    import pinocchio as pin

    pin.framesForwardKinematics(stab.model, stab.data, q)
    base = stab.data.oMi[1] if not stab.rr.planar else None
    out, pitch = [], []
    for fid in stab.sole_ids:
        m = stab.data.oMf[fid]
        out.append(m.translation - (base.translation if base is not None else 0.0))
        pitch.append(pin.rpy.matrixToRpy(m.rotation)[1])
    return np.array(out), np.array(pitch)


def test_the_joint_offsets_move_the_soles_relative_to_the_base(stabilizer_on_plan):
    """The legs' joint offsets move each sole by the asked horizontal move relative to the base
    (keeping its height) and turn it by the asked pitch (first order: small moves)."""
    make, ref = stabilizer_on_plan
    stab = make()
    q = _estimate(stab, ref, 60, np.zeros(2)).q_local
    moves = np.array([[2e-4], [-1e-4]])
    turns = np.array([[0.0, 3e-4], [0.0, -2e-4]])
    dq = stab.joint_offsets(q, moves, turns)
    q2 = q.copy()
    q2[stab.rr.q_index] += dq
    (s1, p1), (s2, p2) = _sole_from_base(stab, q), _sole_from_base(stab, q2)
    np.testing.assert_allclose((s2 - s1)[:, 0], moves[:, 0], atol=2e-6)
    np.testing.assert_allclose((s2 - s1)[:, 2], 0.0, atol=2e-6)
    np.testing.assert_allclose(p2 - p1, turns[:, 1], atol=2e-6)


def test_a_zmp_error_in_single_support_moves_the_base_back_over_the_feet(stabilizer_on_plan):
    """Single support, the measured ZMP behind the desired one (the DCM error is ahead): the base
    offset goes back, so the soles move forward relative to the base (the joints' offsets say so)."""
    make, ref = stabilizer_on_plan
    stab = make()
    k = next(i for i in range(ref.t.size) if stab.w[i].min() == 0.0 and stab._swing(0, float(ref.t[i])) is None
             and stab._swing(1, float(ref.t[i])) is not None)
    t = float(ref.t[k])
    fz = np.array([stab.weight, 0.0])
    cop = np.zeros((2, 2))
    for n in range(3):
        o = _observation(stab, ref, k, 0.005, fz, cop)
        dq = stab.control(o, t + n * DT, DT if n else 0.0)
    assert stab.dx[0] < 0  # the base goes back
    q = o.q
    q2 = q.copy()
    q2[stab.rr.q_index] += dq
    moved = _sole_from_base(stab, q2)[0] - _sole_from_base(stab, q)[0]
    assert moved[0, 0] > 0  # the stance sole moves forward relative to the base
    assert stab.theta[0, 1] > 0  # its CoP is asked forward: toe down


def test_the_swing_foot_steps_towards_the_dcm_error_from_the_stance_foot(stabilizer_on_plan):
    """Through a whole swing with the DCM error ahead, the swing foot's offset goes forward (k_s of
    the predicted error, within step_limit) from the stance foot's offset; the stance foot keeps its own."""
    make, ref = stabilizer_on_plan
    stab = make()
    t0, t1 = stab.swings[1][0]
    stab.offset[0] = [0.004]  # the stance foot's offset, which the step is taken from
    k0 = int(np.searchsorted(ref.t, t0))
    k1 = int(np.searchsorted(ref.t, t1))
    for k in range(k0, k1):
        o = _observation(stab, ref, k, 0.003, np.array([stab.weight, 0.0]), np.zeros((2, 2)))
        stab.control(o, float(ref.t[k]), ref.dt if k > k0 else 0.0)
    assert stab.offset[0, 0] == 0.004
    dp_max = stab.gains.dcm * 0.003
    step = stab.offset[1, 0] - stab.offset[0, 0]
    assert 0.5 * stab.gains.step_adjustment * 0.003 < step < stab.gains.step_adjustment * (0.003 + dp_max)


def test_a_swing_sole_below_its_planned_height_over_the_stance_sole_is_lifted(stabilizer_on_plan):
    """Mid-swing of the right foot, the estimate puts it 1 mm lower over the stance sole than the plan
    (what a turn about the stance ankle does to a foot held relative to the base): the joint offsets
    lift it by k_h mm relative to the base, and leave the stance sole's height alone; 1 mm higher
    than planned, nothing changes."""
    make, ref = stabilizer_on_plan
    t0, t1 = make().swings[1][0]
    k = int(np.searchsorted(ref.t, 0.5 * (t0 + t1)))
    t = float(ref.t[k])
    fz = np.array([make().weight, 0.0])

    def offsets(dz):
        stab = make()
        o = _observation(stab, ref, k, 0.0, fz, np.zeros((2, 2)))
        pose = stab._at(stab.sole_pose_plan, t).copy()
        pose[1, 0] += dz
        o.sole_pose = pose
        dq = stab.control(o, t, 0.0)
        q2 = o.q.copy()
        q2[stab.rr.q_index] += dq
        return _sole_from_base(stab, q2)[0], stab

    (planned, stab), (low, _), (high, _) = offsets(0.0), offsets(-1e-3), offsets(1e-3)
    np.testing.assert_allclose(low[1, 2] - planned[1, 2], stab.gains.swing_pose * 1e-3, atol=2e-5)
    np.testing.assert_allclose(low[0], planned[0], atol=1e-9)  # the stance sole: not moved
    np.testing.assert_allclose(high, planned, atol=1e-9)


def test_single_support_is_told_by_a_threshold_not_by_round_off():
    """One foot in contact and the plan's share of the other's vertical force 0 to round-off (an
    interpolated or spliced plan): single support; a share that carries weight: double support."""
    from walkgen.validation.stabilizer import SWING_SHARE, in_double_support

    one = np.array([True, False])
    assert not in_double_support(one, np.array([1.0, 0.0]))
    assert not in_double_support(one, np.array([1.0 - 1e-9, 1e-9]))
    assert in_double_support(one, np.array([1.0 - 10 * SWING_SHARE, 10 * SWING_SHARE]))
    assert in_double_support(np.array([True, True]), np.array([1.0, 0.0]))


# ---------------------------------------------------------------------- turned feet: each in its own axes
def test_a_turned_sole_clips_its_desired_cop_and_the_support_box_in_its_own_axes(laws):
    """The desired CoP is clipped to the sole in the sole's own axes: a sole turned by 90 degrees
    (its x along world +y) is half its length long along world y and half its width wide along
    world x; a desired ZMP offset along world x is across it. The support box of a turned sole spans
    its turned extent."""
    m = laws.gains.margin
    inner = HALF - m
    big = np.array([1.0, 0.0])  # world +x: across a sole facing +y, to its right (its -y)
    np.testing.assert_allclose(laws.desired_cop(np.zeros(2), big, 0.0), [inner[0], 0.0], atol=1e-15)
    np.testing.assert_allclose(laws.desired_cop(np.zeros(2), big, math.pi / 2), [0.0, -inner[1]], atol=1e-15)
    np.testing.assert_allclose(laws.desired_cop(np.zeros(2), big, math.pi), [-inner[0], 0.0], atol=1e-15)
    # a small offset is only turned: 2 cm along world y is 2 cm forward on a sole facing +y
    np.testing.assert_allclose(laws.desired_cop(np.array([0.01, 0.0]), np.array([0.0, 0.02]), math.pi / 2),
                               [0.03, 0.0], atol=1e-15)
    rel = np.array([[0.0, 0.1], [0.2, -0.1]])
    lo, hi = laws.support(rel, np.array([math.pi / 2, 0.0]))  # the left sole turned, the right not
    np.testing.assert_allclose(lo, [min(0.0 - inner[1], 0.2 - inner[0]), -0.1 - inner[1]], atol=1e-15)
    np.testing.assert_allclose(hi, [max(0.0 + inner[1], 0.2 + inner[0]), 0.1 + inner[0]], atol=1e-15)


@pytest.mark.parametrize("yaw", [math.pi / 2, math.pi])
def test_a_turned_sole_steps_within_its_own_limits(laws, yaw):
    """The step adjustment's limits act along and across the stance sole: turned by 90 or 180
    degrees, the step is the unturned step turned with it (the inward limit is across the sole,
    not along world y)."""
    axes = rotation_z(yaw)[:2, :2]
    for xi in (np.array([0.02, -1.0]), np.array([-1.0, 1.0]), np.array([0.01, 0.004])):
        for side in (0, 1):
            np.testing.assert_allclose(laws.step_adjustment(axes @ xi, np.zeros(2), 0.1, side, yaw),
                                       axes @ laws.step_adjustment(xi, np.zeros(2), 0.1, side), atol=1e-15)


@pytest.fixture(scope="module")
def g1_on_plan(g1_plan):
    """The G1's default walk's reference (a 3D robot: its soles have a heading)."""
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation.reference import build_reference
    from walkgen.validation.robots import replay_robot_for

    table = read_plan_csv(g1_plan[1])
    rr = replay_robot_for(table)
    return build_reference(table, rr, rr.load_model(None, timestep=0.001, armature=0.0), 1e-5)


def _turned(ref, yaw):
    """The same reference walked in a world turned by ``yaw`` about +z (the base's position and
    attitude, the soles, the ZMP and the forces' points turned; the vertical forces unchanged)."""
    import dataclasses

    from scipy.spatial.transform import Rotation

    turn = Rotation.from_euler("z", yaw)
    R = turn.as_matrix()
    q = ref.q.copy()
    q[:, :3] = q[:, :3] @ R.T
    q[:, 3:7] = (turn * Rotation.from_quat(q[:, 3:7])).as_quat()  # Pinocchio's (x, y, z, w)
    point = np.where(np.isfinite(ref.grf_point), ref.grf_point @ R.T, np.nan)
    return dataclasses.replace(ref, q=q, sole=ref.sole @ R.T, zmp=ref.zmp @ R[:2, :2].T, grf=ref.grf @ R.T,
                               grf_point=point)


@pytest.mark.parametrize("yaw", [math.pi / 2, math.pi])
def test_a_turned_walk_gets_the_same_joint_offsets_and_foot_angles_as_the_unturned_one(g1_on_plan, yaw):
    """The G1 in single support with its right foot swinging, a DCM error of 2 cm forward (its
    desired CoP goes past its sole's half width, within its half length), its stance CoP 1 cm
    behind the planned one along the sole's own x, the swing sole rolled 0.01 rad off its
    planned tilt, the planned CoP off the sole's centre: the same walk in a world turned by 90
    or 180 degrees (plan and estimate both) gets the same joint offsets, and the same foot
    angles about each sole's own axes (a CoP error along the sole's own x gives the same
    toe-down pitch however the foot is turned). With each foot's CoP in world axes and the sole's
    clip taken as if world axes were the sole's (the code before), the turned walk's clip binds
    across the sole instead of along it, its foot angles are in world axes (at 90 degrees a
    pitch becomes a roll; at 180 degrees it changes sign) and the swing tilt is turned by the
    heading."""
    import dataclasses

    from walkgen.validation.stabilizer import Stabilizer

    ref = g1_on_plan
    kp = np.full(len(ref.robot.actuated), 1000.0)
    # a planned CoP off each sole's centre (1 cm forward, 4 mm to the left of it), as a plan may have
    ref = dataclasses.replace(ref, grf_point=np.where(np.isfinite(ref.grf_point), ref.sole + [0.01, 0.004, 0.0],
                                                      np.nan))
    refs = [ref, _turned(ref, yaw)]
    k = next(i for i in range(ref.t.size) if ref.contact[i, 0] and not ref.contact[i, 1] and float(ref.t[i]) > 2.0)
    t = float(ref.t[k])
    outputs = []
    for walk, R in zip(refs, (np.eye(2), rotation_z(yaw)[:2, :2])):
        stab = Stabilizer(walk, kp)
        assert stab._swing(1, t) is not None
        q = walk.q[k].copy()
        q[:3] = 0.0  # the estimate's base at the origin, its attitude turned with the walk
        _, rel, _, _ = stab._relative(q, stab.w[k])
        soles_yaw = stab._sole_yaw()
        cop = np.zeros((2, 2))  # world axes, as the estimator gives it
        planned = walk.grf_point[k, 0, :2] - walk.sole[k, 0, :2]  # the plan's CoP, world axes
        cop[0] = planned + rotation_z(soles_yaw[0])[:2, :2] @ [-0.01, 0.0]  # 1 cm behind it, own x
        pose = stab._at(stab.sole_pose_plan, t).copy()
        pose[1, 1] += 0.01  # the swing sole rolled off its plan
        for n in range(3):
            o = Observation(q=q, rel=rel, xi_err=R @ [0.02, 0.0], fz=np.array([stab.weight, 0.0]), cop=cop,
                            stance=np.array([True, False]), sole_pose=pose, yaw=soles_yaw)
            dq = stab.control(o, t + n * DT, DT if n else 0.0)
        outputs.append((dq, stab.theta.copy(), stab.offset.copy()))
    axes = rotation_z(yaw)[:2, :2]
    (dq0, theta0, off0), (dq1, theta1, off1) = outputs
    assert theta0[0, 1] > 1e-3  # toe down: the CoP is asked forward
    np.testing.assert_allclose(theta1, theta0, atol=1e-9)
    np.testing.assert_allclose(off1, off0 @ axes.T, atol=1e-9)
    np.testing.assert_allclose(dq1, dq0, atol=1e-7 * np.max(np.abs(dq0)))


def test_every_mutation_of_the_script_names_text_the_stabilizer_has():
    """``scripts/mutate_stabilizer.py`` flips each law by replacing its text: each text must occur
    exactly once in the stabilizer, or the script stops (a law rewritten would go unmutated)."""
    import runpy
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    mutations = runpy.run_path(str(root / "scripts" / "mutate_stabilizer.py"), run_name="mutations")["MUTATIONS"]
    source = (root / "validate" / "stabilizer.py").read_text()
    assert len(mutations) >= 50
    assert [name for name, text, _ in mutations if source.count(text) != 1] == []
