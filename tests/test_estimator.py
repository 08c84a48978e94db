"""Sensor models (the robot file's [sensors]), the simulated sensors and the state estimator:
their readings at rest, the attitude filter's and the contact detector's laws on synthetic
readings, and the estimate against MuJoCo's true state in real replays at the robot's default noise."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from walkgen.errors import RobotFileError
from walkgen.validation.perturbations import Perturbation


@pytest.fixture(scope="module")
def short_table(short_plan):
    """The paper biped's 2-step walk of 0.25 m steps, half a second of standing at each end."""
    from walkgen.planner.plan import read_plan_csv

    return read_plan_csv(short_plan[1])


@pytest.fixture(scope="module")
def short_ref(short_table):
    from walkgen.validation.reference import build_reference
    from walkgen.validation.robots import replay_robot_for

    rr = replay_robot_for(short_table)
    return build_reference(short_table, rr, rr.load_model(None, timestep=0.001, armature=0.0), 1e-5)


def _validate(table, noise=0.0, seed=0):
    from walkgen.validation import ReplayOptions, validate_plan_table

    return validate_plan_table(table, ReplayOptions(stabilizer=True, settle=0.3), seed=seed,
                               perturbations=[Perturbation.make("sensor_noise", scale=noise)] if noise else ())


# ---------------------------------------------------------------------- sensor models
def test_sensor_tables_keep_the_defaults_and_name_every_bad_key(tmp_path):
    from walkgen.models.registry import load_robot
    from walkgen.models.sensors import GENERIC_SENSORS, read_sensor_table

    assert read_sensor_table({}, "f.toml") == GENERIC_SENSORS
    s = read_sensor_table({"source": "x", "imu": {"gyro_bias": 1e-4}}, "f.toml")
    assert s.imu.gyro_bias == 1e-4 and s.imu.accel_bias == GENERIC_SENSORS.imu.accel_bias  # the rest kept
    assert s.encoders == GENERIC_SENSORS.encoders
    for table, message in [({"imu": {"gyro_nois": 1.0}}, "unknown key 'sensors.imu.gyro_nois'"),
                           ({"lidar": {}}, "unknown key 'sensors.lidar'"),
                           ({"feet": {"force_noise": -1.0}}, "'sensors.feet.force_noise' must not be negative"),
                           ({"encoders": {"rate": 0}}, "'sensors.encoders.rate' must be positive"),
                           ({"imu": {"latency": 0.5}}, "'sensors.imu.latency' must be between 0 and 0.1 s"),
                           ({"imu": {"rate": "fast"}}, "'sensors.imu.rate' must be a number"),
                           ({"imu": 3}, r"\[sensors.imu\] must be a table")]:
        with pytest.raises(RobotFileError, match=message):
            read_sensor_table(table, "f.toml")
    # through a robot file: the key in TOP_KEYS, its errors name the file
    g1 = open(load_robot("g1").file).read()
    bad = tmp_path / "g1_bad.toml"
    bad.write_text(g1.replace("[sensors.feet]", "[sensors.feet]\nforce_nose = 1.0"))
    with pytest.raises(RobotFileError, match=r"g1_bad.toml.*unknown key 'sensors.feet.force_nose'"):
        load_robot(str(bad))
    assert load_robot("talos").sensors.source.startswith("Talos")
    assert load_robot("paper_biped").sensors == GENERIC_SENSORS


def test_scaled_sensors_multiply_every_noise_and_keep_the_timing():
    from walkgen.models.registry import load_robot

    s = load_robot("talos").sensors
    zero, triple = s.scaled(0.0), s.scaled(3.0)
    assert zero.encoders.resolution == 0 and zero.imu.gyro_noise_density == 0 and zero.feet.force_bias == 0
    assert triple.imu.accel_bias == pytest.approx(3 * s.imu.accel_bias)
    assert triple.feet.torque_noise == pytest.approx(3 * s.feet.torque_noise)
    assert (zero.imu.rate, zero.imu.latency, triple.feet.latency) == (s.imu.rate, s.imu.latency, s.feet.latency)


# ---------------------------------------------------------------------- the simulated sensors
@pytest.mark.parametrize("robot", ["paper_biped", "talos"])
def test_the_sensors_at_rest_read_gravity_and_quantized_angles(robot):
    """Standing still: the accelerometer reads +g along the world's vertical in base axes (Talos's
    base body has an inertial frame turned from its own: the IMU is on the body frame), the gyro
    nothing, the encoders multiples of their resolution, the feet the weight."""
    import mujoco
    import pinocchio as pin

    from walkgen.validation.robots import replay_robot
    from walkgen.validation.sensors import SimulatedSensors

    rr = replay_robot(robot)
    m = rr.load_model(None, timestep=0.001, armature=0.05)
    d = mujoco.MjData(m)
    q0 = rr.robot.q_neutral
    d.qpos[:], d.qvel[:] = rr.to_mujoco(q0, np.zeros(rr.model.nv))
    mujoco.mj_forward(m, d)
    d.qacc[:] = 0.0  # at rest: held still (the accelerometer reads the accelerations of qacc)
    models = rr.robot.sensors
    exact = SimulatedSensors(m, rr, models.scaled(0.0), 5, 10, np.random.default_rng(0))
    weight = np.array([0.0, 0.0, 1.0])
    fz, mom = np.array([1.0, 1.0]) * 0.5 * rr.robot.total_mass * 9.81, np.zeros((2, 4))
    exact.start(d, q0[rr.q_index], fz, mom)
    r = exact.read(0)
    R = pin.Quaternion(q0[6], q0[3], q0[4], q0[5]).toRotationMatrix() if not rr.planar else \
        pin.rpy.rpyToMatrix(0.0, float(q0[2]), 0.0)
    np.testing.assert_allclose(r.accel, R.T @ (9.81 * weight), atol=1e-9)  # the specific force: g, up
    np.testing.assert_allclose(r.gyro, 0.0, atol=1e-9)
    np.testing.assert_allclose(r.force[:, 2], fz, rtol=1e-5)  # sole axes: the soles stand within 1e-3 rad of level
    # turning: the gyroscope reads the base's angular velocity in its own axes (the free joint's
    # qvel is in the body frame; the planar root's pitch rate is about y)
    v = np.zeros(rr.model.nv)
    v[2 if rr.planar else slice(3, 6)] = 0.3 if rr.planar else [0.1, -0.2, 0.3]
    d.qvel[:] = rr.to_mujoco(q0, v)[1]
    mujoco.mj_forward(m, d)
    turning = SimulatedSensors(m, rr, models.scaled(0.0), 5, 10, np.random.default_rng(0))
    turning.start(d, q0[rr.q_index], fz, mom)
    np.testing.assert_allclose(turning.read(0).gyro, [0.0, 0.3, 0.0] if rr.planar else [0.1, -0.2, 0.3], atol=1e-12)
    noisy = SimulatedSensors(m, rr, models, 5, 10, np.random.default_rng(0))
    noisy.start(d, q0[rr.q_index], fz, mom)
    counts = noisy.read(0).joints / models.encoders.resolution
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)  # whole counts
    assert np.max(np.abs(noisy.read(0).joints - q0[rr.q_index])) <= models.encoders.resolution / 2 + 1e-12



@pytest.mark.parametrize("rate", [500.0, 1000.0, 250.0])
def test_a_foot_sensor_sample_is_the_meters_mean_over_its_period(rate):
    """Perfect foot sensors at 1, 2 and 4 simulation steps a sample, on meter records that differ at
    every step: each sample (the start's given, then one per period, the first ones over the steps
    there are) is the mean of the records over its period, read by ticks of 5 steps."""
    from dataclasses import replace

    import mujoco

    from walkgen.validation.robots import replay_robot
    from walkgen.validation.sensors import SimulatedSensors

    rr = replay_robot("paper_biped")
    m = rr.load_model(None, timestep=0.001, armature=0.0)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    s = rr.robot.sensors.scaled(0.0)
    models = replace(s, feet=replace(s.feet, rate=rate, latency=0.002))
    n_steps = 23
    rng = np.random.default_rng(4)
    plates = SimpleNamespace(fz=rng.uniform(100.0, 300.0, (n_steps, 2)), moment=rng.uniform(-5.0, 5.0, (n_steps, 2, 4)))
    sensors = SimulatedSensors(m, rr, models, 5, n_steps, rng, plates)
    fz0, mom0 = np.array([200.0, 200.0]), np.zeros((2, 4))
    sensors.start(d, rr.robot.q_neutral[rr.q_index], fz0, mom0)
    for step in range(n_steps):
        if step % 5 == 0:
            sensors.read(step)
        sensors.sample(step, d)
    sensors.read(n_steps)
    period = sensors.ft.period
    assert period == round(1.0 / (rate * 0.001))
    np.testing.assert_array_equal(sensors.fz[0], fz0)
    for row, step in enumerate(sensors.ft.steps[1:sensors.ft.taken], start=1):
        lo = max(step + 1 - period, 0)
        np.testing.assert_array_equal(sensors.fz[row], plates.fz[lo:step + 1].mean(axis=0))
        np.testing.assert_array_equal(sensors.mom[row], plates.moment[lo:step + 1].mean(axis=0))
    assert sensors.ft.taken == 1 + len(range(0, n_steps, period))

def test_the_noise_is_one_draw_per_sample_in_the_order_they_are_taken():
    """Sensors at different rates and latencies (encoders and feet 500 Hz, 2 ms; IMU 1 kHz, 1 ms)
    on a still state, read at 200 Hz: every reading is its samples' value plus the mean of their
    noise, the noise being the generator's draws one sample at a time, per step the encoders', the
    IMU's (gyro, accelerometer), the feet's (forces, moments), after the biases'. A draw given to
    the wrong sample or the wrong step fails it."""
    from dataclasses import replace

    import mujoco

    from walkgen.validation.robots import replay_robot
    from walkgen.validation.sensors import SimulatedSensors

    rr = replay_robot("talos")
    m = rr.load_model(None, timestep=0.001, armature=0.05)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = rr.to_mujoco(rr.robot.q_neutral, np.zeros(rr.model.nv))
    mujoco.mj_forward(m, d)
    s = rr.robot.sensors
    models = replace(s, encoders=replace(s.encoders, noise=1e-3, resolution=0.0, rate=500.0, latency=0.002),
                     imu=replace(s.imu, rate=1000.0, latency=0.001), feet=replace(s.feet, rate=500.0, latency=0.002))
    n_steps, tick = 40, 5
    q = rr.robot.q_neutral[rr.q_index]
    fz, mom = np.array([400.0, 300.0]), np.tile([10.0, -5.0, 2.0, 1.0], (2, 1))
    plates = SimpleNamespace(fz=np.tile(fz, (n_steps, 1)), moment=np.tile(mom, (n_steps, 1, 1)))  # as ForcePlates
    sensors = SimulatedSensors(m, rr, models, tick, n_steps, np.random.default_rng(11), plates)
    sensors.start(d, q, fz, mom)
    readings = {}
    for step in range(n_steps):
        sensors.sample_encoders(step, q)
        if step % tick == 0:
            readings[step] = sensors.read(step)
        sensors.sample(step, d)
    # the same draws, one sample at a time
    rng = np.random.default_rng(11)
    gyro_bias, accel_bias = rng.normal(0.0, 1.0, 3), rng.normal(0.0, 1.0, 3)
    force_bias, moment_bias = rng.normal(0.0, 1.0, (2, 3)), rng.normal(0.0, 1.0, (2, 2))
    draws = {"enc": {}, "imu": {}, "ft": {}}
    for step in range(-1, n_steps):
        if step < 0 or sensors.enc.needed[step]:
            draws["enc"][step] = rng.normal(0.0, 1.0, q.size)
        draws["imu"][step] = rng.normal(0.0, 1.0, 6)  # every step
        if step < 0 or step % 2 == 0:
            draws["ft"][step] = rng.normal(0.0, 1.0, 10)
    assert sensors.enc.needed.sum() == 8  # the steps some tick reads: 2 ms before each tick, on the even steps
    v6, a6 = np.zeros(6), np.zeros(6)  # the IMU's reading of the state, noise aside
    mujoco.mj_rnePostConstraint(m, d)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, int(m.jnt_bodyid[0]), v6, 1)
    mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_XBODY, int(m.jnt_bodyid[0]), a6, 1)
    gyro0, accel0 = v6[:3], a6[3:]
    read_to = {"imu": -np.inf, "ft": -np.inf}

    def window(kind: str, step: int, delay: int) -> list:
        """The samples a tick averages: those since the last tick, else the latest."""
        new = [k for k in draws[kind] if read_to[kind] < k <= step - delay]
        read_to[kind] = max(read_to[kind], step - delay)
        return new or [max(k for k in draws[kind] if k <= max(step - delay, -1))]

    for step, r in readings.items():
        imu, ft = window("imu", step, 1), window("ft", step, 2)
        enc = max(k for k in draws["enc"] if k <= step - 2) if step >= 2 else -1
        np.testing.assert_allclose(r.joints, q + draws["enc"][enc] * 1e-3, rtol=0, atol=1e-15)
        assert r.joints_time == pytest.approx(enc * 0.001)
        gyro = gyro0 + gyro_bias * models.imu.gyro_bias + np.mean([draws["imu"][k][:3] for k in imu], axis=0) * \
            models.imu.gyro_noise_density * math.sqrt(1000.0)
        np.testing.assert_allclose(r.gyro, gyro, rtol=0, atol=1e-15)
        accel = accel0 + accel_bias * models.imu.accel_bias + np.mean([draws["imu"][k][3:] for k in imu], axis=0) * \
            models.imu.accel_noise_density * math.sqrt(1000.0)
        np.testing.assert_allclose(r.accel, accel, rtol=0, atol=1e-14)
        noise = np.mean([draws["ft"][k][:6].reshape(2, 3) for k in ft], axis=0) * models.feet.force_noise
        torque = np.mean([draws["ft"][k][6:].reshape(2, 2) for k in ft], axis=0) * models.feet.torque_noise
        R = d.site_xmat[[m.site(rr.sole_sites[side]).id for side in ("left", "right")]].reshape(2, 3, 3)
        force = np.einsum("jab,ja->jb", R, np.column_stack([mom[:, 2:], fz]))
        np.testing.assert_allclose(r.force - force, force_bias * models.feet.force_bias + noise, rtol=0, atol=1e-9)
        p = d.site_xpos[[m.site(rr.sole_sites[side]).id for side in ("left", "right")]]
        cop = (mom[:, :2] + p[:, 2:] * mom[:, 2:]) / fz[:, None] - p[:, :2]  # world axes, from the sole centre
        moment = fz[:, None] * np.einsum("jab,ja->jb", R[:, :2, :2], cop)
        np.testing.assert_allclose(r.moment - moment, moment_bias * models.feet.torque_bias + torque, rtol=0, atol=1e-9)
    assert len(readings) == 8


# ---------------------------------------------------------------------- the estimator's laws
def _still(ref, tilt=0.0, force_share=(0.5, 0.5)):
    """A reading of the robot standing still in its first planned posture (a planar robot turned by
    ``tilt`` rad in pitch), the weight on the feet in ``force_share``."""
    from walkgen.validation.sensors import SensorReading

    rr = ref.robot
    pitch = float(ref.q[0, 2]) + tilt
    g = 9.81 * np.array([-math.sin(pitch), 0.0, math.cos(pitch)])  # R^T e_z g for a pitch about y
    weight = rr.robot.total_mass * 9.81
    force = np.zeros((2, 3))
    force[:, 2] = np.asarray(force_share) * weight
    return SensorReading(joints=ref.q[0, rr.q_index].copy(), gyro=np.zeros(3), accel=g, force=force,
                         moment=np.zeros((2, 2)))


def test_the_accelerometer_pulls_the_tilt_back_with_its_time_constant(short_ref):
    """Standing still with the estimate started 0.05 rad off in pitch: the error decays as
    exp(-t / T_att) (flip the correction's sign and it grows)."""
    from walkgen.validation.estimator import EstimatorSettings, StateEstimator

    settings = EstimatorSettings(attitude_time=0.5)
    est = StateEstimator(short_ref, 3.0, 0.005, settings)
    est.R = est._rotation_of(short_ref.q[0]) @ est._rotation_of(np.array([0.0, 0.0, 0.05]))
    reading = _still(short_ref)
    errors = []
    for k in range(201):
        e = est.update(reading, 0.005 * k)
        errors.append(abs(math.atan2(e.rotation[0, 2], e.rotation[0, 0]) - short_ref.q[0, 2]))
    assert errors[100] == pytest.approx(0.05 * math.exp(-1.0), rel=0.05)  # t = 0.5 s = T_att
    assert errors[200] < errors[100] < errors[0]


def test_contact_has_hysteresis(short_ref):
    """A foot touches down above contact_on of the weight and lifts off below contact_off."""
    from walkgen.validation.estimator import EstimatorSettings, StateEstimator

    s = EstimatorSettings()
    est = StateEstimator(short_ref, 3.0, 0.005, s)
    seen = []
    for k, share in enumerate([0.0, 0.08, 0.12, 0.08, 0.04, 0.08]):  # the right foot's; the left carries the rest
        seen.append(bool(est.update(_still(short_ref, force_share=(1.0 - share, share)), 0.005 * k).contact[1]))
    assert seen == [False, False, True, True, False, False]


# ---------------------------------------------------------------------- against MuJoCo's state
def test_the_estimate_follows_the_true_state_at_the_default_noise(short_table, short_stabilized):
    """The stabilized short walk with the paper biped's default sensors: the estimate's errors
    against MuJoCo's state, as validation.json reports them, stay within bounds close to what it
    achieves; the walk is walked and followed, its CoP within 1.5 x of the noiseless sensors'."""
    exact, noisy = short_stabilized, _validate(short_table, noise=1.0)  # exact: _validate(short_table)
    assert noisy.walked and noisy.followed_plan, noisy.tracking_issue
    assert noisy.metrics["cop_rms_error_m"] < 1.5 * exact.metrics["cop_rms_error_m"]
    m = noisy.metrics
    bounds = {"estimator_tilt_rms_error_rad": 4.5e-4, "estimator_tilt_max_error_rad": 1.6e-3,
              "estimator_base_velocity_rms_error_m_s": 6e-3, "estimator_com_velocity_rms_error_m_s": 4.5e-3,
              "estimator_com_rms_error_m": 4e-4, "estimator_dcm_rms_error_m": 8e-4,
              "estimator_dcm_max_error_m": 3e-3, "estimator_contact_mismatch_x": 0.025}
    for key, bound in bounds.items():
        assert 0 < m[key] < bound, (key, m[key])
    assert exact.metrics["estimator_tilt_rms_error_rad"] < m["estimator_tilt_rms_error_rad"]  # the noise shows


def test_the_estimate_follows_talos_at_its_default_noise(talos_plan):
    """Talos's default walk with its own sensors (19-bit encoders, industrial MEMS IMU, ankle F/T):
    walked and followed with the stabilizer; the estimate's errors within bounds close to what it
    achieves."""
    from walkgen.planner.plan import read_plan_csv

    r = _validate(read_plan_csv(talos_plan[1]), noise=1.0)
    assert r.walked and r.followed_plan, r.tracking_issue
    m = r.metrics
    bounds = {"estimator_tilt_rms_error_rad": 6.5e-4, "estimator_attitude_rms_error_rad": 6.5e-4,
              "estimator_base_velocity_rms_error_m_s": 2.6e-3, "estimator_com_rms_error_m": 1.3e-3,
              "estimator_dcm_rms_error_m": 1.4e-3, "estimator_dcm_max_error_m": 3.4e-3,
              "estimator_contact_mismatch_x": 0.06}
    for key, bound in bounds.items():
        assert 0 < m[key] < bound, (key, m[key])
    assert m["cop_x_rms_error_m"] < 0.0045 and m["cop_y_rms_error_m"] < 0.0055


def test_a_foot_sensor_is_zeroed_in_the_air(short_ref):
    """A right-foot sensor biased by 8 % of the weight, read through the middle of the right
    foot's planned swing: the bias is learnt and subtracted, so the foot is seen in the air and
    unloaded (without the zeroing it would stay in contact: above contact_off); a foot that lands
    early (a reading above contact_on) teaches it nothing."""
    from walkgen.validation.estimator import StateEstimator

    est = StateEstimator(short_ref, 3.0, 0.005)
    ks = np.flatnonzero(est.zeroing[:, 1])
    assert ks.size > 20 and not est.zeroing[:, 1].all()
    e = None
    for k in ks:
        reading = _still(short_ref, force_share=(1.0, 0.08))
        e = est.update(reading, float(short_ref.t[k]))
    assert not e.contact[1] and e.contact[0]
    assert abs(e.force[1, 2]) < 0.01 * est.weight
    np.testing.assert_allclose(est.force_bias[1, 2], 0.08 * est.weight, rtol=0.02)
    landed = StateEstimator(short_ref, 3.0, 0.005)
    for k in ks:
        e = landed.update(_still(short_ref, force_share=(0.5, 0.5)), float(short_ref.t[k]))
    assert e.contact[1] and landed.force_bias[1, 2] == 0.0


def test_a_sensor_the_replay_cannot_sample_as_given_is_refused_at_every_door(tmp_path, capsys):
    """A rate above the replay's simulation rate (a 2 kHz IMU at the 1 ms step was sampled at 1 kHz
    with its noise sized for 2 kHz, √2 too noisy) and a latency below one step (an IMU's or foot
    sensors' 0 or 0.5 ms was read as 1 ms, an encoders' 0.5 ms as 0): refused naming the sensor, the
    value, the step and the fix, by `walkgen robot check` (at the replay's default step), the
    stabilized replay (its own step: CLI, API, a smaller timestep making a rate too high) and a sweep,
    before any replay; a replay at a step that fits takes them."""
    from dataclasses import replace
    from pathlib import Path

    import walkgen
    from walkgen.cli import main
    from walkgen.errors import ConfigError
    from walkgen.models.sensors import GENERIC_SENSORS as s
    from walkgen.validation.sweep import load_sweep

    assert s.timing_problem(0.001) is None and s.timing_problem(0.0005) is None
    fast = replace(s, imu=replace(s.imu, rate=2000.0))
    assert fast.timing_problem(0.001) == (
        "sensors.imu.rate = 2000 Hz is above the replay's simulation rate, 1000 Hz (a 1 ms step): a sensor is "
        "sampled at most once per step, and its noise, sized density x sqrt(rate), 1.41 times too large; give a "
        "rate of at most 1000 Hz, or a smaller replay timestep (the replay option 'timestep')")
    assert fast.timing_problem(0.0005) is None
    for kind, latency, read_as in (("imu", 0.0, 0.001), ("imu", 0.0005, 0.001), ("feet", 0.0, 0.001),
                                   ("encoders", 0.0005, 0.0)):
        late = replace(s, **{kind: replace(getattr(s, kind), latency=latency)})
        problem = late.timing_problem(0.001)
        assert problem.startswith(f"sensors.{kind}.latency = {latency:g} s is below one simulation step (1 ms)")
        assert f"would be read as {read_as:g} s; give " in problem
        assert problem.endswith("(the replay option 'timestep')")
        if latency:  # one step at a 0.5 ms step (the encoders': whole steps)
            assert late.timing_problem(0.0005) is None
    for kind, latency in (("encoders", 0.0), ("encoders", 0.002), ("imu", 0.001), ("feet", 0.002)):
        assert replace(s, **{kind: replace(getattr(s, kind), latency=latency)}).timing_problem(0.001) is None
    from walkgen.validation.robots import replay_robot
    from walkgen.validation.sensors import SimulatedSensors

    rr = replay_robot("paper_biped")
    with pytest.raises(ConfigError, match="sensors.imu.rate = 2000 Hz is above"):  # the simulated sensors' own check
        SimulatedSensors(rr.load_model(None, timestep=0.001, armature=0.0), rr, fast, 5, 10, np.random.default_rng(0))

    # a robot file whose IMU is read at 2 kHz
    builtin = Path(walkgen.__file__).parent / "models" / "robots"
    builtin = builtin if builtin.is_dir() else Path(__file__).resolve().parents[1] / "models" / "robots"
    text = (builtin / "paper_biped.toml").read_text().replace('name = "paper_biped"', 'name = "fast_imu"')
    text = text.replace('path = "paper_biped.urdf"', f'path = "{builtin}/paper_biped.urdf"')
    robot = tmp_path / "fast_imu.toml"
    robot.write_text(text + "\n[sensors.imu]\nrate = 2000.0\n")
    cause = f"robot 'fast_imu' ({robot}), [sensors], at the replay's default timestep: sensors.imu.rate = 2000 Hz"
    assert main(["robot", "check", str(robot)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"walkgen robot: error: {cause} is above the replay's simulation rate, 1000 Hz")
    assert len(err.strip().splitlines()) == 1
    walkgen.plan(robot=str(robot), steps=2).write(tmp_path / "plan")  # planning reads no sensor
    csv_path = tmp_path / "plan" / "plan.csv"
    assert main(["validate", str(csv_path), "--stabilizer", "-o", str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"walkgen validate: error: robot 'fast_imu' ({robot}): sensors.imu.rate = 2000 Hz is")
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "v").exists()
    with pytest.raises(ConfigError, match=r"robot 'fast_imu' .*: sensors.imu.rate = 2000 Hz is above .* 1 ms step"):
        walkgen.validate(csv_path, stabilizer=True)
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'plans = ["{csv_path}"]\nstabilizer = [false, true]\n')
    with pytest.raises(ConfigError, match=r"sweep file .*, plan .*: robot 'fast_imu' .*: sensors.imu.rate = 2000 Hz"):
        load_sweep(sweep)
    sweep.write_text(f'plans = ["{csv_path}"]\nstabilizer = false\n')  # open loop: no sensor is read
    assert len(load_sweep(sweep).trials) == 1
    # the built-in robot at a 2.5 ms step: its 1 kHz encoders are above the replay's 400 Hz
    with pytest.raises(ConfigError, match=r"robot 'paper_biped' .*: sensors.encoders.rate = 1000 Hz is above the "
                                          r"replay's simulation rate, 400 Hz \(a 2.5 ms step\)"):
        walkgen.validate(csv_path, stabilizer=True, timestep=0.0025, robot="paper_biped")


def test_the_summary_has_a_row_for_the_state_estimator(short_stabilized, default_result):
    """`walkgen validate --stabilizer` printed nothing of the estimator's errors the replay computes:
    its row gives the tilt, base position, base velocity and DCM errors (RMS / max, validation.json's
    numbers), the contacts it got wrong, and the sensors it read (perfect ones unless noise was
    asked); an open-loop replay, with no estimator, has no such row."""
    import io
    import re
    from dataclasses import replace

    from walkgen.validation import print_validation_table

    def printed(result) -> list:  # the rows, the label and its value one space apart
        out = io.StringIO()
        print_validation_table(result, file=out)
        return [re.sub(r"\s{2,}", " ", line.strip(), count=1) for line in out.getvalue().splitlines()]

    m = short_stabilized.metrics
    (row,) = [line for line in printed(short_stabilized) if line.startswith("state estimator")]
    mrad, mm = (lambda x: f"{x * 1e3:.2f}"), (lambda x: f"{x * 1e3:.1f}")
    assert row == ("state estimator tilt " + f"{mrad(m['estimator_tilt_rms_error_rad'])} / "
                   f"{mrad(m['estimator_tilt_max_error_rad'])} mrad, base position "
                   f"{mm(m['estimator_base_position_rms_error_m'])} / "
                   f"{mm(m['estimator_base_position_max_error_m'])} mm, "
                   f"base velocity {m['estimator_base_velocity_rms_error_m_s'] * 1e3:.0f} / "
                   f"{m['estimator_base_velocity_max_error_m_s'] * 1e3:.0f} mm/s, DCM "
                   f"{mm(m['estimator_dcm_rms_error_m'])} / {mm(m['estimator_dcm_max_error_m'])} mm (RMS / max); "
                   f"contact wrong at {m['estimator_contact_mismatch_x']:.1%} of ticks; "
                   f"on perfect sensors (at their rates and latencies)")
    assert 0 < m["estimator_dcm_rms_error_m"] < 0.005 and 0 < m["estimator_tilt_max_error_rad"] < 0.01
    noisy = replace(short_stabilized, options={**short_stabilized.options, "seed": 3, "perturbations": [
        {"kind": "sensor_noise", "scale": 0.0}, {"kind": "sensor_noise", "scale": 2.0}]})
    (row,) = [line for line in printed(noisy) if line.startswith("state estimator")]
    assert row.endswith("of ticks; on the robot's sensors x2 (seed 3)")
    zero = replace(noisy, options={**noisy.options, "perturbations": [{"kind": "sensor_noise", "scale": 0.0}]})
    assert next(line for line in printed(zero) if line.startswith("state estimator")).endswith("perfect sensors "
                                                                                             "(at their rates and "
                                                                                             "latencies)")
    assert not [line for line in printed(default_result) if line.startswith("state estimator")]


def test_the_estimate_is_written_tick_by_tick_beside_the_truth(short_table, tmp_path):
    """estimate.csv: the estimate and MuJoCo's state at every tick of a stabilized replay, the same
    numbers validation.json's estimator errors summarise (its DCM and base velocity RMS recomputed from
    the columns), the truth the simulated run's own (sim.csv's base at the same times); an open-loop
    replay has no estimator and removes an earlier run's estimate.csv."""
    import json

    from walkgen.validation import ReplayOptions, validate_plan_table

    r = _validate(short_table, noise=1.0, seed=3)
    r.write(tmp_path)
    summary = json.loads((tmp_path / "validation.json").read_text())
    assert summary["files"]["estimate_csv"] == "estimate.csv"
    cols = np.genfromtxt(tmp_path / "estimate.csv", delimiter=",", names=True)
    walk = cols["t"] <= short_table.t[-1] + 1e-9  # the summary's ticks: the walk's, not the settling's
    m = r.metrics
    dcm = np.hypot(cols["est_dcm_x"] - cols["true_dcm_x"], 0.0)[walk]
    assert np.sqrt(np.mean(dcm ** 2)) == pytest.approx(m["estimator_dcm_rms_error_m"], rel=1e-6)
    vel = np.hypot(cols["est_base_vx"] - cols["true_base_vx"], cols["est_base_vz"] - cols["true_base_vz"])[walk]
    assert np.sqrt(np.mean(vel ** 2)) == pytest.approx(m["estimator_base_velocity_rms_error_m_s"], rel=1e-6)
    assert np.sqrt(np.mean(cols["tilt_error_rad"][walk] ** 2)) == pytest.approx(m["estimator_tilt_rms_error_rad"],
                                                                                 rel=1e-6)
    assert "est_base_y" not in cols.dtype.names  # a planar robot's
    # the truth is MuJoCo's: sim.csv's base at the ticks that fall on its samples
    sim = np.genfromtxt(tmp_path / "sim.csv", delimiter=",", names=True)
    on = np.isin(np.round(cols["t"], 9), np.round(sim["t"], 9))
    assert on.sum() > 100
    k = np.searchsorted(np.round(sim["t"], 9), np.round(cols["t"][on], 9))
    assert np.allclose(cols["true_base_x"][on], sim["base_x"][k], atol=1e-9)
    assert 0 < np.mean(np.abs(cols["est_base_vx"] - cols["true_base_vx"])) < 0.05  # noisy, not wrong
    assert r.written_files() == ["sim.csv", "estimate.csv"]  # what walkgen validate lists as written
    open_loop = validate_plan_table(short_table, ReplayOptions(settle=0.3))  # no estimator
    open_loop.write(tmp_path)
    assert open_loop.written_files() == ["sim.csv"] and not (tmp_path / "estimate.csv").exists()
    assert "estimate_csv" not in json.loads((tmp_path / "validation.json").read_text())["files"]
