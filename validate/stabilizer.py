r"""A walking stabilizer on top of the plan, from what a robot measures: DCM feedback, ZMP control
by CoM admittance, foot damping, step adjustment (Kajita et al. 2010, "Biped walking stabilization based on linear
inverted pendulum tracking", IROS; Caron et al. 2019, "Stair climbing stabilization of the HRP-4
humanoid robot using whole-body admittance control", ICRA).

The replay's joint servo is ``tau = tau_ff + kp (q_ref - q) + kd (v_ref - qdot)``
(:mod:`walkgen.validation.replay`). The stabilizer changes only the position references:
``q_ref + dq``, at every control tick (every ``control_period``, 5 ms: 200 Hz). It reads only
the state estimator's output (:class:`walkgen.validation.estimator.Estimate`, from the robot's
encoders, IMU and foot force-torque sensors, :mod:`walkgen.validation.sensors`), never a raw
signal nor the simulator's state:

* the estimated configuration with the base at the origin (the estimated attitude, the
  encoders' joint angles): forward kinematics (Pinocchio) gives the centre of mass c and the sole
  centres s_L, s_R in world axes up to a translation, which cancels in every difference below;
* the estimated CoM velocity and sole velocities, for the DCM error's rate;
* which feet are in contact (the estimator's thresholds with hysteresis) and each foot's ground
  force and centre of pressure (the foot sensors, low-passed, in world axes);
* each sole's heading :math:`\psi_j` (its yaw about +z, from the same kinematics).

The plan gives the same quantities on its own configurations.

**Axes.** The DCM, the ZMPs (planned, desired, measured), the support box, the base offset and
the step offsets are horizontal vectors in world axes (the estimate's). A foot's own quantities
are in its sole's axes (x forward along the sole, y to its left): its centre of pressure, desired
and measured, the clip to the sole, its angles :math:`\theta_j` (roll about the sole's x, pitch
about its y), and the step adjustment's limits (along and across the stance sole). A world-axis
vector v is :math:`R(\psi_j)^T v` in sole j's axes, with :math:`R(\psi)` the rotation by
:math:`\psi` about +z (its 2 x 2 horizontal block); on a straight walk :math:`\psi_j = 0` and the
two coincide.

**Anchor.** :math:`a = w_L s_L + w_R s_R`, with :math:`w` the plan's share of the vertical
ground force on each foot at that time (1/0 in single support, moving across in double support),
so that it moves continuously from foot to foot. Horizontal components only (x for a planar
robot; x, y in 3D).

**DCM error** (:math:`\omega = \sqrt{g / h}`, h the plan's mean CoM height above the soles)::

    e = (c - a) - (c - a)_plan
    e_dot = F_v[(c_dot - a_dot) - (c - a)_plan_dot],  a_dot = sum_j (w_j s_dot_j + w_dot_j s_j)
    xi_err = e + e_dot / omega                                                       [m]

with c_dot and s_dot_j the estimator's velocities (the base's velocity cancels: sum_j w_j = 1),
w_dot and the plan's rate by central differences of the plan, and F_v a first-order low-pass of
time constant T_v (``velocity_filter``; its phase cost against what it removes:
``docs/sensors.md``).

**DCM feedback** (Englsberger, Kajita): the ZMP that drives the error back, since
:math:`\dot\xi = \omega(\xi - p)`, gives :math:`\dot\xi_{err} = \omega (1 - k_\xi)\,\xi_{err}`::

    p_d = p_plan + k_xi xi_err,   clipped to the stance soles (shrunk by ``margin``)  [m]

(the smallest world-axis box around the stance soles, each spanning :math:`|R(\psi_j)|`
(half-size - margin) about its centre).

**ZMP control by CoM admittance**: with p the ZMP measured by the foot sensors
(:math:`p = \sum_j F_{z,j} (s_j + cop_j) / \sum_j F_{z,j} - a`), the base is moved by a horizontal
offset :math:`\Delta x` that accelerates the CoM so as to move the ZMP towards :math:`p_d`
(:math:`p = c - \ddot c/\omega^2`: a ZMP behind the desired one asks the CoM back)::

    d(dx)/dt = -K_z F(p_d - p) - dx / T_c,   |dx| <= dx_max                          [m/s]

on the desired ZMP *before* it is clipped to the soles (when the ankles saturate the base keeps
moving against the push: a hip strategy); F is a first-order low-pass (T_z), and in double
support only the part beyond a dead band (``zmp_deadband``) acts: the measured ZMP jumps by
centimetres at each touchdown, which is not an error to correct.

**Foot damping** (ankle admittance, per foot j the estimator has in contact), in the sole's own
axes: its centre of pressure is driven to its planned one shifted by :math:`p_d - p_{plan}`
(clipped to the sole) by turning the foot by :math:`\theta_j` (roll, pitch about the sole's axes)::

    cop_d = clip(cop_plan + R(psi_j)^T (p_d - p_plan), -(half - margin), half - margin)
    cop   = R(psi_j)^T cop_world                                   (the measured one)
    d(theta_pitch)/dt =  K_f F_z (cop_d,x - cop_x) - theta_pitch / T_f
    d(theta_roll)/dt  = -K_f F_z (cop_d,y - cop_y) - theta_roll / T_f              [rad/s]

(cop_plan: the plan's CoP from its sole centre turned by the plan's sole heading; half: half the
sole's length along its x, half its width along its y).

(a foot turned toe-down by a positive pitch presses its toe: the CoP moves forward). A foot in
the air lets its angles decay with T_f. :math:`K_f = 1 / (\bar k_p T_{cop})`, with
:math:`\bar k_p` the mean servo stiffness of that leg's joints, so that the CoP loop has the time
constant :math:`T_{cop}` whatever the robot.

**Step adjustment** (gain k_s, ``step_adjustment``; 0 turns it off): during the swing of foot j
(the plan's contact schedule, lift-off t_0 to touchdown t_1), its horizontal offset o_j from the
plan blends (smoothstep, complete at 90 % of the swing) from its offset at lift-off to where the
DCM error will be at touchdown if the ZMP offset stays as it is::

    o_target = o_stance + clip(k_s ((xi_err - dp) exp(omega (t_1 - t)) + dp))      [m]

with dp = p_d - p_plan, at most ``step_limit`` along and across the stance sole (its axes), and
across it at most ``step_inward`` towards the stance foot (no crossing). A foot keeps its offset
while it stands.

**Swing pose** (gain k_h, ``swing_pose``; 0 turns it off): the laws above turn the robot about
its stance ankle (the stance foot's damping turns the leg over a foot that lies on the ground; the
base offset and the DCM feedback change the ankle torques, which the servo's finite stiffness turns
into a tilt), and a swing sole held relative to the base goes down by that turn times the distance
between the feet: about a millimetre on the G1, in the last part of a swing that the plan brings
within a millimetre of the ground, so the foot landed up to 35 ms early and took weight before its
time (``docs/limits.md``, touchdowns). During the plan's single support, the swing sole's height
h and tilt (roll, pitch) in the stance sole's frame (the encoders' kinematics: the stance sole lies
on the ground, so no attitude estimate enters) are driven back to the plan's::

    dz = k_h max(h_plan - h, 0),   dtheta = k_h (tilt_plan - tilt)                   [m, rad]

(the tilt about the stance sole's axes); a sole higher than planned is not pushed down (it may
be on the ground already, and pressing it would load it early). The correction is proportional
and recomputed each tick, against a servo that follows it only in part, so k_h is above 1.

**To joints** (differential inverse kinematics, Pinocchio frame Jacobians at the estimated
configuration, world-aligned axes): each leg's joints move by the least-squares solution of
:math:`J_{leg}\,\Delta q = (o_j - \Delta x, dz_j, \theta_j + d\theta_j)`: the sole moves by
:math:`o_j - \Delta x` relative to the base (the base moves by :math:`\Delta x` over feet that
stay put), by the swing pose's dz vertically (0 for a stance foot) and turns by
:math:`R(\psi_j)\,\theta_j` (plus the swing pose's turn, :math:`R(\psi_{stance})\,d\theta`):
the angles about the soles' axes turned into the Jacobians' world axes. A planar robot uses the rows (x, z, pitch), a 3D
one all six. Every other joint keeps its plan reference.

**Code.** Each law above is one method of :class:`ControlLaws`, a function of explicit inputs
that returns its output (their unit tests: ``tests/test_stabilizer_laws.py``, on synthetic sensor
inputs). :class:`Stabilizer` keeps their state and runs one tick: :meth:`Stabilizer.observe` turns
the sensors into an :class:`Observation` (kinematics relative to the feet, DCM error),
:meth:`Stabilizer.control` applies the laws to it and :meth:`Stabilizer.joint_offsets` maps the
result to the joints.

Gains: :class:`StabilizerGains`; the values were chosen on the paper biped and Talos (notes in
the repository's ``docs/notes/stabilizer.md``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np
import pinocchio as pin

from walkgen.errors import ConfigError
from walkgen.geometry import GRAVITY, rotation_z
from walkgen.inputs import finite_number
from walkgen.validation.robots import SIDE_ORDER

#: a foot whose planned share of the vertical ground force is at most this is the swing foot: the
#: shares come from the plan's sampled forces, interpolated between samples and spliced across
#: replans, so a swing foot's share is 0 only to round-off (1e-9 flipped the exact test 0.0)
SWING_SHARE = 1e-6


def in_double_support(stance: np.ndarray, w: np.ndarray) -> bool:
    """Whether the CoM admittance treats the tick as double support: not when one foot is measured
    in contact and the plan gives the other at most :data:`SWING_SHARE` of the vertical force."""
    return not (int(np.count_nonzero(stance)) == 1 and float(w.min()) <= SWING_SHARE)


@dataclass(frozen=True)
class StabilizerGains:
    """Gains of :class:`Stabilizer` (module docstring for the equations)."""

    dcm: float = 3.0  #: k_xi [-], > 1: DCM feedback gain
    com_admittance: float = 3.0  #: K_z [1/s]: CoM admittance of the ZMP error
    com_leak: float = 1.0  #: T_c [s]: the base offset returns to zero with this time constant
    com_limit: float = 0.1  #: dx_max [m]: largest base offset
    cop_time: float = 0.02  #: T_cop [s]: time constant of the foot-damping CoP loop
    foot_leak: float = 0.5  #: T_f [s]: the foot angles return to zero with this time constant
    foot_limit: float = 0.15  #: [rad] largest foot angle
    velocity_filter: float = 0.01  #: T_v [s]: low-pass of the DCM error's rate (0: none)
    zmp_filter: float = 0.005  #: T_z [s]: low-pass of the ZMP error the CoM admittance acts on
    #: [m] in double support the CoM admittance acts only on the ZMP error beyond this (the
    #: touchdowns' transients are not errors to correct)
    zmp_deadband: float = 0.04
    margin: float = 0.01  #: [m] the desired CoP stays this far inside the sole edges
    control_period: float = 0.005  #: [s] the stabilizer runs every this long (rounded to simulation steps)
    step_adjustment: float = 0.5  #: k_s [-]: share of the predicted DCM error the swing foot steps by (0: off)
    step_limit: float = 0.15  #: [m] largest step adjustment along each axis
    step_inward: float = 0.02  #: [m] largest step adjustment towards the stance foot, sideways (3D)
    #: k_h [-]: share of the swing sole's height and tilt error from the stance sole (against the
    #: plan's) the swing leg corrects (0: off)
    swing_pose: float = 3.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not finite_number(value):
                raise ConfigError(f"stabilizer gain {f.name!r} must be a number, got {value!r}")
            if value < 0 or (value == 0 and f.name in ("com_leak", "cop_time", "foot_leak",
                                                           "control_period", "zmp_filter")):
                raise ConfigError(f"stabilizer gain {f.name!r} must be {'positive' if value == 0 else 'non-negative'}, "
                                  f"got {value!r}")
        if self.dcm < 1.0:
            raise ConfigError(f"stabilizer gain 'dcm' must be at least 1 (below 1 the DCM error grows), "
                              f"got {self.dcm!r}")

    @classmethod
    def from_dict(cls, data: dict) -> StabilizerGains:
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names, key=str)  # (keys of mixed kinds: 1 and 'x')
        if unknown:
            raise ConfigError(f"unknown stabilizer gain {', '.join(map(repr, unknown))}; the gains are "
                              f"{', '.join(sorted(names))}")
        return cls(**data)

    def to_dict(self) -> dict:
        return asdict(self)


class ControlLaws:
    r"""The stabilizer's control laws (module docstring), each a function of explicit inputs that
    returns its output; nothing here keeps state (:class:`Stabilizer` does, and calls them once per
    tick). Horizontal vectors have ``dim`` components: x for a planar robot, (x, y) in 3D.

    ``omega`` [1/s]: the LIP's :math:`\omega = \sqrt{g / h}`; ``half`` (dim,) [m]: half the sole's
    length (and width).
    """

    def __init__(self, gains: StabilizerGains, omega: float, dim: int, half: np.ndarray):
        self.gains, self.omega, self.dim = gains, omega, dim
        self.half = np.asarray(half, dtype=float)[:dim]
        self._axes: dict = {}  # heading [rad] -> sole_axes: a tick asks for the same two headings often
        self._reaches: dict = {}  # heading [rad] -> _reach

    # ------------------------------------------------------------------ DCM
    def dcm_error(self, err: np.ndarray, err_rate: np.ndarray, rate: np.ndarray | None,
                  dt: float) -> tuple[np.ndarray, np.ndarray]:
        r"""The DCM error and the filtered rate of the CoM error: ``(xi_err, rate)`` [m, m/s].

        ``err`` = (c - a) - (c - a)_plan now, ``err_rate`` its rate from the state estimate,
        ``rate`` the last filtered rate (None: first tick, the filter starts at ``err_rate``); a
        first-order low-pass (T_v = ``velocity_filter``; 0: none)::

            rate <- rate + dt / (T_v + dt) (err_rate - rate)
            xi_err = err + rate / omega
        """
        if rate is None:
            rate = np.array(err_rate, dtype=float)
        elif dt > 0:
            alpha = dt / (self.gains.velocity_filter + dt)
            rate = rate + alpha * (err_rate - rate)
        return err + rate / self.omega, rate

    def dcm_feedback(self, p_plan: np.ndarray, xi_err: np.ndarray) -> np.ndarray:
        r"""The desired ZMP ``p_d = p_plan + k_xi xi_err`` [m] (before it is clipped to the soles).

        On the LIP :math:`\dot\xi = \omega(\xi - p)` it gives
        :math:`\dot\xi_{err} = \omega (1 - k_\xi)\,\xi_{err}`: the error decays with the rate
        :math:`\omega (k_\xi - 1)`.
        """
        return p_plan + self.gains.dcm * xi_err

    def sole_axes(self, yaw: float) -> np.ndarray:
        """(dim, dim): the columns are a sole's own horizontal axes (x forward along the sole, y to
        its left) in world axes, for the sole's heading ``yaw`` [rad] about +z; a vector in world axes
        is ``axes.T @ v`` in the sole's. The identity for a planar robot."""
        if self.dim == 1:
            return np.eye(1)
        yaw = float(yaw)
        axes = self._axes.get(yaw)
        if axes is None:
            if len(self._axes) >= 8:  # the last few headings only
                self._axes.clear()
            axes = self._axes[yaw] = rotation_z(yaw)[:2, :2]
            axes.flags.writeable = False  # shared by every caller of this heading
        return axes

    def _reach(self, yaw: float) -> np.ndarray:
        """(dim,) [m]: how far a sole of heading ``yaw`` [rad], shrunk by ``margin``, spans from its
        centre along the world axes, ``|R(yaw)| (half - margin)`` (kept per heading, as its axes)."""
        yaw = float(yaw)
        reach = self._reaches.get(yaw)
        if reach is None:
            if len(self._reaches) >= 8:
                self._reaches.clear()
            reach = self._reaches[yaw] = np.abs(self.sole_axes(yaw)) @ (self.half - self.gains.margin)
        return reach

    def support(self, rel_stance: np.ndarray, yaw_stance=None) -> tuple[np.ndarray, np.ndarray]:
        """The box (lo, hi) (dim,) [m] in world axes the desired ZMP is clipped to: the smallest
        one around the stance soles (their centres ``rel_stance`` (n, dim), from the anchor, their
        headings ``yaw_stance`` (n,) [rad], None: 0), each shrunk by ``margin`` in its own axes: a
        sole turned by psi spans ``|R(psi)| (half - margin)`` about its centre in world axes."""
        yaws = np.zeros(len(rel_stance)) if yaw_stance is None else np.asarray(yaw_stance, dtype=float)
        reach = np.array([self._reach(y) for y in yaws])
        return (rel_stance - reach).min(axis=0), (rel_stance + reach).max(axis=0)

    @staticmethod
    def measured_zmp(fz: np.ndarray, rel: np.ndarray, cop: np.ndarray) -> np.ndarray:
        r"""The ZMP of the stance feet's sensors [m], from the anchor:
        :math:`p = \sum_j F_{z,j} (s_j + cop_j) / \sum_j F_{z,j}` (``fz`` (n,), sole centres
        ``rel`` and centres of pressure in each foot ``cop``, (n, dim))."""
        return (fz @ (rel + cop)) / fz.sum()

    # ------------------------------------------------------------------ CoM admittance
    def zmp_error_filter(self, filtered: np.ndarray, zmp_err: np.ndarray, dt: float) -> np.ndarray:
        """The ZMP error ``p_d - p`` (``zmp_err``) low-passed: ``filtered`` after ``dt`` of a first-order
        filter of time constant T_z (``zmp_filter``)::

            F <- F + dt / (T_z + dt) (zmp_err - F)
        """
        if dt > 0:
            filtered = filtered + dt / (self.gains.zmp_filter + dt) * (zmp_err - filtered)
        return filtered

    def deadband(self, zmp_err: np.ndarray, double_support: bool) -> np.ndarray:
        """The ZMP error the CoM admittance acts on: all of it in single support, in double support
        only its part beyond ``zmp_deadband`` (b): ``sign(e) max(|e| - b, 0)``."""
        if not double_support:
            return zmp_err
        return np.sign(zmp_err) * np.maximum(np.abs(zmp_err) - self.gains.zmp_deadband, 0.0)

    def com_admittance(self, dx: np.ndarray, acting: np.ndarray | None, dt: float) -> np.ndarray:
        r"""The base offset after ``dt`` (explicit Euler), clipped to ``com_limit`` [m]::

            d(dx)/dt = -K_z acting - dx / T_c

        (a desired ZMP ahead of the measured one, ``acting`` > 0, moves the base back: accelerating
        the CoM backward moves the ZMP forward, :math:`p = c - \ddot c / \omega^2`). ``acting``
        None (no foot on the ground): the offset only returns to zero, ``d(dx)/dt = -dx / T_c``.
        Steady state under a constant error: ``dx = -K_z T_c acting``, reached with time constant T_c.
        """
        g = self.gains
        if acting is None:
            dx = dx - dt * dx / g.com_leak
        else:
            dx = dx + dt * (-g.com_admittance * acting - dx / g.com_leak)
        return np.clip(dx, -g.com_limit, g.com_limit)

    # ------------------------------------------------------------------ foot damping
    def desired_cop(self, cop_plan: np.ndarray, dp: np.ndarray, yaw: float = 0.0) -> np.ndarray:
        """A foot's desired centre of pressure [m] from its sole centre, in the sole's own axes: its
        planned one ``cop_plan`` (sole axes) shifted by the desired ZMP's offset ``dp = p_d - p_plan``
        (world axes, turned into the sole's by its heading ``yaw`` [rad]), clipped to the sole shrunk by
        ``margin`` (half its length along its x, half its width along its y)::

            cop_d = clip(cop_plan + R(yaw)^T dp, -(half - margin), half - margin)
        """
        g = self.gains
        shift = self.sole_axes(yaw).T @ dp
        return np.clip(cop_plan + shift, -self.half + g.margin, self.half - g.margin)

    def foot_damping(self, theta: np.ndarray, fz: float | None, cop_d: np.ndarray, cop: np.ndarray,
                     k_f: float, dt: float) -> np.ndarray:
        """A foot's angles (roll, pitch) [rad] about its sole's own axes after ``dt``, clipped to
        ``foot_limit``; ``cop_d`` and ``cop`` are in the sole's own axes too (:meth:`desired_cop`, and the
        measured one turned by the sole's heading: :meth:`Stabilizer.control`)::

            d(theta_pitch)/dt =  K_f F_z (cop_d,x - cop_x) - theta_pitch / T_f
            d(theta_roll)/dt  = -K_f F_z (cop_d,y - cop_y) - theta_roll / T_f     (3D only)

        (a positive pitch turns the foot toe-down: its CoP moves forward; a positive roll lifts its
        left edge: its CoP moves right). ``fz`` None (the foot in the air): the angles only decay,
        ``d(theta)/dt = -theta / T_f``. On a foot whose CoP moves by ``kp theta / F_z`` (an ankle of
        stiffness kp), ``K_f = 1 / (kp T_cop)`` closes the CoP loop with the time constant
        ``T_cop T_f / (T_cop + T_f)``.
        """
        g = self.gains
        if fz is None:
            theta = theta - dt * theta / g.foot_leak
        else:
            e = fz * (cop_d - cop)
            theta = theta.copy()
            theta[1] = theta[1] + dt * (k_f * e[0] - theta[1] / g.foot_leak)
            if self.dim == 2:
                theta[0] = theta[0] + dt * (-k_f * e[1] - theta[0] / g.foot_leak)
        return np.clip(theta, -g.foot_limit, g.foot_limit)

    # ------------------------------------------------------------------ step adjustment
    def step_adjustment(self, xi_err: np.ndarray, dp: np.ndarray, time_left: float, side: int,
                        yaw: float = 0.0) -> np.ndarray:
        """How far [m] the swing foot ``side`` (0 left, 1 right) should land from where the stance
        foot's offset puts it: the DCM error predicted at touchdown, ``time_left`` [s] from now,
        if the ZMP offset ``dp = p_d - p_plan`` stays as it is, times k_s::

            xi_td = (xi_err - dp) exp(omega max(time_left, 0)) + dp
            step = clip(k_s xi_td, -step_limit, step_limit)

        and sideways (3D) at most ``step_inward`` towards the stance foot (the left foot's inward
        is -y, the right's +y): no crossing. ``xi_err`` and ``dp`` are in world axes, and so is the
        step returned; the limits act in the stance sole's own axes (its heading ``yaw`` [rad]: along
        it and across it).
        """
        g = self.gains
        axes = self.sole_axes(yaw)
        xi_td = axes.T @ ((xi_err - dp) * math.exp(self.omega * max(time_left, 0.0)) + dp)
        step = np.clip(g.step_adjustment * xi_td, -g.step_limit, g.step_limit)
        if self.dim == 2:  # not across the stance foot: at most step_inward towards it
            inward = -1.0 if side == 0 else 1.0
            step[1] = min(step[1] * inward, g.step_inward) * inward
        return axes @ step

    def sole_turn(self, yaw: float, turn: np.ndarray) -> np.ndarray:
        """A turn (roll, pitch) [rad] about the own axes of a sole of heading ``yaw`` [rad], in world
        axes (the rows the legs' Jacobians are taken in, :meth:`Stabilizer.joint_offsets`):
        ``R(yaw) (roll, pitch)`` (a small turn's axis, horizontal part)."""
        if self.dim == 1:
            return np.asarray(turn, dtype=float)
        return self.sole_axes(yaw) @ turn

    def swing_pose(self, height_plan: float, height: float, tilt_plan: np.ndarray,
                   tilt: np.ndarray) -> tuple[float, np.ndarray]:
        r"""The swing sole's vertical move [m] and turn (roll, pitch, about the stance sole's own
        axes) [rad] relative to the base that give it back its planned pose relative to the stance
        sole: ``height`` = z_swing - z_stance and ``tilt`` = its (roll, pitch) in the stance sole's
        frame, from the estimate; ``*_plan`` the plan's::

            dz = k_h (height_plan - height),   dtheta = k_h (tilt_plan - tilt)

        (the stance foot is on the ground: whatever turns the robot about it, the stance foot's
        damping, the base's offset, the servo's compliance under the stabilizer's ankle torques,
        carries a swing sole held relative to the base down by the turn times the distance between
        the feet, millimetres in the last part of a swing the plan brings within millimetres of the
        ground).
        """
        k = self.gains.swing_pose
        return k * max(height_plan - height, 0.0), k * (np.asarray(tilt_plan) - np.asarray(tilt))

    @staticmethod
    def swing_offset(lift: np.ndarray, target: np.ndarray, t: float, t0: float, t1: float) -> np.ndarray:
        """The swing foot's offset at t [s] in its swing [t0, t1): from ``lift`` (its offset at
        lift-off) to ``target`` along a smoothstep ``3 s^2 - 2 s^3``, s = (t - t0) / (0.9 (t1 - t0))
        capped at 1 (there at 90 % of the swing)."""
        tau = min((t - t0) / max(t1 - t0, 1e-9) / 0.9, 1.0)
        beta = tau * tau * (3.0 - 2.0 * tau)
        return lift + beta * (target - lift)


@dataclass
class Observation:
    """What one tick's control laws read, from the sensors (:meth:`Stabilizer.observe`), relative to
    the feet: no position in the world."""

    q: np.ndarray  #: (nq,) the estimated configuration: base at the origin (Pinocchio order)
    rel: np.ndarray  #: (2, dim) sole centres from the anchor [m]
    xi_err: np.ndarray  #: (dim,) DCM error [m]
    fz: np.ndarray  #: (2,) vertical ground force on each foot [N]
    cop: np.ndarray  #: (2, dim) centre of pressure in each foot, from its sole centre, world axes [m]
    stance: np.ndarray  #: (2,) bool: the foot is in contact (the estimator's)
    #: (2, 3) each sole's height [m] and (roll, pitch) [rad] in world axes (the estimated attitude);
    #: None: not observed (the swing-pose correction then does nothing)
    sole_pose: np.ndarray | None = None
    #: (2,) each sole's heading [rad] about +z in the estimate's world axes (the axes of ``rel``,
    #: ``xi_err`` and ``cop``); None: 0 (a planar robot's)
    yaw: np.ndarray | None = None


def _anchor(w: np.ndarray, soles: np.ndarray) -> np.ndarray:
    """The anchor a = w_l p_l + w_r p_r (..., 3) [m] of the soles (..., 2, 3) with weights w (..., 2),
    one instant or many (the same operations)."""
    return w[..., 0, None] * soles[..., 0, :] + w[..., 1, None] * soles[..., 1, :]


class Stabilizer:
    """The stabilizer of one replay (module docstring): built on the plan's reference, then
    :meth:`update` once per control tick: :meth:`observe` the sensors, then the
    :class:`ControlLaws` (:meth:`control`)."""

    def __init__(self, ref, kp: np.ndarray, gains: StabilizerGains | None = None):
        self.gains = gains or StabilizerGains()
        self.rr = rr = ref.robot
        robot = rr.robot
        self.model = robot.model
        self.data = self.model.createData()
        self.pin = pin
        self.dim = 1 if rr.planar else 2
        self.n_root_v = 3 if rr.planar else 6
        self.sole_ids = [self.model.getFrameId(robot.sole_frames[s]) for s in SIDE_ORDER]
        self.half = np.array([robot.sole_length / 2, robot.sole_width / 2])
        self.rows = np.array([0, 2, 4]) if rr.planar else np.arange(6)
        self.v_index = np.asarray(rr.v_index)
        # each leg's actuated dofs (Pinocchio v indices): joints supporting its sole frame
        self.leg_dofs = []
        self.k_f = np.zeros(2)
        for j, fid in enumerate(self.sole_ids):
            joint = self.model.frames[fid].parentJoint
            dofs = []
            for jid in self.model.supports[joint]:
                if jid == 0:
                    continue
                iv, nv = self.model.joints[jid].idx_v, self.model.joints[jid].nv
                dofs.extend(i for i in range(iv, iv + nv) if i >= self.n_root_v)
            self.leg_dofs.append(np.array(dofs, dtype=int))
            act = [int(np.nonzero(self.v_index == i)[0][0]) for i in dofs]
            self.k_f[j] = 1.0 / (float(np.mean(kp[act])) * self.gains.cop_time)
        self._leg_block = [np.ix_(self.rows, cols) for cols in self.leg_dofs]  # each leg's block of J
        self.weight = float(pin.computeTotalMass(self.model)) * GRAVITY
        self._plan(ref)
        self.laws = ControlLaws(self.gains, self.omega, self.dim, self.half)
        self.dx = np.zeros(self.dim)
        self.zmp_err = np.zeros(self.dim)  # filtered p_d - p
        self.theta = np.zeros((2, 2))  # per foot (roll, pitch)
        self.offset = np.zeros((2, self.dim))  # per foot, horizontal placement offset from the plan
        self.offset_lift = np.zeros((2, self.dim))
        self.swinging = [False, False]
        self.peaks = {"dcm_error_m": 0.0, "base_offset_m": 0.0, "foot_angle_rad": 0.0, "step_adjustment_m": 0.0}
        self.r_dot = None  # the filtered rate of the CoM error (None before the first tick)
        self.t_prev = None

    # ------------------------------------------------------------------ the plan's side
    def _sole_pose(self) -> np.ndarray:
        """(2, 3): each sole's height [m] and (roll, pitch) [rad] in the other sole's frame, from the
        last forward kinematics (the stance sole lies on the ground: no attitude in it)."""
        pin = self.pin
        placements = [self.data.oMf[fid] for fid in self.sole_ids]
        out = np.zeros((2, 3))
        for j in range(2):
            m = placements[1 - j].actInv(placements[j])
            out[j, 0] = m.translation[2]
            out[j, 1:] = pin.rpy.matrixToRpy(m.rotation)[:2]
        return out

    def _sole_yaw(self) -> np.ndarray:
        """(2,): each sole's heading [rad] about +z, from the last forward kinematics (0 for a planar
        robot)."""
        if self.dim == 1:
            return np.zeros(2)
        rotations = [self.data.oMf[f].rotation for f in self.sole_ids]
        return np.array([math.atan2(R[1, 0], R[0, 0]) for R in rotations])

    def _relative(self, q: np.ndarray, w: np.ndarray):
        """Horizontal (c - a, soles - a (2, dim)), and c, soles (2, 3) of configuration q with anchor
        weights w."""
        dim = self.dim
        c, soles = self._kinematics(q)
        a = _anchor(w, soles)
        return (c - a)[:dim].copy(), (soles - a)[:, :dim].copy(), c, soles

    def _kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(c (3,), soles (2, 3)) [m] of configuration q; leaves the frames placed (:meth:`_sole_pose`)."""
        c = self.pin.centerOfMass(self.model, self.data, q)
        self.pin.updateFramePlacements(self.model, self.data)
        return c, np.array([self.data.oMf[i].translation for i in self.sole_ids])

    def _plan(self, ref) -> None:
        T = ref.t.size
        fz = ref.grf[:, :, 2]
        total = fz.sum(axis=1)
        w = np.where(total[:, None] > 0, fz / np.where(total > 0, total, 1.0)[:, None], 0.5)
        # the plan's kinematics sample by sample (Pinocchio), the rest for all samples at once
        com, soles = np.zeros((T, 3)), np.zeros((T, 2, 3))
        self.sole_pose_plan = np.zeros((T, 2, 3))
        yaw = np.zeros((T, 2))
        for k in range(T):
            com[k], soles[k] = self._kinematics(ref.q[k])
            self.sole_pose_plan[k] = self._sole_pose()
            yaw[k] = self._sole_yaw()
        r = (com - _anchor(w, soles))[:, :self.dim]
        # w . soles as stacked matmuls: the rounding of each sample's own product
        p = ref.zmp[:, :self.dim] - (w[:, None, :] @ soles)[:, 0, :self.dim]
        heights = com[:, 2] - (w[:, None, :] @ soles[:, :, 2:3])[:, 0, 0]
        offset = np.where(np.isfinite(ref.grf_point[:, :, :2]), ref.grf_point[:, :, :2] - ref.sole[:, :, :2], 0.0)
        if self.dim == 2:  # each foot's planned CoP in its planned sole's own axes: R(psi)^T offset
            offset = np.einsum("tjab,tja->tjb", rotation_z(yaw)[..., :2, :2], offset)
        self.t0, self.dt, self.T = float(ref.t[0]), ref.dt, T
        self.w, self.r_plan, self.p_plan, self.cop_plan = w, r, p, offset
        self.w_dot = np.gradient(w, ref.dt, axis=0)  # [1/s]
        self.r_plan_dot = np.gradient(r, ref.dt, axis=0)  # [m/s]
        # every planned quantity a tick interpolates, side by side: one interpolation per tick (_plan_at)
        parts = {"w": self.w, "r": self.r_plan, "w_dot": self.w_dot, "r_dot": self.r_plan_dot, "p": self.p_plan,
                 "cop": self.cop_plan, "sole_pose": self.sole_pose_plan}
        self._table = np.concatenate([x.reshape(T, -1) for x in parts.values()], axis=1)
        ends = np.cumsum([x[0].size for x in parts.values()])
        self._columns = {name: (slice(end - x[0].size, end), x.shape[1:])
                         for (name, x), end in zip(parts.items(), ends)}
        self.omega = math.sqrt(GRAVITY / float(np.mean(heights)))
        # each foot's planned swings: [lift-off, touchdown) times [s]
        self.swings = []
        for j in range(2):
            air = ~ref.contact[:, j]
            edges = np.flatnonzero(np.diff(np.concatenate([[0], air.astype(int), [0]])))
            self.swings.append([(float(ref.t[max(a - 1, 0)]), float(ref.t[min(b, T - 1)]))
                                for a, b in zip(edges[::2], edges[1::2])])

    def follow(self, ref) -> None:
        """Track ``ref`` from now on (a replanned walk spliced onto the last one, on the same grid:
        :mod:`walkgen.validation.replanning`); the laws' state (base offset, foot angles, step
        offsets, filters) carries over."""
        self._plan(ref)
        self.laws = ControlLaws(self.gains, self.omega, self.dim, self.half)

    def _at(self, x: np.ndarray, t: float) -> np.ndarray:
        """The plan's samples ``x`` (T, ...) at t [s], linearly interpolated (held outside the plan)."""
        s = min(max((t - self.t0) / self.dt, 0.0), self.T - 1.0)
        k = min(int(s), self.T - 2)
        f = s - k
        return (1 - f) * x[k] + f * x[k + 1]

    def _plan_at(self, t: float) -> dict:
        """name -> the planned quantity at t [s] (:meth:`_at` of each): ``w`` (2,) anchor weights,
        ``r`` (dim,) c - a [m], ``w_dot`` (2,) [1/s], ``r_dot`` (dim,) [m/s], ``p`` (dim,) ZMP from
        the anchor [m], ``cop`` (2, dim) each foot's CoP in its sole's axes [m], ``sole_pose``
        (2, 3) (:meth:`_sole_pose`)."""
        row = self._at(self._table, t)
        return {name: row[cols].reshape(shape) for name, (cols, shape) in self._columns.items()}

    def _swing(self, j: int, t: float):
        for t0, t1 in self.swings[j]:
            if t0 <= t < t1:
                return t0, t1
        return None

    # ------------------------------------------------------------------ one tick
    def update(self, est, t: float) -> np.ndarray:
        """The position-reference offsets dq (nu,) [rad] of the actuated joints at time t [s], from
        the state estimate ``est`` (:class:`~walkgen.validation.estimator.Estimate`)."""
        dt = 0.0 if self.t_prev is None else t - self.t_prev
        self.t_prev = t
        return self.control(self.observe(est, t, dt), t, dt)

    def observe(self, est, t: float, dt: float) -> Observation:
        """The tick's :class:`Observation` from the state estimate ``est`` at t [s], ``dt`` [s] after
        the last tick: the kinematics of the estimated configuration (base at the origin), the DCM
        error from the estimated CoM and sole velocities, the contacts and foot forces."""
        q = est.q_local
        plan = self._plan_at(t)
        w = plan["w"]
        r, rel, _, soles = self._relative(q, w)
        err = r - plan["r"]
        a_dot = w @ est.sole_velocity + plan["w_dot"] @ soles
        err_rate = (est.com_velocity - a_dot)[:self.dim] - plan["r_dot"]
        xi_err, self.r_dot = self.laws.dcm_error(err, err_rate, self.r_dot, dt)
        return Observation(q=q, rel=rel, xi_err=xi_err, fz=est.force[:, 2].copy(), cop=est.cop[:, :self.dim],
                           stance=np.asarray(est.contact, dtype=bool), sole_pose=self._sole_pose(),
                           yaw=self._sole_yaw())

    def control(self, o: Observation, t: float, dt: float) -> np.ndarray:
        """The control laws on the observation ``o`` at t [s], ``dt`` [s] after the last tick; the
        joints' position-reference offsets dq (nu,) [rad]."""
        laws, stance = self.laws, o.stance
        yaw = np.zeros(2) if o.yaw is None else np.asarray(o.yaw, dtype=float)
        plan = self._plan_at(t)
        w = plan["w"]
        swings = [self._swing(j, t) for j in range(2)]  # each foot's planned swing now (None: it stands)
        # DCM feedback and CoM admittance
        p_plan = plan["p"]
        p_d = laws.dcm_feedback(p_plan, o.xi_err)
        if stance.any():
            lo, hi = laws.support(o.rel[stance], yaw[stance])
            p_meas = laws.measured_zmp(o.fz[stance], o.rel[stance], o.cop[stance])
            self.zmp_err = laws.zmp_error_filter(self.zmp_err, p_d - p_meas, dt)
            double_support = in_double_support(stance, w)
            self.dx = laws.com_admittance(self.dx, laws.deadband(self.zmp_err, double_support), dt)
            p_d = np.clip(p_d, lo, hi)
        else:
            self.dx = laws.com_admittance(self.dx, None, dt)
        dp = p_d - p_plan

        # foot damping, each foot in its sole's own axes
        cop_plan = plan["cop"]
        for j in range(2):
            cop_d = laws.desired_cop(cop_plan[j, :self.dim], dp, yaw[j]) if stance[j] else None
            cop = laws.sole_axes(yaw[j]).T @ o.cop[j]
            self.theta[j] = laws.foot_damping(self.theta[j], o.fz[j] if stance[j] else None, cop_d, cop,
                                              self.k_f[j], dt)

        # step adjustment: the swing foot lands where the DCM error will be at touchdown
        for j in range(2):
            swing = swings[j] if self.gains.step_adjustment > 0 else None
            if swing is None:
                self.swinging[j] = False
                continue
            t0, t1 = swing
            if not self.swinging[j]:
                self.swinging[j] = True
                self.offset_lift[j] = self.offset[j]
            target = self.offset[1 - j] + laws.step_adjustment(o.xi_err, dp, t1 - t, j, yaw[1 - j])
            self.offset[j] = laws.swing_offset(self.offset_lift[j], target, t, t0, t1)

        # swing pose: the swing sole keeps its planned height and tilt relative to the stance sole
        # (turns in world axes: the foot angles about each sole's axes, the tilt about the stance sole's)
        lifts = np.zeros(2)
        turns = np.array([laws.sole_turn(yaw[j], self.theta[j]) for j in range(2)])
        swinging = [swing is not None for swing in swings]
        if o.sole_pose is not None and self.gains.swing_pose > 0 and sum(swinging) == 1:
            j = swinging.index(True)
            pose = plan["sole_pose"]
            lifts[j], tilt = laws.swing_pose(pose[j, 0], o.sole_pose[j, 0], pose[j, 1:], o.sole_pose[j, 1:])
            turns[j] = turns[j] + laws.sole_turn(yaw[1 - j], tilt)

        self._track(o.xi_err)
        return self.joint_offsets(o.q, self.offset - self.dx, turns, lifts)

    def joint_offsets(self, q: np.ndarray, sole_moves: np.ndarray, turns: np.ndarray,
                      lifts: np.ndarray | None = None) -> np.ndarray:
        r"""The actuated joints' offsets dq (nu,) [rad] that move each sole (2, dim) [m] horizontally
        relative to the base, lift it by ``lifts`` (2,) [m] (None: keep its height), and turn it by
        (roll, pitch) (2, 2) [rad]: per leg the least-squares solution of
        :math:`J_{leg}\,\Delta q = (move, lift, turn)` (its frame Jacobian at ``q``, world-aligned
        axes; a planar robot's rows x, z, pitch)."""
        pin, dim = self.pin, self.dim
        pin.computeJointJacobians(self.model, self.data, q)
        target = np.zeros((2, 6))
        target[:, :dim] = sole_moves
        target[:, 3:5] = turns
        if lifts is not None:
            target[:, 2] = lifts
        rhs = target[:, self.rows]
        # a leg's least squares (not np.linalg.solve on the square legs, which is 3x cheaper: its
        # round-off, 1e-17 rad, changed a noisy Talos walk's CoP RMS by 0.01 mm)
        solutions = [np.linalg.lstsq(pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
                                     [self._leg_block[j]], rhs[j], rcond=None)[0]
                     for j, fid in enumerate(self.sole_ids)]
        dv = np.zeros(self.model.nv)
        for dofs, sol in zip(self.leg_dofs, solutions):
            dv[dofs] += sol
        return dv[self.v_index]

    def _track(self, xi_err: np.ndarray) -> None:
        """Keep the largest magnitudes of the tick (:meth:`effort`)."""
        peaks = self.peaks
        for key, x in (("dcm_error_m", xi_err), ("base_offset_m", self.dx), ("foot_angle_rad", self.theta),
                       ("step_adjustment_m", self.offset)):
            peaks[key] = max(peaks[key], *map(abs, np.ravel(x).tolist()))

    def effort(self) -> dict:
        """How hard it worked: the largest magnitudes of the DCM error [m], the base offset [m], the
        foot angles [rad] and the step adjustments [m] (any axis) over the replay, until now."""
        return dict(self.peaks)
