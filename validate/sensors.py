r"""The robot's sensors, simulated on MuJoCo's state: what the state estimator reads.

Each sensor follows its model (:class:`walkgen.models.sensors.SensorModels`, the robot file's
``[sensors]``): it takes a sample every ``1 / rate`` (rounded to whole simulation steps), the
controller's tick gets the latest sample at least ``latency`` old (rounded to whole steps; the
encoders sample the state at a step's start, so they can have none; the IMU and the foot sensors
at least one step: their samples come from the forward pass of a simulation step, which runs
after the step's command was sent). A rate above one sample per step, or a latency below what
the sensor can have (between 0 and one step for the encoders), is refused
(:meth:`walkgen.models.sensors.SensorModels.timing_problem`), by the replay before it runs and
here. The IMU's and the foot sensors' samples taken since the last
tick are averaged (what an IMU's delta-angle and delta-velocity outputs give: a contact impulse
at one 1 ms step enters as the velocity change it causes, not as a 5 ms hold of its acceleration
spike; and the white noise per tick is the density over √(tick period)); the encoders' latest
sample is read. Each sample carries its noise:

* **encoders**: the actuated joints' angles rounded to ``resolution``, plus white noise;
* **IMU** at the base body's origin (the root frame of the Pinocchio model): the gyroscope reads
  the base's angular velocity in base axes, the accelerometer the specific force
  :math:`R^T(\ddot p - g)` in base axes (MuJoCo's ``mj_objectAcceleration`` after
  ``mj_rnePostConstraint``, called after the step: at rest it reads +9.81 m/s² up), each plus
  white noise of standard deviation :math:`N \sqrt{f}` (N the noise density, f the rate) and a
  bias drawn once per run;
* **foot force-torque sensors**: per foot, the contact force in sole axes and the tilting moments
  about the sole centre, written :math:`F_z\,c` with c the centre of pressure on the sole plane
  from the sole centre (sole axes x, y), each the mean of the contact forces over the sample
  period (the sensor's anti-aliasing), plus white noise and a bias drawn once per run.

A planar robot's sensors are planar: its gyroscope has the pitch axis only, its accelerometer x
and z, its foot sensors no y. Everything random comes from the generator passed in (seeded by the
replay's ``seed``): the same seed, the same readings.

Speed: a simulation step only stores what its samples are made of (the IMU's MuJoCo readings, the
foot sensors' force sums and sole poses, the encoders' angles); a tick turns the samples taken
since the last one into readings at once, arrays of samples at a time: the noise of all of them in
one draw (:class:`_NoiseStream`: the same numbers, in the same order, as one draw per sample), the
feet's world sums into sole axes in one product.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from walkgen.errors import ConfigError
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
    """One sensor's sampling: its period and latency in simulation steps, the steps it samples
    (every sample when ``averaged``: a tick reads their mean; else only those some tick reads), in
    order, the first (-1) before the first step, and how many of them are taken so far, and, of
    those, finished (their noise added: :meth:`SimulatedSensors._finish`) and read by a tick."""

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
        self.steps = [-1] + np.flatnonzero(self.needed).tolist()  #: the sampled steps, in order
        self.taken = 0  #: samples stored (the first ``taken`` of ``steps``)
        self.finished = 0  #: of those, the ones whose noise is added
        self.read_to = 0  #: samples before this one have been averaged by a tick

    def take(self) -> int:
        """The row of the next sample (the samples are taken in the order of ``steps``)."""
        self.taken += 1
        return self.taken - 1

    def latest(self, step: int) -> int:
        """The row of the latest sample taken at or before ``step - delay``; the first one before it
        exists."""
        return max(bisect.bisect_right(self.steps, step - self.delay, 0, self.taken) - 1, 0)

    def since_last(self, step: int) -> slice:
        """The rows of the samples taken since the last call, at or before ``step - delay`` (a tick
        reads their mean); the latest sample's when no new one was taken."""
        end = bisect.bisect_right(self.steps, step - self.delay, 0, self.taken)
        rows = slice(self.read_to, end) if end > self.read_to else slice(max(end - 1, 0), max(end, 1))
        self.read_to = max(self.read_to, end)
        return rows


class _NoiseStream:
    """The standard normal draws of the sensors' white noise, in the order the samples are taken
    (per simulation step: the encoders', the IMU's (gyroscope, accelerometer), the feet's (forces,
    moments)), after the biases' draws: :meth:`draw` gives each channel's draws for its samples
    taken since the last call, drawn at once: the same numbers as one draw per sample.

    ``channels``: (channel, values per sample) in the per-step order."""

    def __init__(self, rng, channels: list):
        self.rng, self.channels = rng, channels
        steps = np.concatenate([c.steps for c, _ in channels])
        kind = np.concatenate([np.full(len(c.steps), i) for i, (c, _) in enumerate(channels)])
        width = np.concatenate([np.full(len(c.steps), w) for c, w in channels])
        sequence = np.lexsort((kind, steps))  # by step, then by channel
        start = np.zeros(steps.size, dtype=int)
        start[sequence] = np.concatenate([[0], np.cumsum(width[sequence])[:-1]])
        bounds = np.cumsum([0] + [len(c.steps) for c, _ in channels])
        #: per channel, the position of each sample's first draw in the sequence
        self.start = [start[bounds[i]:bounds[i + 1]] for i in range(len(channels))]
        self.drawn = 0  #: draws made so far

    def draw(self) -> list:
        """Per channel, (samples taken since the last call, values per sample) standard normal draws."""
        end = max((int(start[c.taken - 1]) + w for start, (c, w) in zip(self.start, self.channels) if c.taken),
                  default=self.drawn)
        z = self.rng.normal(0.0, 1.0, end - self.drawn)
        out = [z[(start[c.finished:c.taken] - self.drawn)[:, None] + np.arange(w)]
               for start, (c, w) in zip(self.start, self.channels)]
        self.drawn = end
        return out


class SimulatedSensors:
    """The sensors of one replay on MuJoCo model ``m``: :meth:`sample` after every simulation step,
    :meth:`read` at every control tick."""

    def __init__(self, m, rr, models: SensorModels, tick_steps: int, n_steps: int, rng, plates=None):
        """``plates`` (:class:`walkgen.validation.replay.ForcePlates`): the contact meter's per-foot
        records of every step, ``fz`` (n, 2) and ``moment`` (n, 2, 4)
        (:meth:`walkgen.validation.replay.ContactMeter.measure`), whose means over a sample period
        are a foot sensor's sample (read when a tick reads it; None: no step is sampled)."""
        self.m, self.rr, self.models, self.rng = m, rr, models, rng
        self._plates = plates
        self.dt = dt = float(m.opt.timestep)
        problem = models.timing_problem(dt)  # the replay refused it before: a direct caller's models
        if problem is not None:
            raise ConfigError(problem)
        sites = [m.site(rr.sole_sites[s]).id for s in ("left", "right")]
        # a step copies the block of MuJoCo's sites from the first sole's to the last (a few sites:
        # faster than picking two rows); the soles' rows in it
        self._site_block, self._soles = slice(min(sites), max(sites) + 1), np.array(sites) - min(sites)
        # lazy: MuJoCo is loaded only by the code that needs it
        import mujoco

        self.base = int(m.jnt_bodyid[0])  # the root joint's body: the IMU is at its origin
        self._v6, self._a6 = np.zeros(6), np.zeros(6)
        # what a step's IMU sample calls (looked up once: a sample is taken at every step)
        self._mujoco = (mujoco.mj_rnePostConstraint, mujoco.mj_objectVelocity, mujoco.mj_objectAcceleration,
                        mujoco.mjtObj.mjOBJ_XBODY)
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
        #: some bias is not zero (perfect sensors, noise scale 0, add none)
        self._biased = any(np.any(b) for b in (self.gyro_bias, self.accel_bias, self.force_bias, self.moment_bias))
        nu = len(rr.q_index)
        self.noise = _NoiseStream(rng, [(self.enc, nu), (self.imu, 6), (self.ft, 10)])
        # the samples, one row each: the encoders' angles [rad]; the IMU's gyro [rad/s] and
        # accelerometer [m/s^2]; the feet's meter sums (:meth:`_feet`) and sole poses (world), then
        # their force [N] and F_z * CoP [N m] in sole axes
        self.joints = np.zeros((len(self.enc.steps), nu))
        self.gyro = np.zeros((len(self.imu.steps), 3))
        self.accel = np.zeros((len(self.imu.steps), 3))
        n_ft = len(self.ft.steps)
        self._ft_steps = np.array(self.ft.steps)  #: the step of each foot sensor's sample (the first: -1, the start)
        self.fz, self.mom = np.zeros((n_ft, 2)), np.zeros((n_ft, 2, 4))
        n_sites = self._site_block.stop - self._site_block.start
        self.site_rotation, self.site_position = np.zeros((n_ft, n_sites, 9)), np.zeros((n_ft, n_sites, 3))
        self.force, self.moment = np.zeros((n_ft, 2, 3)), np.zeros((n_ft, 2, 2))

    # ------------------------------------------------------------------ samples
    def start(self, d, joints: np.ndarray, fz: np.ndarray, mom: np.ndarray) -> None:
        """The samples every sensor holds before the first step: of the initial state (MuJoCo data
        ``d`` after ``mj_forward``), ``fz`` (2,) and ``mom`` (2, 4) the contact meter's records."""
        self.joints[self.enc.take()] = joints
        self._store_imu(d)
        row = self._store_soles(d)
        self.fz[row], self.mom[row] = fz, mom

    def sample_encoders(self, step: int, joints: np.ndarray) -> None:
        """The encoders' sample at the start of simulation step ``step`` (``joints``: the actuated
        joint angles then), if some tick reads it (:attr:`_Channel.needed`)."""
        if self.enc.needed[step]:
            self.joints[self.enc.take()] = joints

    def sample(self, step: int, d) -> None:
        """Take the IMU's and foot sensors' samples of simulation step ``step`` that some tick will
        read, from MuJoCo data ``d`` right after its ``mj_step`` (whose forward pass ran at the
        step's start state); a foot sensor's sample is the mean of the plates' records over its
        sample period, taken from them when a tick reads it (:meth:`_finish`)."""
        if self.imu.needed[step]:
            self._store_imu(d)
        if self.ft.needed[step]:
            self._store_soles(d)

    def read(self, step: int) -> SensorReading:
        """What the controller gets at the tick of simulation step ``step``."""
        self._finish()
        imu, ft = self.imu.since_last(step), self.ft.since_last(step)
        at = self.enc.latest(step)
        n_imu, n_ft = imu.stop - imu.start, ft.stop - ft.start  # the means, as np.mean takes them
        return SensorReading(joints=self.joints[at].copy(), gyro=self.gyro[imu].sum(axis=0) / n_imu,
                             accel=self.accel[imu].sum(axis=0) / n_imu, force=self.force[ft].sum(axis=0) / n_ft,
                             moment=self.moment[ft].sum(axis=0) / n_ft, joints_time=self.enc.steps[at] * self.dt)

    def _store_imu(self, d) -> None:
        row = self.imu.take()
        rne_post_constraint, object_velocity, object_acceleration, xbody = self._mujoco
        rne_post_constraint(self.m, d)
        object_velocity(self.m, d, xbody, self.base, self._v6, 1)
        object_acceleration(self.m, d, xbody, self.base, self._a6, 1)
        self.gyro[row] = self._v6[:3]
        self.accel[row] = self._a6[3:]

    def _store_soles(self, d) -> int:
        """A foot sensors' sample: the soles' poses now (the meter's means come at :meth:`_finish`); its row."""
        row = self.ft.take()
        self.site_rotation[row] = d.site_xmat[self._site_block]
        self.site_position[row] = d.site_xpos[self._site_block]
        return row

    def _meter_means(self, first: int, stop: int) -> None:
        """The foot sensors' samples ``first`` .. ``stop`` - 1 (after the start's) as the means of the
        contact meter's records over their sample periods, row after row summed in order, as
        ``np.mean`` over the period sums them (the same numbers)."""
        first = max(first, 1)
        if first >= stop:
            return
        fz_steps, mom_steps, period = self._plates.fz, self._plates.moment, self.ft.period
        while first < stop and self._ft_steps[first] + 1 < period:  # the first: fewer steps before it
            hi = self._ft_steps[first] + 1
            self.fz[first], self.mom[first] = fz_steps[:hi].mean(axis=0), mom_steps[:hi].mean(axis=0)
            first += 1
        if first >= stop:
            return
        # the others: consecutive periods, (n, period, ...) of the steps from the first's period on
        n = stop - first
        lo = self._ft_steps[first] + 1 - period
        fz = fz_steps[lo:lo + n * period].reshape(n, period, 2)
        mom = mom_steps[lo:lo + n * period].reshape(n, period, 2, 4)
        fz_sum, mom_sum = fz[:, 0], mom[:, 0]
        for j in range(1, period):
            fz_sum, mom_sum = fz_sum + fz[:, j], mom_sum + mom[:, j]
        self.fz[first:stop], self.mom[first:stop] = fz_sum / period, mom_sum / period

    # ------------------------------------------------------------------ readings
    def _finish(self) -> None:
        """Turn the samples taken since the last call into readings, in place: quantization, sole
        axes, bias and noise (drawn only when some noise is not zero: a noise of zero adds
        nothing)."""
        e, f = self.models.encoders, self.models.feet
        noisy = (e.noise, self.gyro_sigma, self.accel_sigma, f.force_noise, f.torque_noise)
        z_enc, z_imu, z_ft = self.noise.draw() if any(noisy) else (None, None, None)
        rows = slice(self.enc.finished, self.enc.taken)
        if e.resolution > 0:
            self.joints[rows] = np.round(self.joints[rows] / e.resolution) * e.resolution
        if e.noise:
            self.joints[rows] += z_enc * e.noise
        rows = slice(self.imu.finished, self.imu.taken)
        self.gyro[rows] *= self.gyro_axes
        self.accel[rows] *= self.accel_axes
        if self._biased:
            self.gyro[rows] += self.gyro_bias
            self.accel[rows] += self.accel_bias
        if self.gyro_sigma:
            self.gyro[rows] += z_imu[:, :3] * self.gyro_sigma * self.gyro_axes
        if self.accel_sigma:
            self.accel[rows] += z_imu[:, 3:] * self.accel_sigma * self.accel_axes
        rows = slice(self.ft.finished, self.ft.taken)
        self._meter_means(rows.start, rows.stop)
        soles = self._soles
        force, moment = self._feet(self.fz[rows], self.mom[rows], self.site_rotation[rows][:, soles],
                                   self.site_position[rows][:, soles])
        if self._biased:
            force += self.force_bias
            moment += self.moment_bias
        if f.force_noise:
            force += z_ft[:, :6].reshape(-1, 2, 3) * f.force_noise
        if f.torque_noise:
            moment += z_ft[:, 6:].reshape(-1, 2, 2) * f.torque_noise
        self.force[rows] = force * self.foot_axes
        self.moment[rows] = moment * self.foot_axes[:2]
        self.enc.finished, self.imu.finished, self.ft.finished = self.enc.taken, self.imu.taken, self.ft.taken

    @staticmethod
    def _feet(fz: np.ndarray, mom: np.ndarray, rotation: np.ndarray, position: np.ndarray):
        """Force (k, 2, 3) (sole axes) and F_z * CoP (k, 2, 2) (sole axes) of each foot at k samples,
        from the meter's world sums ``fz`` (k, 2), ``mom`` (k, 2, 4) = (sum F_z x - F_x z,
        sum F_z y - F_y z, sum F_x, sum F_y) and the soles' rotations (k, 2, 9) (row-major, sole to
        world) and centres (k, 2, 3) [m]."""
        R = rotation.reshape(-1, 2, 3, 3)
        force_world = np.concatenate([mom[..., 2:], fz[..., None]], axis=-1)
        force = (force_world[..., None, :] @ R)[..., 0, :]  # R^T f
        loaded = fz > 1e-9
        fz_loaded = np.where(loaded, fz, 1.0)[..., None]
        # the CoP on the sole's plane (world), from the sole centre, in the sole's axes, times F_z
        cop_world = (mom[..., :2] + position[..., 2:] * force_world[..., :2]) / fz_loaded - position[..., :2]
        moment = fz[..., None] * (cop_world[..., None, :] @ R[..., :2, :2])[..., 0, :]
        return force, np.where(loaded[..., None], moment, 0.0)
