r"""The robot's sensors, simulated on MuJoCo's state: what the state estimator reads.

Each sensor follows its model (:class:`walkgen.models.sensors.SensorModels`, the robot file's
``[sensors]``): it takes a sample every ``1 / rate`` (rounded to whole simulation steps), the
controller's tick gets the latest sample at least ``latency`` old (rounded to whole steps; the
encoders sample the state at a step's start, so they can have none; the IMU and the foot sensors
at least one step: their samples come from the forward pass of a simulation step, which runs
after the step's command was sent). The IMU's and the foot sensors' samples taken since the last
tick are averaged (what an IMU's delta-angle and delta-velocity outputs give: a contact impulse
at one 1 ms step enters as the velocity change it causes, not as a 5 ms hold of its acceleration
spike; and the white noise per tick is the density over √(tick period)); the encoders' latest
sample is read. Each sample carries its noise:

* **encoders**: the actuated joints' angles rounded to ``resolution``, plus white noise;
* **IMU** at the base body's origin (the root frame of the Pinocchio model): the gyroscope reads
  the base's angular velocity in base axes, the accelerometer the specific force
  :math:`R^T(\ddot p - g)` in base axes (MuJoCo's ``mj_objectAcceleration`` after
  ``mj_rnePostConstraint``: at rest it reads +9.81 m/s² up), each plus white noise of standard
  deviation :math:`N \sqrt{f}` (N the noise density, f the rate) and a bias drawn once per run;
* **foot force-torque sensors**: per foot, the contact force in sole axes and the tilting moments
  about the sole centre, written :math:`F_z\,c` with c the centre of pressure on the sole plane
  from the sole centre (sole axes x, y), each the mean of the contact forces over the sample
  period (the sensor's anti-aliasing), plus white noise and a bias drawn once per run.

A planar robot's sensors are planar: its gyroscope has the pitch axis only, its accelerometer x
and z, its foot sensors no y. Everything random comes from the generator passed in (seeded by the
replay's ``seed``): the same seed, the same readings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from walkgen.models.sensors import SensorModels


@dataclass(frozen=True)
class SensorReading:
    """What the sensors deliver at one control tick."""

    joints: np.ndarray  #: (nu,) actuated joint angles [rad], the replay's ``actuated`` order
    gyro: np.ndarray  #: (3,) base angular velocity, base axes [rad/s]
    accel: np.ndarray  #: (3,) specific force, base axes [m/s^2]
    force: np.ndarray  #: (2, 3) ground force on the left and right foot, sole axes [N]
    moment: np.ndarray  #: (2, 2) F_z times the centre of pressure from the sole centre, sole axes (x, y) [N m]
    joints_time: float = 0.0  #: [s] when the encoders' sample was taken (for their finite differences)


class _Channel:
    """One sensor's sampling: its period and latency in simulation steps, the steps whose samples
    some tick will read (every sample when ``averaged``: the tick reads their mean), and the
    latest samples."""

    def __init__(self, rate: float, latency: float, dt: float, tick_steps: int, n_steps: int, least_delay: int,
                 averaged: bool = False):
        self.period = max(1, int(round(1.0 / (rate * dt))))
        self.delay = max(least_delay, int(round(latency / dt)))
        self.needed = np.zeros(n_steps + 1, dtype=bool)
        if averaged:
            self.needed[::self.period] = True
        else:
            ticks = np.arange(0, n_steps + tick_steps, tick_steps)
            used = (ticks - self.delay) // self.period * self.period
            self.needed[used[(used >= 0) & (used <= n_steps)]] = True
        self.samples: list = []  # (step, value), oldest first
        self.read_up_to = -np.inf  # the last step whose samples a tick has averaged

    def store(self, step: int, value) -> None:
        self.samples.append((step, value))
        if len(self.samples) > 64:
            del self.samples[:32]

    def latest(self, step: int):
        """(step, value) of the latest sample taken at or before ``step - delay``; the first one
        before it exists."""
        limit = step - self.delay
        for s, value in reversed(self.samples):
            if s <= limit:
                return s, value
        return self.samples[0]

    def mean_since_last(self, step: int):
        """The mean of the samples taken since the last call, at or before ``step - delay`` (each
        value a tuple of arrays); the latest sample when no new one was taken."""
        limit = step - self.delay
        new = [v for s, v in self.samples if self.read_up_to < s <= limit]
        self.read_up_to = limit
        if not new:
            return self.latest(step)[1]
        return tuple(np.mean([v[i] for v in new], axis=0) for i in range(len(new[0])))


class SimulatedSensors:
    """The sensors of one replay on MuJoCo model ``m``: :meth:`sample` after every simulation step,
    :meth:`read` at every control tick."""

    def __init__(self, m, rr, models: SensorModels, tick_steps: int, n_steps: int, rng):
        self.m, self.rr, self.models, self.rng = m, rr, models, rng
        self.dt = dt = float(m.opt.timestep)
        self.base = int(m.jnt_bodyid[0])  # the root joint's body: the IMU is at its origin
        self.sites = [m.site(rr.sole_sites[s]).id for s in ("left", "right")]
        e, i, f = models.encoders, models.imu, models.feet
        self.enc = _Channel(e.rate, e.latency, dt, tick_steps, n_steps, 0)  # sampled at a step's start
        # from a step's forward pass; a tick reads the mean of the samples since the last tick
        self.imu = _Channel(i.rate, i.latency, dt, tick_steps, n_steps, 1, averaged=True)
        self.ft = _Channel(f.rate, f.latency, dt, tick_steps, n_steps, 1, averaged=True)
        # planar: the pitch gyro, an (x, z) accelerometer, no y on the feet
        self.gyro_axes = np.array([0.0, 1.0, 0.0]) if rr.planar else np.ones(3)
        self.accel_axes = np.array([1.0, 0.0, 1.0]) if rr.planar else np.ones(3)
        self.foot_axes = np.array([1.0, 0.0, 1.0]) if rr.planar else np.ones(3)
        self.gyro_sigma = i.gyro_noise_density * math.sqrt(i.rate)
        self.accel_sigma = i.accel_noise_density * math.sqrt(i.rate)
        # biases: drawn once, in a fixed order
        self.gyro_bias = rng.normal(0.0, 1.0, 3) * i.gyro_bias * self.gyro_axes
        self.accel_bias = rng.normal(0.0, 1.0, 3) * i.accel_bias * self.accel_axes
        self.force_bias = rng.normal(0.0, 1.0, (2, 3)) * f.force_bias * self.foot_axes
        self.moment_bias = rng.normal(0.0, 1.0, (2, 2)) * f.torque_bias * self.foot_axes[:2]
        self._v6 = np.zeros(6)
        self._a6 = np.zeros(6)

    # ------------------------------------------------------------------ samples
    def start(self, d, joints: np.ndarray, fz: np.ndarray, mom: np.ndarray) -> None:
        """The samples every sensor holds before the first step: of the initial state (MuJoCo data
        ``d`` after ``mj_forward``), ``fz`` (2,) and ``mom`` (2, 4) the contact meter's records."""
        self.enc.store(-1, self._encoders(joints))
        self.imu.store(-1, self._imu(d))
        self.ft.store(-1, self._feet(d, fz, mom))

    def sample_encoders(self, step: int, joints: np.ndarray) -> None:
        """The encoders' sample at the start of simulation step ``step`` (``joints``: the actuated
        joint angles then), if some tick reads it (:attr:`_Channel.needed`)."""
        if self.enc.needed[step]:
            self.enc.store(step, self._encoders(joints))

    def sample(self, step: int, d, fz_steps: np.ndarray, mom_steps: np.ndarray) -> None:
        """Take the IMU's and foot sensors' samples of simulation step ``step`` that some tick will
        read, from MuJoCo data ``d`` right after its ``mj_step`` (whose forward pass ran at the
        step's start state): ``fz_steps`` (n, 2) and ``mom_steps`` (n, 2, 4) the contact meter's
        per-foot records of every step so far (:meth:`walkgen.validation.replay.ContactMeter.measure`);
        a foot sensor's sample is their mean over its sample period."""
        if self.imu.needed[step]:
            self.imu.store(step, self._imu(d))
        if self.ft.needed[step]:
            lo = max(step + 1 - self.ft.period, 0)
            if lo == step:  # sampled at every step: the step's own reading (the mean of one)
                fz, mom = fz_steps[step], mom_steps[step]
            else:
                fz, mom = fz_steps[lo:step + 1].mean(axis=0), mom_steps[lo:step + 1].mean(axis=0)
            self.ft.store(step, self._feet(d, fz, mom))

    def read(self, step: int) -> SensorReading:
        """What the controller gets at the tick of simulation step ``step``."""
        gyro, accel = self.imu.mean_since_last(step)
        force, moment = self.ft.mean_since_last(step)
        at, joints = self.enc.latest(step)
        return SensorReading(joints=joints, gyro=gyro, accel=accel, force=force, moment=moment,
                             joints_time=at * self.dt)

    def _encoders(self, q: np.ndarray) -> np.ndarray:
        e = self.models.encoders
        out = np.round(q / e.resolution) * e.resolution if e.resolution > 0 else q.copy()
        return out + self.rng.normal(0.0, 1.0, q.shape) * e.noise

    def _imu(self, d):
        # lazy: MuJoCo is loaded only by the code that needs it
        import mujoco

        mujoco.mj_rnePostConstraint(self.m, d)
        mujoco.mj_objectVelocity(self.m, d, mujoco.mjtObj.mjOBJ_XBODY, self.base, self._v6, 1)
        mujoco.mj_objectAcceleration(self.m, d, mujoco.mjtObj.mjOBJ_XBODY, self.base, self._a6, 1)
        gyro = self._v6[:3] * self.gyro_axes + self.gyro_bias + \
            self.rng.normal(0.0, 1.0, 3) * self.gyro_sigma * self.gyro_axes
        accel = self._a6[3:] * self.accel_axes + self.accel_bias + \
            self.rng.normal(0.0, 1.0, 3) * self.accel_sigma * self.accel_axes
        return gyro, accel

    def _feet(self, d, fz: np.ndarray, mom: np.ndarray):
        """Force (sole axes) and F_z * CoP (sole axes) of each foot, from the meter's world sums
        (sum F_z x - F_x z, sum F_z y - F_y z, sum F_x, sum F_y)."""
        f = self.models.feet
        force = np.zeros((2, 3))
        moment = np.zeros((2, 2))
        xmat, xpos = d.site_xmat, d.site_xpos
        for j, site in enumerate(self.sites):
            R = xmat[site].reshape(3, 3)
            fz_j = float(fz[j])
            mx, my, fx_w, fy_w = mom[j].tolist()
            force[j] = R.T @ (fx_w, fy_w, fz_j)
            if fz_j > 1e-9:
                sx, sy, sz = xpos[site].tolist()
                # the CoP on the sole's plane (world), from the sole centre, in the sole's axes, times F_z
                moment[j] = fz_j * (R[:2, :2].T @ ((mx + sz * fx_w) / fz_j - sx, (my + sz * fy_w) / fz_j - sy))
        n = self.rng.normal(0.0, 1.0, (2, 3)) * f.force_noise
        nm = self.rng.normal(0.0, 1.0, (2, 2)) * f.torque_noise
        force = (force + self.force_bias + n) * self.foot_axes
        moment = (moment + self.moment_bias + nm) * self.foot_axes[:2]
        return force, moment
