"""Gait references: footstep timeline, desired ZMP and every prescribed (driving) motion.

All references are functions of time returning value, first and second derivative, evaluated
analytically (the paper's driving constraints, eq. (9), with their derivatives for eqs. (11)-(13)).

Timeline of a walk of N steps (``first`` = the foot that swings first)::

    stand | DS transfer | SS 1 | DS | SS 2 | ... | SS N | DS transfer | stand

Footprints are ``step_length`` apart: step 1 puts the first foot one step ahead, steps 2..N-1
move the rear foot two step lengths (a stride), step N brings the rear foot alongside.
The desired ZMP sits at the stance sole's centre in single support, at the midpoint of the
feet while standing, and moves between them across each double support by a quintic
smoothstep (C2). Swing feet follow a septic smoothstep forward and a plateau upward (see
:data:`SWING_FORWARD`), both C3:
velocity, acceleration and jerk vanish at lift-off and touch-down, so the feet's accelerations
are continuous and finite differences of the sampled plan converge at second order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from walkgen.planner.walk import WalkDescription

OTHER = {"left": "right", "right": "left"}


def smoothstep(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic 10t^3 - 15t^4 + 6t^5 on [0, 1], clamped outside; returns s, ds/dtau, d2s/dtau2."""
    t = np.clip(tau, 0.0, 1.0)
    inside = (tau > 0.0) & (tau < 1.0)
    s = t**3 * (10 - 15 * t + 6 * t**2)
    ds = np.where(inside, 30 * t**2 * (1 - t) ** 2, 0.0)
    dds = np.where(inside, 60 * t * (1 - t) * (1 - 2 * t), 0.0)
    return s, ds, dds


def smoothstep7(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Septic 35t^4 - 84t^5 + 70t^6 - 20t^7 on [0, 1]: velocity, acceleration and jerk vanish at both ends."""
    t = np.clip(tau, 0.0, 1.0)
    inside = (tau > 0.0) & (tau < 1.0)
    s = t**4 * (35 - 84 * t + 70 * t**2 - 20 * t**3)
    ds = np.where(inside, 140 * t**3 * (1 - t) ** 3, 0.0)
    dds = np.where(inside, 420 * t**2 * (1 - t) ** 2 * (1 - 2 * t), 0.0)
    return s, ds, dds


def warp(profile, kappa: float):
    """Compose ``profile`` with the time warp w(t) = t + kappa t (1 - t), ``|kappa| < 1``.

    w is monotone with w(0) = 0, w(1) = 1, so the end conditions of ``profile`` are kept;
    kappa > 0 runs the profile early (fast start, slow finish), kappa < 0 late.
    """

    def warped(tau: np.ndarray):
        tau = np.asarray(tau, dtype=float)
        w = tau + kappa * tau * (1 - tau)
        dw = 1 + kappa * (1 - 2 * tau)
        s, ds, dds = profile(np.where((tau > 0) & (tau < 1), w, tau))
        return s, ds * dw, dds * dw**2 - 2 * kappa * ds

    return warped


def plateau(ramp: float):
    """Rise over [0, ramp] and fall over [1 - ramp, 1] by :func:`smoothstep7`, 1 in between.

    C3 everywhere (septic ramps join the plateau with zero velocity, acceleration and jerk).
    """
    if not 0 < ramp <= 0.5:
        raise ValueError(f"ramp must be in (0, 0.5], got {ramp}")

    def profile(tau: np.ndarray):
        tau = np.asarray(tau, dtype=float)
        up, down = smoothstep7(tau / ramp), smoothstep7((1 - tau) / ramp)
        rising = tau < 0.5
        return (np.minimum(up[0], down[0]), np.where(rising, up[1] / ramp, -down[1] / ramp),
                np.where(rising, up[2] / ramp**2, down[2] / ramp**2))

    return profile


#: Swing-foot profiles: lift off, carry, set down. The foot rises over the first 35 % of the
#: swing, is carried at full lift, and comes down over the last 35 %; it moves forward a little
#: early (time warp 0.1), so it is nearly over its footprint before it comes down (41 mm up with
#: 30 mm to go, 17 mm with 6 mm). A single bump instead skims the floor before touch-down (3 mm
#: up with 77 mm to go) and the MuJoCo replay trips on it. Shorter ramps keep the swing knee more
#: bent but need more hip torque (ramp 0.25: 161 N m; 0.35: 106 N m; 0.5: 95 N m, on the paper's
#: robot); this one keeps the knee at >= 0.28 rad.
SWING_FORWARD = warp(smoothstep7, 0.1)
SWING_LIFT = plateau(0.35)


@dataclass(frozen=True)
class Phase:
    """One interval of the timeline."""

    kind: str  #: "stand", "double" or "single"
    t0: float  #: [s]
    t1: float  #: [s]
    stance: tuple  #: sides on the ground
    step: int = 0  #: 1-based step index for single support (and the DS that precedes it), else 0
    swing: str | None = None  #: swinging side in single support
    swing_from: np.ndarray | None = None  #: sole centre at lift-off (x, y) [m]
    swing_to: np.ndarray | None = None  #: sole centre at touch-down (x, y) [m]
    zmp_from: np.ndarray | None = None  #: desired ZMP (x, y) at t0 [m]
    zmp_to: np.ndarray | None = None  #: desired ZMP (x, y) at t1 [m]

    @property
    def duration(self) -> float:
        return self.t1 - self.t0


@dataclass(frozen=True)
class Trajectory:
    """Samples of a vector reference: value, first and second time derivative, each (T, dim)."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


class GaitReference:
    """Every reference of a walk as a function of time (vectorised over ``t``)."""

    def __init__(self, walk: WalkDescription, foot_lateral: dict | None = None):
        self.walk = walk
        self.foot_lateral = foot_lateral or {"left": 0.0, "right": 0.0}
        self.phases: list[Phase] = []
        self.footprints: list[tuple[str, np.ndarray]] = []  #: (side, sole centre x, y) in order
        self._build()

    # ------------------------------------------------------------------ timeline
    def _xy(self, side: str, x: float) -> np.ndarray:
        return np.array([x, self.foot_lateral[side]])

    def _build(self) -> None:
        w = self.walk
        first, second = w.first_foot, OTHER[w.first_foot]
        feet = {first: self._xy(first, 0.0), second: self._xy(second, 0.0)}
        self.footprints = [(first, feet[first].copy()), (second, feet[second].copy())]
        targets = []  # (swing side, target x)
        for k in range(1, w.steps + 1):
            side = first if k % 2 == 1 else second
            if k == 1:
                x = w.step_length
            elif k < w.steps:
                x = k * w.step_length
            else:
                x = (k - 1) * w.step_length
            targets.append((side, x))
        t = 0.0
        mid = 0.5 * (feet["left"] + feet["right"])
        self.phases.append(Phase("stand", t, t + w.stand_before, ("left", "right"), zmp_from=mid, zmp_to=mid))
        t += w.stand_before
        zmp = mid
        for k, (side, x) in enumerate(targets, start=1):
            stance = OTHER[side]
            zmp_next = feet[stance].copy()
            self.phases.append(Phase("double", t, t + w.double_support, ("left", "right"), step=k,
                                     zmp_from=zmp, zmp_to=zmp_next))
            t += w.double_support
            target = self._xy(side, x)
            self.phases.append(Phase("single", t, t + w.single_support, (stance,), step=k, swing=side,
                                     swing_from=feet[side].copy(), swing_to=target,
                                     zmp_from=zmp_next, zmp_to=zmp_next))
            t += w.single_support
            feet[side] = target
            self.footprints.append((side, target.copy()))
            zmp = zmp_next
        mid = 0.5 * (feet["left"] + feet["right"])
        self.phases.append(Phase("double", t, t + w.double_support, ("left", "right"), zmp_from=zmp, zmp_to=mid))
        t += w.double_support
        self.phases.append(Phase("stand", t, t + w.stand_after, ("left", "right"), zmp_from=mid, zmp_to=mid))
        self.duration = t + w.stand_after
        self.final_feet = feet

    def times(self) -> np.ndarray:
        """The uniform node grid 0, h, ..., T [s]."""
        n = int(round(self.duration / self.walk.sample_period))
        return np.arange(n + 1) * self.walk.sample_period

    def phase_index(self, t: np.ndarray) -> np.ndarray:
        """Index of the phase each time falls in (phase boundaries belong to the later phase)."""
        starts = np.array([p.t0 for p in self.phases])
        eps = 1e-9
        return np.clip(np.searchsorted(starts, np.asarray(t) + eps, side="right") - 1, 0, len(self.phases) - 1)

    def in_contact(self, side: str, t: np.ndarray) -> np.ndarray:
        """Whether the ``side`` sole is on the ground (not swinging) at each time."""
        idx = self.phase_index(t)
        swinging = np.array([p.kind == "single" and p.swing == side for p in self.phases])
        t = np.asarray(t)
        inside = np.array([(tt > self.phases[i].t0 + 1e-9) and (tt < self.phases[i].t1 - 1e-9)
                           for tt, i in zip(np.atleast_1d(t), np.atleast_1d(idx))])
        return ~(swinging[idx] & inside.reshape(np.shape(idx)))

    # ------------------------------------------------------------------ references
    def zmp(self, t: np.ndarray) -> Trajectory:
        """Desired ZMP (x, y) [m] with derivatives."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        pos, vel, acc = (np.zeros((t.size, 2)) for _ in range(3))
        for i, ph in zip(range(len(self.phases)), self.phases):
            mask = self.phase_index(t) == i
            if not mask.any():
                continue
            s, ds, dds = smoothstep((t[mask] - ph.t0) / ph.duration)
            delta = ph.zmp_to - ph.zmp_from
            pos[mask] = ph.zmp_from + s[:, None] * delta
            vel[mask] = (ds / ph.duration)[:, None] * delta
            acc[mask] = (dds / ph.duration**2)[:, None] * delta
        return Trajectory(pos, vel, acc)

    def sole(self, side: str, t: np.ndarray) -> Trajectory:
        """Sole-centre position (x, y, z) [m] of ``side`` with derivatives."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        pos, vel, acc = (np.zeros((t.size, 3)) for _ in range(3))
        # Start from the initial footprint; each single support of this side moves it.
        start = next(xy for s, xy in self.footprints if s == side)
        pos[:, :2] = start
        for ph in self.phases:
            if ph.kind != "single" or ph.swing != side:
                continue
            tau = (t - ph.t0) / ph.duration
            after = tau >= 1.0
            pos[after, :2] = ph.swing_to
            inside = (tau > 0.0) & (tau < 1.0)
            if not inside.any():
                continue
            s, ds, dds = SWING_FORWARD(tau[inside])
            b, db, ddb = SWING_LIFT(tau[inside])
            delta = ph.swing_to - ph.swing_from
            T = ph.duration
            pos[inside, :2] = ph.swing_from + s[:, None] * delta
            vel[inside, :2] = (ds / T)[:, None] * delta
            acc[inside, :2] = (dds / T**2)[:, None] * delta
            pos[inside, 2] = self.walk.foot_lift * b
            vel[inside, 2] = self.walk.foot_lift * db / T
            acc[inside, 2] = self.walk.foot_lift * ddb / T**2
        return Trajectory(pos, vel, acc)

    def base_height(self, t: np.ndarray) -> Trajectory:
        """Base height [m] (the paper's y1), constant."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return Trajectory(np.full((t.size, 1), self.walk.base_height), np.zeros((t.size, 1)), np.zeros((t.size, 1)))

    def base_pitch(self, t: np.ndarray) -> Trajectory:
        """Base pitch [rad] (the paper's theta1), constant."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return Trajectory(np.full((t.size, 1), self.walk.base_pitch), np.zeros((t.size, 1)), np.zeros((t.size, 1)))

    def foot_pitch(self, t: np.ndarray) -> Trajectory:
        """Foot pitch [rad] (the paper's theta4, theta7), constant."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return Trajectory(np.full((t.size, 1), self.walk.foot_pitch), np.zeros((t.size, 1)), np.zeros((t.size, 1)))

    def support_phase_at(self, t: float) -> Phase:
        return self.phases[int(self.phase_index(np.array([t]))[0])]
