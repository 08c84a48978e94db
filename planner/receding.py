r"""Long walks by receding horizons: a walk of any length planned N footsteps at a time.

The first horizon is a plan from rest over the walk's first N footsteps, then rest
(:func:`~walkgen.planner.plan_walk`). At the touchdown of footstep k (the start of the double
support after it) the next horizon is replanned from the current one's own motion over the next
N footsteps, then rest (:func:`~walkgen.planner.replan.replan_walk`), and the current horizon is
kept up to the sample before that junction. The walk is the splice of the kept parts, one
:class:`~walkgen.planner.Plan` like any other (``docs/long-walks.md``).

**The junction.** The next horizon holds the current one's samples q_{j-1} and q_j
(``hold_previous``) and solves the ZMP rows from t_j on, its unknowns q_{j+1}, q_{j+2}, ...
and the amplitude α of the desired ZMP's bump over the double support that starts at t_j
(:func:`~walkgen.planner.replan.bump_basis`: 1 at t_j, 0 at its end). So the splice is one
sampled motion whose ZMP (eq. 2 on central differences) is the current horizon's at every
sample before t_j (its three samples are the current horizon's) and the next one's from t_j on
(its samples j-1, j are the held ones): exact at every node, across the junctions too. Positions
are continuous (q_j is both horizons'), and so is the velocity at t_{j-1}; the velocity at t_j
is the next horizon's: the two horizons' velocities there differ by h/2 times the jump of the
acceleration that α makes (the desired ZMP jumps by α at t_j). α is the DCM change the new
footstep asks of the desired ZMP: the footstep is N steps ahead, so α ~ e^{-ω T}, T the time to it.

Why at touchdown: the bump's window is then the double support, whose support polygon (the hull of
both soles) leaves α the most room, and it lasts at least the replanner's shortest window
(:data:`~walkgen.planner.replan.MIN_WINDOW`).

**Bounded.** Each horizon's gait holds its N footsteps, the closing step that brings the rear
foot alongside if the pendulum says the robot cannot stop in the horizon's last stride, and the
footsteps landed in the last :data:`HISTORY` seconds before the junction; the time before them
is a stand (the walk's clock is kept). Replanning sees only the grid from the junction on and
the pendulum's guess from :data:`~walkgen.planner.replan.PENDULUM_LOOKBACK` before it, so a
horizon's arrays and time do not grow with the walk. What grows is the spliced plan itself (its
rows, as plan.csv holds them), the footstep list and its phases.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import numpy as np
import pinocchio as pin

from walkgen.errors import ConfigError, UnreachableStepError
from walkgen.models.registry import load_robot
from walkgen.models.robot import Robot
from walkgen.planner.api import check_legs, initial_guess, make_dae, plan_walk, standing_guess, terrain_record
from walkgen.planner.dae import DaeSystem
from walkgen.planner.discrete import finite_difference_velocity
from walkgen.planner.effort import effort_report, feedforward_torques
from walkgen.planner.feasibility import (
    check_joint_limits,
    check_pendulum,
    check_placement,
    check_reach,
    check_rise,
    check_terrain,
    check_turn,
)
from walkgen.planner.gait import GaitReference
from walkgen.planner.plan import Plan
from walkgen.planner.replan import PENDULUM_LOOKBACK, closing_step, replan_walk, walk_of_meta
from walkgen.planner.walk import Footstep, WalkDescription

#: [s] footsteps that touched down at least this long before a junction are dropped from the next
#: horizon's gait (its clock kept by a longer stand before): the pendulum's guess looks back
#: :data:`~walkgen.planner.replan.PENDULUM_LOOKBACK` seconds, and the first two footsteps kept
#: swing from the walk's start (a gait starts with the feet side by side at the origin).
HISTORY = PENDULUM_LOOKBACK + 0.5
#: samples per chunk of the whole walk's footstep checks (bounded memory)
CHECK_CHUNK = 2000


@dataclass(frozen=True)
class HorizonRecord:
    """One horizon of a receding plan (plan.json's ``receding_horizon.horizons``)."""

    junction_s: float  #: [s] where it took over (0 for the first, a plan from rest)
    footsteps: list  #: 1-based footsteps of the walk it planned
    closing_step: bool  #: it closed with a step bringing the rear foot alongside
    newton_iterations: int
    seconds: float  #: [s] its planning time
    nodes: int
    zmp_amplitude_m: list  #: α of its desired ZMP's bump (empty for the first)
    kept_samples: int  #: samples of it in the walk's plan
    tolerance_m: float  #: [m] its ZMP tolerance in force (docs/long-walks.md)
    gait_footsteps: int  #: footsteps its gait held (landed in the :data:`HISTORY`, planned, closing)
    #: at its junction: the largest difference of its q_j and the previous horizon's (0: the sample is held) [m, rad]
    junction_position_jump: float = 0.0
    #: the largest difference of its v_j and the splice's central difference at t_j (0: one sampled motion)
    junction_velocity_mismatch: float = 0.0
    #: the largest difference of its v_j and the previous horizon's: h/2 times the acceleration jump α makes
    junction_velocity_change: float = 0.0


def check_horizon(horizon, n_steps: int, method: str = "bvp") -> int:
    """The horizon as a number of footsteps, or :class:`~walkgen.errors.ConfigError` naming why not:
    an integer >= 1, below the walk's footsteps (a horizon covering the walk is the whole-horizon
    plan: it would not act), with the bvp method (the only one that replans)."""
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)):
        raise ConfigError(f"horizon: a number of footsteps (an integer >= 1), got {horizon!r}")
    if horizon < 1:
        raise ConfigError(f"horizon: a number of footsteps >= 1, got {horizon}")
    if horizon >= n_steps:
        raise ConfigError(f"horizon {horizon} covers the whole walk ({n_steps} footsteps): plan it whole (no "
                          f"horizon) or give a horizon below {n_steps}")
    if method != "bvp":
        raise ConfigError(f"horizon: receding horizons are planned by the bvp method, not {method!r}")
    return int(horizon)


def plan_receding(walk: WalkDescription, horizon: int, *, robot: Robot | None = None, method: str = "bvp",
                  tol: float = 1e-10, progress: Callable[[str], None] | None = None) -> Plan:
    """Plan ``walk`` by receding horizons of ``horizon`` footsteps (module docstring); every horizon
    ends with the walk's ``stand_after``. Raises what :func:`~walkgen.planner.plan_walk` and
    :func:`~walkgen.planner.replan.replan_walk` raise; the walk's footsteps are checked before
    any horizon is solved."""
    started = time.perf_counter()
    progress = progress or (lambda msg: None)
    robot = robot or load_robot(walk.robot)
    check_legs(robot)
    size = (robot.sole_length, robot.sole_width)
    whole = GaitReference(walk, robot.foot_lateral, size)
    steps = whole.footsteps
    n = check_horizon(horizon, len(steps), method)
    _check_footsteps(DaeSystem(robot, whole, posture_joints=robot.posture_joints))
    h = walk.sample_period
    t_all = whole.times()
    T = t_all.size
    n_i = 1 if robot.planar else 2
    touchdown = {p.step: p.t1 for p in whole.phases if p.kind == "single"}

    cur, closing = _first_horizon(walk, steps, n, robot, plan_walk, tol, progress)
    records = [_record(cur, 0.0, list(range(1, n + 1)), closing, [], 0)]
    out = _Splice(T, robot, cur)
    peak_tau = None
    planned = n  # footsteps in a horizon so far
    k = 1
    while planned < len(steps):
        t_j = float(touchdown[k])
        source = _anchored(cur, walk, steps[planned:planned + 2], t_j)
        t0 = time.perf_counter()
        new = replan_walk(source, t_j, horizon=n, robot=robot, tol=tol, hold_previous=True)
        j = int(round((new.t[0] - cur.t[0]) / h))
        peak_tau = _peak(peak_tau, cur, j, robot, whole.boxes)
        out.keep(cur, j)
        planned += 1
        rec = new.meta["replan"]
        records[-1] = {**records[-1], "kept_samples": j}
        seconds = time.perf_counter() - t0
        records.append(_record(new, t_j, list(range(k + 1, min(k + n, len(steps)) + 1)), rec["closing_step"],
                               rec["zmp_amplitude_m"], 0, seconds) | _continuity(cur, new, j, robot, h))
        progress(f"horizon {len(records)}: from t = {t_j:.3f} s, footsteps {k + 1}-{min(k + n, len(steps))}, "
                 f"{new.meta['solver']['newton_iterations']} Newton iterations, α = "
                 + ", ".join(f"{a * 1e3:+.4f}" for a in rec["zmp_amplitude_m"]) + " mm")
        cur, k = new, k + 1
    peak_tau = _peak(peak_tau, cur, len(cur.t), robot, whole.boxes)
    out.keep(cur, len(cur.t))
    records[-1] = {**records[-1], "kept_samples": len(cur.t)}
    if out.filled != T:
        raise RuntimeError(f"receding horizons: the splice has {out.filled} samples, the walk {T}")
    plan = out.plan(t_all, robot, whole, walk, h, n_i)
    check_joint_limits(robot, plan.t, plan.q, plan.v)
    plan.meta["feedforward_effort"] = effort_report(robot, peak_tau[None, :])
    plan.meta["receding_horizon"] = {
        "horizon_footsteps": n,
        "junction": "at the touchdown of each footstep (the start of the double support after it); the next "
                    "horizon holds the current one's two samples before it (walkgen.planner.receding)",
        "horizons": records,
    }
    solver = plan.meta["solver"]
    solver["newton_iterations"] = int(sum(r["newton_iterations"] for r in records))
    solver["tolerance_m"] = max(r["tolerance_m"] for r in records)
    solver["nodes"] = int(max(r["nodes"] for r in records))
    plan.meta["timings"] = {"total_s": time.perf_counter() - started}
    return plan


def _check_footsteps(dae: DaeSystem) -> None:
    """The whole walk's footstep checks (:func:`~walkgen.planner.feasibility.check_walk`), before any
    horizon is solved, on chunks of the grid (memory bounded)."""
    t = dae.gait.times()
    for i in range(0, t.size, CHECK_CHUNK):
        check_turn(dae, t[i:i + CHECK_CHUNK])
    check_placement(dae)
    check_terrain(dae)
    for i in range(0, t.size, CHECK_CHUNK):
        check_rise(dae, t[i:i + CHECK_CHUNK])
        check_reach(dae, t[i:i + CHECK_CHUNK])


def _first_horizon(walk, steps, n, robot, plan_walk, tol, progress) -> tuple[Plan, bool]:
    """The first n footsteps from rest, closed by a step bringing the rear foot alongside if the
    pendulum says the robot cannot stop in the last stride (as a replanned horizon closes)."""
    first = walk.copy_with(footsteps=tuple(steps[:n]))
    dae = make_dae(first, robot)
    t = dae.gait.times()
    closing = False
    try:
        check_pendulum(dae, t, initial_guess(dae, t, standing_guess(dae)))
    except UnreachableStepError:
        closing = True
        first = first.copy_with(footsteps=(*steps[:n], closing_step(steps[n - 1], robot, walk)))
    t0 = time.perf_counter()
    plan = plan_walk(first, robot=robot, tol=tol)
    plan.meta["timings"]["horizon_s"] = time.perf_counter() - t0
    plan.meta["replan"] = {"closing_step": closing, "walk_stand_after_s": walk.stand_after,
                           "footsteps_after_horizon": [fs.to_dict() for fs in steps[n:n + 2]],
                           "zmp_amplitude_m": []}
    progress(f"horizon 1: from rest, footsteps 1-{n}, {plan.meta['solver']['newton_iterations']} Newton iterations")
    return plan, closing


def _anchored(cur: Plan, walk: WalkDescription, pending: list[Footstep], t_j: float) -> Plan:
    """``cur`` with the gait it records cut to what a replan at ``t_j`` reads: the footsteps landed in
    the :data:`HISTORY` before it, and the next footsteps beyond its horizon (``pending``, two: one
    for the next horizon and one to say it stops before the walk does)."""
    own = walk_of_meta(cur.meta, "the current horizon")
    gait = GaitReference(own)  # the timeline alone
    singles = [p for p in gait.phases if p.kind == "single"]
    drop = 0  # footsteps dropped: the second one kept must touch down HISTORY before t_j
    while drop + 2 < len(singles) and singles[drop + 1].t1 <= t_j - HISTORY and singles[drop + 2].t1 <= t_j - HISTORY:
        drop += 1
    meta = dict(cur.meta)
    if drop:
        stand = singles[drop].t0 - own.double_support  # the DS before the first kept step is the walk's
        own = own.copy_with(footsteps=tuple(own.footstep_list()[drop:]), stand_before=round(stand, 9))
        meta["walk"] = own.record()
    meta["replan"] = {**cur.meta["replan"], "footsteps_after_horizon": [fs.to_dict() for fs in pending]}
    return replace(cur, meta=meta)


def _record(plan: Plan, t_j: float, footsteps: list, closing: bool, alpha, kept: int, seconds=None) -> dict:
    solver = plan.meta["solver"]
    seconds = seconds if seconds is not None else plan.meta["timings"].get("horizon_s", 0.0)
    return asdict(HorizonRecord(t_j, footsteps, bool(closing), int(solver["newton_iterations"]), float(seconds),
                                int(len(plan.t)), [float(a) for a in alpha], kept, float(solver["tolerance_m"]),
                                sum(1 for f in plan.meta["footsteps"] if f["step"] > 0)))


def _continuity(cur: Plan, new: Plan, j: int, robot: Robot, h: float) -> dict:
    """How the next horizon ``new`` joins ``cur`` at its sample ``j`` (:class:`HorizonRecord`)."""
    v_splice = pin.difference(robot.model, cur.q[j - 1], new.q[1]) / (2 * h)
    return {"junction_position_jump": float(np.max(np.abs(new.q[0] - cur.q[j]))),
            "junction_velocity_mismatch": float(np.max(np.abs(new.v[0] - v_splice))),
            "junction_velocity_change": float(np.max(np.abs(new.v[0] - cur.v[j])))}


def _peak(peak, plan: Plan, j: int, robot: Robot, boxes) -> np.ndarray:
    """The running peak |τ_ff| per joint (:func:`~walkgen.planner.effort.feedforward_torques`) over
    the first ``j`` samples of ``plan``, the part the walk keeps: the walk's effort report."""
    tau = feedforward_torques(robot, plan.q[:j], plan.v[:j], plan.a[:j], plan.zmp[:j], boxes,
                              getattr(robot.replay, "armature", 0.0))
    here = np.max(np.abs(tau), axis=0)
    return here if peak is None else np.maximum(peak, here)


class _Splice:
    """The walk's plan as the horizons' kept parts fill it: arrays of the walk's length, filled in order."""

    def __init__(self, T: int, robot: Robot, first: Plan):
        self.q = np.empty((T, first.q.shape[1]))
        self.zmp_ref = np.empty((T, first.zmp_ref.shape[1]))
        self.zmp = np.empty((T, first.zmp.shape[1]))
        self.com = np.empty((T, 3))
        self.contact = np.empty((T, 2), dtype=bool)
        self.residual = np.empty(T)
        self.plane = None if first.zmp_plane is None else np.empty(T)
        self.filled = 0
        self.constraint_tolerance = 0.0
        self.first_meta = first.meta

    def keep(self, plan: Plan, j: int) -> None:
        a, b = self.filled, self.filled + j
        self.q[a:b], self.zmp_ref[a:b], self.zmp[a:b] = plan.q[:j], plan.zmp_ref[:j], plan.zmp[:j]
        self.com[a:b], self.contact[a:b] = plan.com[:j], plan.contact[:j]
        self.residual[a:b] = plan.constraint_residual[:j]
        if self.plane is not None:
            self.plane[a:b] = plan.zmp_plane[:j] if plan.zmp_plane is not None else 0.0
        self.filled = b
        self.constraint_tolerance = max(self.constraint_tolerance, plan.meta["solver"].get("constraint_tolerance", 0.0))

    def plan(self, t: np.ndarray, robot: Robot, whole: GaitReference, walk: WalkDescription, h: float,
             n_i: int) -> Plan:
        v, a = finite_difference_velocity(robot.model, self.q, h)
        meta = {
            "walk": walk.record(),
            "robot": self.first_meta["robot"],
            "solver": {"zmp_definition": self.first_meta["solver"]["zmp_definition"],
                       "tolerance_requested_m": self.first_meta["solver"].get("tolerance_requested_m"),
                       "constraint_tolerance": self.constraint_tolerance},
            "joints_beyond_limits": robot.joints_beyond_limits(self.q),
            "footsteps": whole.footstep_records(),
            "terrain": terrain_record(whole),
            "phases": [{"kind": p.kind, "t0": p.t0, "t1": p.t1, "stance": list(p.stance), "step": p.step}
                       for p in whole.phases],
        }
        return Plan(t=t, q=self.q, v=v, a=a, zmp_ref=self.zmp_ref, zmp=self.zmp, com=self.com, contact=self.contact,
                    coordinate_names=robot.coordinate_names, planar=robot.planar, method="bvp",
                    constraint_residual=self.residual, meta=meta, zmp_plane=self.plane)
