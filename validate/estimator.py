r"""The robot's state from its sensors: base attitude, position and velocity, contacts, CoM and DCM.

Runs once per control tick on a :class:`~walkgen.validation.sensors.SensorReading` (encoders,
IMU, foot force-torque sensors) and never sees the simulator's state. Four parts:

**Contact** from the foot sensors, thresholds with hysteresis: a foot touches down when its
vertical force exceeds ``contact_on`` of the robot's weight and lifts off when it falls below
``contact_off``. Each foot's sensor is zeroed in the middle of the plan's swings of that foot (in
the air at least ``zero_margin`` before and after: its reading low-passed with ``zero_time`` is
its bias, subtracted from then on), as robots re-zero their ankle sensors in the air, but only
while the reading stays below ``contact_on`` of the weight (a pushed robot's swing foot may land
early, inside that window: learning its load as a bias made the paper biped fall at 12 N·s
forward in mid single support, against 20 N·s without zeroing). Without the zeroing a bias near
the contact threshold (the G1's joint-torque estimate at 3x its noise) made swinging feet look
loaded.

**Attitude** R (base to world) by a complementary filter of gyroscope and accelerometer
(Mahony et al. 2008, without the bias integrator)::

    R <- R exp3((omega_gyro + k e) dt),   e = g_meas x (R^T e_z),   k = 1 / T_att          [rad/s]

with :math:`g_{meas}` the unit vector of the accelerometer's reading minus the base's own
acceleration (:math:`R^T \hat a`, the estimated base acceleration below): the specific force is
:math:`R^T (a - g)`, so with the acceleration removed it points along :math:`R^T e_z`. The gyro is
integrated at every tick (its noise integrates to a random walk of
:math:`N\sqrt{dt}` per tick); the accelerometer pulls the tilt back with time constant T_att.
Yaw is the gyro's alone (no magnetometer; it drifts by the gyro bias, 3e-5 rad/s on Talos's
class of IMU).

**Base position and velocity** by a linear Kalman filter in world axes, as in Bloesch et al.
2013 (state: base position p, velocity v and the two sole positions f_L, f_R; the
``KalmanFilterEstimate`` of legged_control):

* prediction with the accelerometer, :math:`a = R\,a_{meas} + g`: p += v dt + a dt²/2,
  v += a dt; the soles stay where they are, with a process noise ``foot_process`` [m/√s] in
  contact and ``swing_process`` in the air (a swinging foot's state is free);
* measurements, per foot: leg kinematics :math:`p - f_j = -R\,r_j(q)` (r_j the sole from the base
  by Pinocchio on the encoders), the base velocity that keeps that foot still,
  :math:`v = -(R\,J_j(q)\,\dot q + \omega \times R r_j)`, and the foot's height, that of the plan's
  sole at that time (the map of the ground); noise ``kinematic_noise`` [m],
  ``velocity_noise`` [m/s], ``height_noise`` [m] in contact, ``swing_noise`` in the air.

**CoM and DCM** by Pinocchio on the estimated configuration (base at the estimated position,
turned by the estimated attitude, joints from the encoders) and velocity (the joints' by a
low-pass (``joint_velocity_filter``, none by default: ``docs/sensors.md``) finite difference of
the encoders' samples, the base's from the filter and the gyro)::

    c = p + c_rel(q),   c_dot = v + J_c,rel (omega, q_dot),   xi = c + c_dot / omega_0   [m]

(:math:`\omega_0 = \sqrt{g/h}`, h the plan's mean CoM height above the soles). The soles'
velocities are the filter's: zero for a foot in contact (the filter holds it still), leg
kinematics on the filter's base velocity for a foot in the air; so the stabilizer's DCM rate
relative to the stance foot, :math:`\dot c - \dot s`, is the filter's base velocity (the
accelerometer fused with the legs' kinematics) plus the CoM's motion relative to the base.

The foot sensors' force and centre of pressure go to world axes with each sole's estimated
orientation, after a first-order low-pass (``force_filter``) of the force and of
:math:`F_z c` (the CoP is their ratio, so a foot barely touching does not divide noise by a small
force).

Every number of :class:`EstimatorSettings`; their effect on the estimate's errors and on the
stabilizer is measured in ``docs/sensors.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import pinocchio as pin

from walkgen.errors import ConfigError
from walkgen.geometry import GRAVITY, cross, matrix_quaternion, rotation_y
from walkgen.inputs import finite_number


@dataclass(frozen=True)
class EstimatorSettings:
    """The state estimator's time constants and noise levels (module docstring)."""

    attitude_time: float = 10.0  #: T_att [s]: the accelerometer corrects the tilt with this time constant
    contact_on: float = 0.10  #: share of the weight above which a foot touches down
    contact_off: float = 0.05  #: share of the weight below which it lifts off
    force_filter: float = 0.005  #: [s] low-pass of the foot sensors' force and moment (0: none)
    joint_velocity_filter: float = 0.0  #: [s] low-pass of the encoders' finite difference (0: none)
    acceleration_process: float = 0.5  #: [m/s^2/√Hz] process noise of the base acceleration
    foot_process: float = 0.002  #: [m/√s] process noise of a sole in contact
    swing_process: float = 10.0  #: [m/√s] process noise of a sole in the air
    kinematic_noise: float = 0.002  #: [m] leg kinematics of a foot in contact
    velocity_noise: float = 0.02  #: [m/s] base velocity from a foot in contact
    height_noise: float = 0.002  #: [m] height of a foot in contact
    swing_noise: float = 100.0  #: [m, m/s] the same of a foot in the air
    #: [s] a foot's sensor is zeroed while the plan has it in the air at least this long before and after
    zero_margin: float = 0.1
    zero_time: float = 0.05  #: [s] time constant of that zeroing (a low-pass of the reading in the air)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            low_pass = f.name in ("force_filter", "joint_velocity_filter")  # 0: no filter
            if not finite_number(value) \
                    or value < 0 or (value == 0 and not low_pass):
                kind = "non-negative" if low_pass else "positive"
                raise ConfigError(f"estimator setting {f.name!r} must be a {kind} number, got {value!r}")
        if self.contact_off >= self.contact_on:
            raise ConfigError(f"estimator setting contact_off ({self.contact_off}) must be below contact_on "
                              f"({self.contact_on}): the hysteresis needs a gap")


@dataclass(frozen=True)
class Estimate:
    """The estimated state at one tick (world axes unless said)."""

    q: np.ndarray  #: (nq,) configuration, plan coordinates: base at its estimated pose, encoder joints
    q_local: np.ndarray  #: (nq,) the same with the base at the origin (only differences of positions)
    rotation: np.ndarray  #: (3, 3) base to world
    base_position: np.ndarray  #: (3,) [m]
    base_velocity: np.ndarray  #: (3,) [m/s]
    angular_velocity: np.ndarray  #: (3,) base axes [rad/s]
    contact: np.ndarray  #: (2,) bool, left and right
    force: np.ndarray  #: (2, 3) ground force on each foot [N]
    cop: np.ndarray  #: (2, 2) centre of pressure of each foot from its sole centre (x, y) [m]
    soles: np.ndarray  #: (2, 3) sole centres [m]
    sole_velocity: np.ndarray  #: (2, 3) [m/s]
    com: np.ndarray  #: (3,) [m]
    com_velocity: np.ndarray  #: (3,) [m/s]
    dcm: np.ndarray  #: (3,) c + c_dot / omega [m]


class StateEstimator:
    """The estimator of one replay of ``ref`` (its robot and the plan's first configuration, from
    which it starts), run every ``period`` [s] by :meth:`update`."""

    def __init__(self, ref, omega: float, period: float, settings: EstimatorSettings | None = None):
        self.pin = pin
        self.s = settings or EstimatorSettings()
        self.rr = rr = ref.robot
        self.model = rr.robot.model
        self.data = self.model.createData()
        self.planar = rr.planar
        self.sole_ids = [self.model.getFrameId(rr.robot.sole_frames[side]) for side in ("left", "right")]
        self.q_index, self.v_index = np.asarray(rr.q_index), np.asarray(rr.v_index)
        self.omega0, self.period = omega, period
        self.weight = float(pin.computeTotalMass(self.model)) * GRAVITY
        self.t0, self.dt_plan = float(ref.t[0]), float(ref.dt)
        self.sole_heights = ref.sole[:, :, 2].copy()
        # the feet's sensors are zeroed in the middle of their planned swings: in the air at least
        # `zero_margin` before and after (the sensor reads its bias alone)
        air = ~np.asarray(ref.contact, dtype=bool)
        n = max(1, int(round(self.s.zero_margin / ref.dt)))
        padded = np.pad(air, ((n, n), (0, 0)), constant_values=False)
        self.zeroing = np.all([padded[i:i + air.shape[0]] for i in range(2 * n + 1)], axis=0)
        self.force_bias = np.zeros((2, 3))
        self.moment_bias = np.zeros((2, 2))
        q0 = ref.q[0]
        self.R = self._rotation_of(q0)
        base0 = rr.base_position(q0[None])[0]
        pin.framesForwardKinematics(self.model, self.data, q0)
        feet0 = np.array([self.data.oMf[i].translation for i in self.sole_ids])
        self.x = np.concatenate([base0, np.zeros(3), feet0[0], feet0[1]])
        self.P = np.diag([1e-6] * 3 + [1e-4] * 3 + [1e-6] * 6)
        self.contact = np.asarray(ref.contact[0], dtype=bool).copy()
        self.joints_prev, self.joints_time = None, -math.inf
        self.qdot = np.zeros(len(self.q_index))
        self.fz_f = None  # filtered foot force (2, 3) and F_z c (2, 2), sole axes
        self.m_f = None
        self.acc_world = np.zeros(3)
        self.t_prev = None
        self.H = _measurement_model()
        foot = [self.s.kinematic_noise] * 3 + [self.s.velocity_noise] * 3 + [self.s.height_noise]
        contact_noise = np.array(foot + foot)  # H's rows of a foot in contact [m, m/s, m]
        #: (left in contact, right in contact) -> the variance of H's rows (``swing_noise`` for a foot in the air)
        self._measurement_variance = {(a, b): np.where(np.repeat([a, b], 7), contact_noise, self.s.swing_noise) ** 2
                                      for a in (False, True) for b in (False, True)}
        self._eye12 = np.eye(12)
        self._diag12, self._diag14 = np.diag_indices(12), np.diag_indices(14)
        self._process: dict = {}  # (dt, contacts) -> the diagonal of Q (_process_variance)
        self._F, self._F_dt = np.eye(12), None

    def _rotation_of(self, q: np.ndarray) -> np.ndarray:
        if self.planar:
            return rotation_y(q[2])
        return self.pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()

    def _orientation(self):
        """The base's orientation coordinates of the attitude R: the pitch [rad] (planar), or the
        quaternion (x, y, z, w)."""
        if self.planar:
            return math.atan2(self.R[0, 2], self.R[0, 0])
        return matrix_quaternion(self.R)

    def _configuration(self, position: np.ndarray, joints: np.ndarray, orientation=None) -> np.ndarray:
        """The configuration with the base at ``position`` (3,) [m], turned by ``orientation``
        (:meth:`_orientation`; None: R's), the joints at ``joints``."""
        if orientation is None:
            orientation = self._orientation()
        q = np.zeros(self.model.nq)
        if self.planar:
            q[0], q[1] = position[0], position[2]
            q[2] = orientation
        else:
            q[:3] = position
            q[3:7] = orientation
        q[self.q_index] = joints
        return q

    def _local_velocity(self, omega: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """The velocity of the base-at-the-origin configuration: the base still but turning at
        ``omega`` (base axes) [rad/s], the joints at ``qdot``."""
        v = np.zeros(self.model.nv)
        if self.planar:
            v[2] = omega[1]
        else:
            v[3:6] = omega
        v[self.v_index] = qdot
        return v

    # ------------------------------------------------------------------ one tick
    def update(self, r, t: float) -> Estimate:
        """The estimate at time t [s] from reading ``r`` (:class:`~walkgen.validation.sensors.SensorReading`)."""
        pin, s = self.pin, self.s
        first = self.t_prev is None  # the first tick starts the estimate: nothing to integrate yet
        dt = self.period if first else max(t - self.t_prev, 1e-9)
        self.t_prev = t

        # encoders: joint velocities
        if self.joints_prev is not None and r.joints_time > self.joints_time + 1e-9:  # a new sample
            h = r.joints_time - self.joints_time
            raw = (r.joints - self.joints_prev) / h
            self.qdot += h / (s.joint_velocity_filter + h) * (raw - self.qdot)
        if self.joints_prev is None or r.joints_time > self.joints_time + 1e-9:
            self.joints_prev, self.joints_time = r.joints.copy(), r.joints_time

        # foot sensors: zeroed during the middle of each planned swing
        k = self._plan_index(t)
        beta0 = dt / (s.zero_time + dt)
        for j in np.flatnonzero(self.zeroing[k]):
            if abs(r.force[j, 2] - self.force_bias[j, 2]) < s.contact_on * self.weight:  # not landed early
                self.force_bias[j] += beta0 * (r.force[j] - self.force_bias[j])
                self.moment_bias[j] += beta0 * (r.moment[j] - self.moment_bias[j])
        foot_force, foot_moment = r.force - self.force_bias, r.moment - self.moment_bias

        # contact: thresholds with hysteresis on the vertical force
        fz = foot_force[:, 2]
        self.contact = np.where(self.contact, fz > s.contact_off * self.weight, fz > s.contact_on * self.weight)

        # attitude: gyro integration, tilt pulled towards the accelerometer's gravity
        omega = r.gyro
        g_body = r.accel - self.R.T @ self.acc_world
        norm = float(np.linalg.norm(g_body))
        correction = np.zeros(3)
        if norm > 0.5 * GRAVITY:  # g_meas x (R^T e_z), R^T e_z the third row of R
            correction = cross(g_body / norm, self.R[2]) / s.attitude_time
        if not first:
            self.R = self.R @ pin.exp3((omega + correction) * dt)

        # kinematics on the estimated attitude, base at the origin
        orientation = self._orientation()
        q_local = self._configuration(np.zeros(3), r.joints, orientation)
        v_local = self._local_velocity(omega, self.qdot)
        c_rel = pin.centerOfMass(self.model, self.data, q_local, v_local).copy()
        vc_rel = self.data.vcom[0].copy()
        pin.computeJointJacobians(self.model, self.data, q_local)
        pin.updateFramePlacements(self.model, self.data)
        rel = np.zeros((2, 3))
        rel_v = np.zeros((2, 3))
        rot = []
        for j, fid in enumerate(self.sole_ids):
            rel[j] = self.data.oMf[fid].translation
            rot.append(self.data.oMf[fid].rotation.copy())
            J = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
            rel_v[j] = J[:3] @ v_local

        # Kalman filter: predict with the accelerometer
        a = self.R @ r.accel + np.array([0.0, 0.0, -GRAVITY]) if not first else np.zeros(3)
        if dt != self._F_dt:
            self._F = np.eye(12)
            self._F[0:3, 3:6] = dt * np.eye(3)
            self._F_dt = dt
        F = self._F
        self.x = F @ self.x
        self.x[0:3] += 0.5 * dt * dt * a
        self.x[3:6] += dt * a
        self.P = F @ self.P @ F.T
        self.P[self._diag12] += self._process_variance(dt)
        # ... and correct with each foot's kinematics, velocity and height (H: _measurement_model)
        H = self.H
        # rows 0-6 the left foot's, 7-13 the right's
        y = np.concatenate([-rel, -rel_v, self.sole_heights[k, :, None]], axis=1).ravel()
        HP = H @ self.P
        S = HP @ H.T
        S[self._diag14] += self._measurement_variance[bool(self.contact[0]), bool(self.contact[1])]
        K = np.linalg.solve(S, HP).T
        v_before = self.x[3:6].copy()
        self.x = self.x + K @ (y - H @ self.x)
        self.P = (self._eye12 - K @ H) @ self.P
        self.P = 0.5 * (self.P + self.P.T)
        # the base's acceleration, for the next tilt correction: low-passed over 20 ms
        self.acc_world += dt / (0.02 + dt) * ((self.x[3:6] - v_before) / dt + a - self.acc_world)

        # foot sensors to world axes, low-passed
        if self.fz_f is None:
            self.fz_f, self.m_f = foot_force.copy(), foot_moment.copy()
        else:
            beta = dt / (s.force_filter + dt)
            self.fz_f += beta * (foot_force - self.fz_f)
            self.m_f += beta * (foot_moment - self.m_f)
        force = np.array([rot[j] @ self.fz_f[j] for j in range(2)])
        cop = np.zeros((2, 2))
        for j in range(2):
            if self.fz_f[j, 2] > 1e-6 * self.weight:
                cop[j] = rot[j][:2, :2] @ (self.m_f[j] / self.fz_f[j, 2])

        p, v = self.x[0:3].copy(), self.x[3:6].copy()
        sole_v = np.where(self.contact[:, None], 0.0, v + rel_v)  # a foot in contact is the filter's still foot
        com = p + c_rel
        com_v = v + vc_rel
        return Estimate(q=self._configuration(p, r.joints, orientation), q_local=q_local, rotation=self.R.copy(),
                        base_position=p, base_velocity=v, angular_velocity=omega.copy(), contact=self.contact.copy(),
                        force=force, cop=cop, soles=p + rel, sole_velocity=sole_v, com=com, com_velocity=com_v,
                        dcm=com + com_v / self.omega0)

    def _process_variance(self, dt: float) -> np.ndarray:
        """The diagonal of the process noise Q (12,) over ``dt`` [s] for the feet's contacts now:
        (1e-8, acceleration_process^2 dt, each sole's foot_process^2 dt in contact, swing_process^2 dt
        in the air), each for 3 axes; kept per (dt, contacts): a replay's ticks share a few."""
        key = (dt, bool(self.contact[0]), bool(self.contact[1]))
        q = self._process.get(key)
        if q is None:
            s = self.s
            q_feet = [s.foot_process if c else s.swing_process for c in key[1:]]
            if len(self._process) >= 16:
                self._process.clear()
            q = self._process[key] = np.repeat([1e-8, s.acceleration_process ** 2 * dt, q_feet[0] ** 2 * dt,
                                                q_feet[1] ** 2 * dt], 3)
        return q

    def _plan_index(self, t: float) -> int:
        return int(min(max(round((t - self.t0) / self.dt_plan), 0), self.sole_heights.shape[0] - 1))


def _measurement_model() -> np.ndarray:
    """H (14, 12) of the filter's state x = (base position, base velocity,
    left sole, right sole) [m, m/s]: per foot j, 7 rows: the sole from the base (base - sole =
    -kinematic sole position, 3), the base velocity (= -kinematic sole velocity of a still foot, 3)
    and the sole's height (its planned one, 1)."""
    H = np.zeros((14, 12))
    for j in range(2):
        rows = slice(7 * j, 7 * j + 3)
        H[rows, 0:3] = np.eye(3)
        H[rows, 6 + 3 * j:9 + 3 * j] = -np.eye(3)
        H[7 * j + 3:7 * j + 6, 3:6] = np.eye(3)
        H[7 * j + 6, 8 + 3 * j] = 1.0
    return H


#: the quantities whose estimation errors are reported, and their units
ERROR_QUANTITIES = {"attitude": "rad", "tilt": "rad", "base_position": "m", "base_velocity": "m/s", "com": "m",
                    "com_velocity": "m/s", "dcm": "m", "contact": "share"}


class EstimateErrors:
    """The estimate against MuJoCo's true state, tick by tick: :meth:`add`, then :meth:`summary`."""

    def __init__(self, rr, omega: float):
        self.pin, self.rr, self.omega0 = pin, rr, omega
        self.model = rr.robot.model
        self.data = self.model.createData()
        self.rows: list = []
        self.times: list = []
        self.values: list = []  # the estimate and the truth themselves, per tick (:meth:`columns`)

    def add(self, est: Estimate, q: np.ndarray, v: np.ndarray, touching: np.ndarray, t: float) -> None:
        """One tick: the estimate ``est`` against the true plan-coordinate state (q, v) and MuJoCo's
        foot contacts ``touching`` (2,) at time t."""
        pin, rr = self.pin, self.rr
        c = pin.centerOfMass(self.model, self.data, q, v).copy()
        cd = self.data.vcom[0].copy()
        if rr.planar:
            cp, sp = math.cos(q[2]), math.sin(q[2])
            R = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
            p, vw = np.array([q[0], 0.0, q[1]]), np.array([v[0], 0.0, v[1]])
        else:
            R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
            p, vw = q[:3], R @ v[:3]
        w = R @ pin.log3(R.T @ est.rotation)  # world axes
        self.times.append(t)
        # the error vectors, side by side (their norms are taken by summary, all ticks at once)
        dcm = c + cd / self.omega0
        self.rows.append(np.concatenate([w, est.base_position - p, est.base_velocity - vw, est.com - c,
                                         est.com_velocity - cd, (est.dcm - dcm)[:2],
                                         [np.count_nonzero(est.contact != touching) / touching.size]]))
        self.values.append(np.concatenate([est.base_position, p, est.base_velocity, vw, est.dcm[:2], dcm[:2],
                                           est.contact, touching, [math.hypot(w[0], w[1])]]))

    def columns(self) -> dict:
        """name -> (ticks,): the estimate against MuJoCo's state at every tick (``estimate.csv``): ``t``;
        ``est_`` and ``true_`` base position (``base_x``, ``base_y``, ``base_z``) [m], base velocity in
        world axes (``base_vx`` ...) [m/s], DCM (``dcm_x``, ``dcm_y``, c + ċ/ω with the stabilizer's
        ω) [m] and each foot's contact (``contact_left``, ``contact_right``: 1/0); ``tilt_error_rad``,
        the attitude error about the horizontal axes. A planar robot's y columns are left out."""
        values = np.asarray(self.values, dtype=float).reshape(-1, 21)
        out = {"t": np.asarray(self.times, dtype=float)}
        axes = "xz" if self.rr.planar else "xyz"
        pick = [i for i, a in enumerate("xyz") if a in axes]
        for who, at in (("est", 0), ("true", 3)):
            for i in pick:
                out[f"{who}_base_{'xyz'[i]}"] = values[:, at + i]
        for who, at in (("est", 6), ("true", 9)):
            for i in pick:
                out[f"{who}_base_v{'xyz'[i]}"] = values[:, at + i]
        for who, at in (("est", 12), ("true", 14)):
            for i in [0] if self.rr.planar else [0, 1]:
                out[f"{who}_dcm_{'xy'[i]}"] = values[:, at + i]
        for who, at in (("est", 16), ("true", 18)):
            out[f"{who}_contact_left"], out[f"{who}_contact_right"] = values[:, at], values[:, at + 1]
        out["tilt_error_rad"] = values[:, 20]
        return out

    def summary(self, until: float) -> dict:
        """name -> {"rms", "max"} over the ticks up to time ``until`` [s] (contact: the share of
        ticks and feet where the estimated contact is not MuJoCo's, as rms and max both)."""
        t = np.asarray(self.times)
        vectors = np.asarray(self.rows).reshape(-1, 18)[t <= until + 1e-9]
        # per tick: |w|, its tilt |w_xy|, then each error vector's norm (np.linalg.norm's arithmetic,
        # sqrt(v . v)), and the contact mismatch
        spans = ((0, 3), (0, 2), (3, 6), (6, 9), (9, 12), (12, 15), (15, 17))
        x = np.array([[math.sqrt(v[a:b] @ v[a:b]) for a, b in spans] + [v[17]] for v in vectors]).reshape(-1, 8)
        out = {}
        for i, (name, unit) in enumerate(ERROR_QUANTITIES.items()):
            col = x[:, i]
            if name == "contact":
                out[name] = {"unit": unit, "rms": float(np.mean(col)) if col.size else float("nan"),
                             "max": float(np.mean(col)) if col.size else float("nan")}
            else:
                out[name] = {"unit": unit, "rms": float(np.sqrt(np.mean(col ** 2))) if col.size else float("nan"),
                             "max": float(np.max(col)) if col.size else float("nan")}
        return out
