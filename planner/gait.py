"""Gait references: footstep timeline, desired ZMP and every prescribed (driving) motion.

All references are functions of time returning value, first and second derivative, evaluated
analytically (the paper's driving constraints, eq. (9), with their derivatives for eqs. (11)-(13)).

A walk is a list of N footsteps (:meth:`walkgen.planner.walk.WalkDescription.footstep_list`);
footstep k moves one foot to a sole pose (x, y, yaw) on a tread of height z. Timeline::

    stand | DS | SS 1 | DS 1 | SS 2 | DS 2 | ... | SS N | DS N | stand

SS k lasts footstep k's ``single_support``, DS k its ``double_support`` (the first DS, the
transfer onto the first stance foot, the walk's ``double_support``).

* Desired ZMP: at the stance sole point in single support, at the midpoint of the soles while
  standing, moved between them across each double support by a quintic smoothstep (C2), in x
  and y. It is taken on a horizontal plane (:meth:`GaitReference.zmp_plane`) at the stance
  tread's height, moved with the same smoothstep between the two treads in double support, so
  the desired ZMP runs on the straight segment between the two sole points.
* Base height: ``base_height`` above the stance tread, moved smoothly from one tread's height
  to the next over each double support and half of the phases around it. 3D robots: the base
  yaw is the mean of the two soles' yaws.
* Swing feet follow a septic smoothstep along the ground (position and yaw) and a plateau
  upward to ``foot_lift`` above the highest tread under the swing (see :data:`SWING_FORWARD`),
  both C3: velocity, acceleration and jerk vanish at lift-off and touch-down, so the feet's
  accelerations are continuous and finite differences of the sampled plan converge at second
  order. Over terrain, the horizontal motion may start later and end earlier
  (:attr:`Phase.delay`) so the sole clears every tread edge by :data:`EDGE_CLEARANCE`
  (:mod:`walkgen.planner.terrain`).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from walkgen.planner.terrain import EDGE_CLEARANCE, Box, swing_clearance, terrain_boxes
from walkgen.planner.walk import Footstep, WalkDescription

OTHER = {"left": "right", "right": "left"}
TIMELINE_DECIMALS = 12  #: a phase's start and end [s] are kept to the picosecond


def timeline(t: float) -> float:
    """A time of the gait's timeline [s], a sum of phase durations, rounded to ``TIMELINE_DECIMALS``.

    The sums then are the decimal times they stand for (1.8 s, not 1.7999999999999998 s), in the
    plan's files as in memory, and a time read back from plan.json is the same float.
    """
    return round(float(t), TIMELINE_DECIMALS)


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


#: Swing-foot profiles: lift off, carry, set down. The foot rises over the first
#: :data:`SWING_RAMP` of the swing, is carried at full lift, and comes down over the last
#: (:func:`swing_lift`); it moves forward a little early (time warp 0.1), so it is nearly over its
#: footprint before it comes down. Why these shapes: docs/notes/planner.md.
SWING_FORWARD = warp(smoothstep7, 0.1)
SWING_RAMP = 0.35  #: the rise and fall fractions of the swing height (:func:`swing_lift`)


#: Delays (start, end) tried, in order, for the horizontal swing motion over terrain: the first
#: pair whose swing clears every box by EDGE_CLEARANCE is used. (0, 0) is the flat-ground swing.
SWING_DELAYS = tuple(sorted(((a, b) for a in (0.0, 0.1, 0.2, 0.3) for b in (0.0, 0.1, 0.2, 0.3)),
                            key=lambda ab: (ab[0] + ab[1], max(ab))))


def swing_forward(tau: np.ndarray, delay: tuple = (0.0, 0.0)):
    """:data:`SWING_FORWARD` run over [a, 1 - b] of the swing instead of [0, 1] (``delay`` = (a, b))."""
    a, b = delay
    if a == 0.0 and b == 0.0:
        return SWING_FORWARD(tau)
    span = 1.0 - a - b
    s, ds, dds = SWING_FORWARD((np.asarray(tau, dtype=float) - a) / span)
    return s, ds / span, dds / span**2


def swing_lift(tau: np.ndarray, z_from: float, apex: float, z_to: float):
    """Sole height over a swing: rises from ``z_from`` to ``apex`` over the first :data:`SWING_RAMP`
    of the swing by :func:`smoothstep7`, is held at ``apex``, and falls to ``z_to`` over the last
    :data:`SWING_RAMP`: C3 everywhere (the septic ramps join the plateau with zero velocity,
    acceleration and jerk). Returns z, dz/dtau, d2z/dtau2."""
    tau = np.asarray(tau, dtype=float)
    ramp = SWING_RAMP
    up, down = smoothstep7(tau / ramp), smoothstep7((1 - tau) / ramp)
    rising = tau < 0.5
    a_up, a_down = apex - z_from, apex - z_to
    b = np.minimum(up[0], down[0])  # the plateau: 1 in the middle, rounding never above it
    return (np.where(rising, z_from + a_up * b, z_to + a_down * b),
            np.where(rising, a_up * (up[1] / ramp), a_down * (-down[1] / ramp)),
            np.where(rising, a_up * (up[2] / ramp**2), a_down * (down[2] / ramp**2)))



@dataclass(frozen=True)
class Phase:
    """One interval of the timeline."""

    kind: str  #: "stand", "double" or "single"
    t0: float  #: [s]
    t1: float  #: [s]
    stance: tuple  #: sides on the ground
    step: int = 0  #: 1-based footstep index for single support (and the DS that precedes it), else 0
    swing: str | None = None  #: swinging side in single support
    swing_from: np.ndarray | None = None  #: sole pose at lift-off (x, y, z, yaw) [m, rad]
    swing_to: np.ndarray | None = None  #: sole pose at touch-down (x, y, z, yaw)
    zmp_from: np.ndarray | None = None  #: desired ZMP (x, y, plane z) at t0 [m]
    zmp_to: np.ndarray | None = None  #: desired ZMP (x, y, plane z) at t1 [m]
    apex: float = 0.0  #: [m] swing: sole height at the top of the swing
    delay: tuple = (0.0, 0.0)  #: swing: fractions (start, end) of the swing with no horizontal motion
    clearance: float = float("inf")  #: swing: smallest distance [m] of the sole to a tread box

    @property
    def duration(self) -> float:
        return self.t1 - self.t0


@dataclass(frozen=True)
class Trajectory:
    """Samples of a vector reference: value, first and second time derivative, each (T, dim)."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


def _pose(fs: Footstep) -> np.ndarray:
    return np.array([fs.x, fs.y, fs.z, fs.yaw], dtype=float)


class GaitReference:
    """Every reference of a walk as a function of time (vectorised over ``t``).

    ``foot_lateral``: each foot's standing lateral offset [m]; ``sole_size``: (length, width) of
    the soles [m], for the terrain boxes and the swing clearance.
    """

    def __init__(self, walk: WalkDescription, foot_lateral: dict | None = None, sole_size: tuple | None = None):
        self.walk = walk
        self.foot_lateral = foot_lateral or {"left": 0.0, "right": 0.0}
        self.sole_size = tuple(sole_size) if sole_size is not None else (0.0, 0.0)
        self.footsteps: list[Footstep] = walk.footstep_list(self.foot_lateral)
        self.start = {s: np.array([0.0, self.foot_lateral[s], 0.0, 0.0]) for s in ("left", "right")}
        self.boxes: list[Box] = terrain_boxes(self.footsteps, self.sole_size)
        self.phases: list[Phase] = []
        self._build()

    @property
    def flat(self) -> bool:
        """Every footstep on the floor (z = 0)."""
        return all(fs.z == 0.0 for fs in self.footsteps)

    # ------------------------------------------------------------------ timeline
    def _build(self) -> None:
        w = self.walk
        feet = {s: p.copy() for s, p in self.start.items()}

        def mid() -> np.ndarray:
            return 0.5 * (feet["left"][:3] + feet["right"][:3])

        t = 0.0
        zmp = mid()
        self.phases.append(Phase("stand", t, timeline(t + w.stand_before), ("left", "right"), zmp_from=zmp, zmp_to=zmp))
        t = timeline(t + w.stand_before)
        ds = w.double_support
        for k, fs in enumerate(self.footsteps, start=1):
            side = fs.foot
            stance = OTHER[side]
            zmp_next = feet[stance][:3].copy()
            self.phases.append(Phase("double", t, timeline(t + ds), ("left", "right"), step=k, zmp_from=zmp,
                                     zmp_to=zmp_next))
            t = timeline(t + ds)
            target = _pose(fs)
            apex, delay, clearance = self._swing_shape(feet[side], target)
            self.phases.append(Phase("single", t, timeline(t + fs.single_support), (stance,), step=k, swing=side,
                                     swing_from=feet[side].copy(), swing_to=target,
                                     zmp_from=zmp_next, zmp_to=zmp_next, apex=apex, delay=delay,
                                     clearance=clearance))
            t = timeline(t + fs.single_support)
            feet[side] = target
            zmp = zmp_next
            ds = fs.double_support
        self.phases.append(Phase("double", t, timeline(t + ds), ("left", "right"), zmp_from=zmp, zmp_to=mid()))
        t = timeline(t + ds)
        self.phases.append(Phase("stand", t, timeline(t + w.stand_after), ("left", "right"), zmp_from=mid(),
                                 zmp_to=mid()))
        self.duration = timeline(t + w.stand_after)
        self.final_feet = feet

    def _swing_shape(self, pose_from, pose_to) -> tuple[float, tuple, float]:
        """(apex, delay, clearance) of a swing: ``foot_lift`` above the highest tread under its path,
        and the first delay of :data:`SWING_DELAYS` that keeps the sole :data:`EDGE_CLEARANCE` from
        every box (else the last, with the clearance it leaves; the feasibility check refuses it)."""
        lift = self.walk.foot_lift
        base = max(pose_from[2], pose_to[2])
        if not self.boxes:
            return base + lift, (0.0, 0.0), float("inf")
        L, W = self.sole_size
        reach = np.hypot(L, W) / 2
        lo = np.minimum(pose_from[:2], pose_to[:2]) - reach
        hi = np.maximum(pose_from[:2], pose_to[:2]) + reach
        for box in self.boxes:
            if box.overlaps_xy(lo, hi):
                base = max(base, box.top)
        apex = base + lift
        tau = np.linspace(0.0, 1.0, 201)
        best = (-np.inf, SWING_DELAYS[-1])
        for delay in SWING_DELAYS:
            clearance = swing_clearance(self.swing_poses(tau, pose_from, pose_to, apex, delay), pose_from, pose_to,
                                        self.boxes, self.sole_size)
            if clearance >= EDGE_CLEARANCE:
                return apex, delay, clearance
            best = max(best, (clearance, delay))
        return apex, best[1], best[0]

    @staticmethod
    def swing_poses(tau, pose_from, pose_to, apex, delay) -> np.ndarray:
        """Sole poses (x, y, z, yaw), (len(tau), 4), along one swing at the fractions ``tau``."""
        s = swing_forward(tau, delay)[0]
        z = swing_lift(tau, pose_from[2], apex, pose_to[2])[0]
        out = pose_from + s[:, None] * (pose_to - pose_from)
        out[:, 2] = z
        return out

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
        t0, t1 = np.array([p.t0 for p in self.phases])[idx], np.array([p.t1 for p in self.phases])[idx]
        return ~(swinging[idx] & (t > t0 + 1e-9) & (t < t1 - 1e-9))

    # ------------------------------------------------------------------ references
    def _support(self, t: np.ndarray, axes) -> Trajectory:
        """The desired ZMP's coordinates ``axes`` of (x, y, plane z), with derivatives."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        axes = list(axes)
        # every time's phase, its start, duration and ZMP move gathered at once (the same arithmetic
        # as phase by phase: a replan evaluates this a dozen times on 400-1700 nodes)
        index = self.phase_index(t)
        t0 = np.array([ph.t0 for ph in self.phases])[index]
        duration = np.array([ph.duration for ph in self.phases])[index]
        start = np.array([ph.zmp_from[axes] for ph in self.phases])
        delta = (np.array([ph.zmp_to[axes] for ph in self.phases]) - start)[index]
        s, ds, dds = smoothstep((t - t0) / duration)
        return Trajectory(start[index] + s[:, None] * delta, (ds / duration)[:, None] * delta,
                          (dds / duration**2)[:, None] * delta)

    def zmp(self, t: np.ndarray) -> Trajectory:
        """Desired ZMP (x, y) [m] with derivatives."""
        return self._support(t, (0, 1))

    def zmp_plane(self, t: np.ndarray) -> Trajectory:
        """Height [m] of the horizontal plane on which the ZMP is taken, (T, 1): the stance tread in
        single support, between the two treads in double support (0 on flat ground)."""
        return self._support(t, (2,))

    def _foot(self, side: str, t: np.ndarray) -> Trajectory:
        """Sole pose (x, y, z, yaw) of ``side`` with derivatives, (T, 4) each."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        pos, vel, acc = (np.zeros((t.size, 4)) for _ in range(3))
        pos[:] = self.start[side]
        swings = [ph for ph in self.phases if ph.kind == "single" and ph.swing == side]
        which, tau = np.full(t.size, -1), np.zeros(t.size)  # the swing under way at each time, its fraction
        for n, ph in enumerate(swings):
            tau_n = (t - ph.t0) / ph.duration
            pos[tau_n >= 1.0] = ph.swing_to
            inside = (tau_n > 0.0) & (tau_n < 1.0)
            which[inside], tau[inside] = n, tau_n[inside]
        at = np.flatnonzero(which >= 0)
        if not at.size:
            return Trajectory(pos, vel, acc)
        # every swing's profile at once, its parameters gathered per time (the same arithmetic as swing
        # by swing: a swing without delay runs over (τ - 0) / 1, exactly τ)
        k, tau = which[at], tau[at]
        start, end = np.array([ph.swing_from for ph in swings])[k], np.array([ph.swing_to for ph in swings])[k]
        T = np.array([ph.duration for ph in swings])[k]
        a, b = (np.array([ph.delay[i] for ph in swings])[k] for i in (0, 1))
        span = 1.0 - a - b
        s, ds, dds = SWING_FORWARD((tau - a) / span)
        ds, dds = ds / span, dds / span**2
        z, dz, ddz = swing_lift(tau, start[:, 2], np.array([ph.apex for ph in swings])[k], end[:, 2])
        delta = end - start
        pos[at] = start + s[:, None] * delta
        vel[at] = (ds / T)[:, None] * delta
        acc[at] = (dds / T**2)[:, None] * delta
        pos[at, 2] = z
        vel[at, 2] = dz / T
        acc[at, 2] = ddz / T**2
        return Trajectory(pos, vel, acc)

    #: the soles' poses kept inside :meth:`kept_feet`: (side, times) -> :meth:`_foot`'s answer; None outside
    _kept: dict | None = None

    @contextmanager
    def kept_feet(self) -> Iterator[None]:
        """Inside it, each sole's pose (:meth:`_foot`) at the same times is computed once, however
        many of :meth:`sole`, :meth:`sole_yaw` and :meth:`base_yaw` read it (a constraint set's
        references read each sole three times: 0.25 ms a call on Talos's 740 nodes). Kept only
        inside: nothing outlives the block to be read stale."""
        outer = self._kept is None
        if outer:
            self._kept = {}
        try:
            yield
        finally:
            if outer:
                self._kept = None

    def _foot_kept(self, side: str, t: np.ndarray) -> Trajectory:
        """:meth:`_foot`, computed once per (side, times) inside :meth:`kept_feet` (and handed out as
        copies there: callers may change what they get)."""
        if self._kept is None:
            return self._foot(side, t)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        key = (side, t.shape, t.tobytes())
        if key not in self._kept:
            self._kept[key] = self._foot(side, t)
        f = self._kept[key]
        return Trajectory(f.pos.copy(), f.vel.copy(), f.acc.copy())

    def sole(self, side: str, t: np.ndarray) -> Trajectory:
        """Sole-point position (x, y, z) [m] of ``side`` with derivatives."""
        f = self._foot_kept(side, t)
        return Trajectory(f.pos[:, :3], f.vel[:, :3], f.acc[:, :3])

    def sole_yaw(self, side: str, t: np.ndarray) -> Trajectory:
        """Sole yaw [rad] of ``side`` about +z, (T, 1), with derivatives."""
        f = self._foot_kept(side, t)
        return Trajectory(f.pos[:, 3:], f.vel[:, 3:], f.acc[:, 3:])

    def base_yaw(self, t: np.ndarray) -> Trajectory:
        """Base yaw [rad]: the mean of the two soles' yaws, (T, 1), with derivatives."""
        a, b = self.sole_yaw("left", t), self.sole_yaw("right", t)
        return Trajectory(0.5 * (a.pos + b.pos), 0.5 * (a.vel + b.vel), 0.5 * (a.acc + b.acc))

    def base_height(self, t: np.ndarray) -> Trajectory:
        """Base height [m] (the paper's y1): ``base_height`` above the lower of the treads the
        legs stand on or are about to.

        Where the support height changes (a double support between treads of different
        heights) the base moves by a quintic smoothstep, over a whole single support, so that
        the legs never need more than they do on flat ground at ``base_height``:

        * a step **down** is taken with the base lowered ahead: over the swing that lands on the
          lower tread, so that at touchdown the base is ``base_height`` above it, as on flat
          ground (held at the upper tread's height, the swing leg falls short of the lower
          tread by about the drop);
        * a step **up** is followed by the rise: over the next swing, the one that leaves the
          lower tread, so the rear leg, still on it through the double support, keeps the flat
          ground's reach.

        Over a 0.6 s single support an 0.08 m change needs at most 0.13 g of vertical
        acceleration (5.77 drop / T^2); over the 0.2 s double support alone it would need more
        than g, the feet pulling on the ground. A step up and a step down in a row (one foot
        on a raised tread between two on the floor) cancel: the base stays low.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        pos = np.full((t.size, 1), self.walk.base_height)
        vel, acc = np.zeros((t.size, 1)), np.zeros((t.size, 1))
        if self.flat:
            return Trajectory(pos, vel, acc)
        pos += self.phases[0].zmp_from[2]
        for i, ph in enumerate(self.phases):
            delta = ph.zmp_to[2] - ph.zmp_from[2]
            if ph.kind != "double" or delta == 0.0:
                continue
            if delta < 0:  # lowered over the swing onto the lower tread, done at touchdown
                w0, w1 = self.phases[i - 1].t0, ph.t0
            else:  # raised over the swing off the lower tread (or the rest of the walk)
                w0 = ph.t1
                w1 = self.phases[i + 1].t1 if i + 1 < len(self.phases) else ph.t1 + ph.duration
            s, ds, dds = smoothstep((t - w0) / (w1 - w0))
            pos[:, 0] += delta * s
            vel[:, 0] += delta * ds / (w1 - w0)
            acc[:, 0] += delta * dds / (w1 - w0) ** 2
        return Trajectory(pos, vel, acc)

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

    # ------------------------------------------------------------------ records
    def footstep_records(self) -> list[dict]:
        """Every footstep's full pose and timing, for plan.json: the two standing feet (step 0)
        then footstep 1..N with the times of its swing and of the double support after it."""
        out = [{"step": 0, "foot": s, "x": float(p[0]), "y": float(p[1]), "z": float(p[2]), "yaw": float(p[3])}
               for s, p in self.start.items()]
        singles = [p for p in self.phases if p.kind == "single"]
        doubles = [p for p in self.phases if p.kind == "double"]
        for k, (fs, ph) in enumerate(zip(self.footsteps, singles), start=1):
            after = doubles[k]
            out.append({"step": k, "foot": fs.foot, "x": fs.x, "y": fs.y, "z": fs.z, "yaw": fs.yaw,
                        "single_support": fs.single_support, "double_support": fs.double_support,
                        "lift_off_s": ph.t0, "touch_down_s": ph.t1, "double_support_end_s": after.t1,
                        "swing_apex_m": ph.apex, "swing_delay": list(ph.delay)})
        return out
