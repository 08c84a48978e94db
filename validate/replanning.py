r"""Replanning in the replay loop: the walk planned again from the robot's state while it walks.

:class:`ReplanningControl` wraps the stabilized controller
(:class:`~walkgen.validation.replay.StabilizedControl`). At the plan's samples it decides whether
to replan; a replan is :func:`walkgen.planner.replan.replan_walk` from the state at that sample
(the junction t_j) over the remaining footsteps, in a receding horizon of
:data:`HORIZON_FOOTSTEPS` footsteps, warm-started from the plan being tracked. Its plan takes
effect ``replan_budget`` seconds later (simulated time: until then the loop tracks the last plan);
from then on the servo references (feed-forward and PD), the stabilizer's plan and the fall
checks follow the new plan, spliced onto the old one at that time. ``docs/replanning.md`` has the
planner's side, ``docs/replay-loop.md`` the loop's.

**When** (the ``reason`` of a replan):

* ``touchdown``: at each planned touchdown of the plan being tracked (its ``plan.json``
  footsteps' ``touch_down_s``);
* ``dcm_band``: when the DCM offset of the state from the tracked plan's, relative to the
  stance soles (below), exceeds :data:`DCM_BAND` [m] in any horizontal axis.

One replan at a time: none is decided until the last one's budget has passed, whether it
succeeded or not (a failed replan took its time too); a touchdown that falls in that time is
replanned at as soon as the planner is free.

**The state** (``replan_state``). The planner needs a state on the walk's prescribed motions
(soles, base height and orientation on their references: ``docs/replanning.md``), so the measured
state is not passed as it is: what is taken from it is the horizontal offset of the centre of
mass from the stance soles, and its velocity, against the tracked plan's at t_j::

    Δc = (c - a) - (c - a)_plan,   Δċ = ċ - ċ_plan,   a = w_L s_L + w_R s_R       [m, m/s]

(a the anchor of the stabilizer: the plan's vertical-force shares w on the soles). The
state handed to the planner is the plan's at t_j with its independent coordinates χ (the base's
x, y) moved so that its CoM moves by Δc (position analysis, eqs. 15-16), and its velocity
v_plan + ∂q/∂χ (J_c ∂q/∂χ)⁻¹ Δċ (eq. 17, J_c the CoM Jacobian's horizontal rows): the plan's
state with the robot's DCM offset. ``"estimator"`` (the default): c, ċ and the soles of the
:class:`~walkgen.validation.estimator.StateEstimator`'s estimate at the tick, from the robot's
sensors only (at the loop's sensor noise: the ``sensor_noise`` perturbation's scale, noiseless
by default); ``"simulation"``: from MuJoCo's state (the truth, for studies).

**Band replans without a step.** A replan for the DCM band whose capture moves or retimes no
step (:func:`steps_differently`: it shifts only the desired ZMP inside the support) is adopted
when the DCM offset it answers lies more along the walk's heading than across it, and recorded as
``not_adopted`` (the last plan kept) when it lies across (:data:`STEPLESS_BAND_REPLANS` =
``"sagittal"``, :func:`adopts_stepless`). Across the heading the sole is narrow: such a plan puts
the desired ZMP near the sole's edge for the offset the push has made so far (the band is left
tens of milliseconds into a push), the stabilizer then follows a reference DCM moved onto the
robot's, and when the push goes on its step adjustment, which acts on the offset from that
reference, asks less than it would have, with the ankle already spent. Along the heading the
sole is long, and the exact plan's shift of the desired ZMP is worth more than the stabilizer's
feedback makes of it. Measured in docs/benchmarks.md ("Band replans without a step"). Touchdown
replans are always adopted (they carry the horizon on).

**Stale band replans.** A replan for the DCM band is made from the state at t_j and takes effect
``replan_budget`` later, while the stabilizer has gone on correcting the offset against the last
plan. When it is due, the DCM offset of the state then is measured against both plans at that
sample (:func:`keeps_last_plan`): if the robot is nearer the last plan's DCM than the new plan's,
the new plan answers an offset that is no longer there (taking it would correct it a second
time), and it is recorded as ``stale``, the last plan kept (:data:`STALE_BAND_REPLANS` = True).
Without it and the settling below, the G1 pushed 3 N s outward at its sensor noise chattered: band replans 0.1 s apart
moved its swing foot +76, -59, +62, -48 mm against DCM offsets that flipped sign and grew, and it
fell where the stabilizer alone walks. Touchdown replans are always adopted.

**Settling after a band replan.** For one pendulum time constant 1/ω after a band replan takes
effect (:data:`BAND_SETTLE_TIME_CONSTANTS`), no band replan is decided (touchdown replans go on):
the new plan's effect on the DCM shows over that time, and an offset measured before it is
mostly the switch itself, the stabilizer still following the new plan. Without it, Talos pushed
forward in mid single support fell from 33 N s with replanning (35 with the stabilizer alone):
band replans 0.1 s apart asked for steps its knees and ankles could not make in the swing left.
It follows the band replans whose DCM offset lies along the walk's heading
(:data:`BAND_SETTLE_DIRECTIONS`, :func:`settles_after`): across it the sole is narrow and the
answer is a step, sideways or across, that cannot wait 1/ω. The G1 pushed 10 N s outward in mid
single support walks only so: its second band replan, 0.1 s after the first took effect, finds the
crossing step 179 mm further out that the first one's 100 mm fell short of.

**Joint limits.** The loop's replans keep their planned joints :data:`LOOP_JOINT_LIMIT_MARGIN` (0)
inside their position limits instead of the 0.01 rad of a plan from rest: that G1 crossing step
takes its right ankle's roll to -0.261 rad against its -0.262 rad limit, 1 mrad inside it, and a
capture refused for the last hundredth of a radian leaves the robot to fall.

**Failures.** A state no step can capture (:class:`~walkgen.errors.NotCapturableError`) or a
replan that fails (any :class:`~walkgen.errors.WalkgenError`, a failed position analysis) keeps
the last plan; each is recorded with its message (``outcome``).

**The record** (:class:`ReplanRecord`, ``validation.json``'s ``replans``): the junction time,
the reason, the time the plan took effect, the budget and the measured wall time of the call,
the outcome, the DCM offset, the footsteps (pose and touchdown time) before and after, the
capture rule's step move and Newton's iterations.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from walkgen.errors import ConfigError, NotCapturableError, WalkgenError
from walkgen.inputs import finite_number
from walkgen.planner.dae import DaeSystem, PositionAnalysisError
from walkgen.planner.plan import PlanTable
from walkgen.planner.replan import PlanSource, RobotState, check_replannable, replan_walk
from walkgen.validation.reference import ReplayReference, build_reference
from walkgen.validation.robots import SIDE_ORDER

#: footsteps in each receding horizon (then the walk's final double support and stand)
HORIZON_FOOTSTEPS = 3
#: [m] a DCM offset from the tracked plan's larger than this (any horizontal axis) asks for a replan
DCM_BAND = 0.02
#: [s] default simulated time between deciding a replan and its plan taking effect: the warm
#: replans with a moved step of ``scripts/bench_replan.py`` (docs/replanning.md: the paper biped
#: 70-89 ms of CPU time; Talos's 214-278 ms need ``replan_budget`` 0.3)
DEFAULT_REPLAN_BUDGET = 0.1
#: [s] spacing of the points of each replan's horizon (its desired ZMP course) in validation.json
HORIZON_PATH_PERIOD = 0.05
#: which replans for the DCM band whose capture moves and retimes no step are adopted (module
#: docstring, "Band replans without a step"): "all", "sagittal" (those whose DCM offset lies more
#: along the walk's heading than across it) or "none"
STEPLESS_BAND_REPLANS = "sagittal"
#: whether a band replan is dropped (outcome "stale") when, at the sample it was to take effect, the
#: robot's DCM is nearer the last plan's than the new plan's (module docstring, "Stale band replans")
STALE_BAND_REPLANS = True
#: [1/ω] no band replan is decided for this many pendulum time constants 1/ω after one takes effect
#: (module docstring, "Settling after a band replan"; 0: none)
BAND_SETTLE_TIME_CONSTANTS = 1.0
#: after which band replans the settling holds: "sagittal" (those whose DCM offset lies more along
#: the walk's heading than across it, :func:`along_heading`) or "all" (module docstring, "Settling
#: after a band replan")
BAND_SETTLE_DIRECTIONS = "sagittal"
#: the choices of :data:`BAND_SETTLE_DIRECTIONS`
SETTLE_CHOICES = ("all", "sagittal")
#: [rad, or m] how far inside its position limits a planned joint of a replan made in the loop must
#: stay (``replan_walk(..., joint_limit_margin=)``; a plan from rest keeps
#: :data:`walkgen.planner.feasibility.JOINT_LIMIT_MARGIN`, 0.01 rad). The loop's replans answer a
#: state the robot is already in: a capture that needs the last hundredth of a radian of an ankle's
#: range is better taken than refused (module docstring, "Joint limits")
LOOP_JOINT_LIMIT_MARGIN = 0.0
#: the choices of :data:`STEPLESS_BAND_REPLANS`
STEPLESS_CHOICES = ("all", "sagittal", "none")
#: where the replanner's state comes from (module docstring)
STATE_SOURCES = ("estimator", "simulation")
#: the state source used when none is given
DEFAULT_STATE_SOURCE = "estimator"
#: how many of the capture rule's choices a replan in the loop may find blocked before it refuses the
#: state (``replan_walk(..., capture_retries=)``): none, its first choice only. Measured on the G1
#: (docs/benchmarks.md, double support): with the planner's default of 2, a 9 N s push backward at a
#: touchdown was captured by second choices that the next replans, 0.1 s apart, kept moving back and
#: forth by 40-110 mm, and the robot fell (with the first choice only it stays up, as before); the
#: pushes in mid double support that the double-support timing saves are saved with the first choice
#: too, and each blocked choice costs a failed solve (a G1 trial past what it can take: 10 s of
#: replanning against 5 s)
LOOP_CAPTURE_RETRIES = 0


def steps_differently(info: dict) -> bool:
    """Whether the replan of ``info`` (a plan's ``meta["replan"]``) moved or retimed a step (the
    capture rule's, :func:`walkgen.planner.replan.capture_timing`)."""
    return info.get("capture_step_moved_m") is not None or info.get("capture_timing") is not None


def check_stepless_choice() -> None:
    """A ConfigError unless :data:`STEPLESS_BAND_REPLANS` is one of :data:`STEPLESS_CHOICES`
    (checked when a replanning loop is made, before the replay, and at each use)."""
    if STEPLESS_BAND_REPLANS not in STEPLESS_CHOICES:
        raise ConfigError(f"STEPLESS_BAND_REPLANS must be one of {STEPLESS_CHOICES}, got {STEPLESS_BAND_REPLANS!r}")


def check_loop_settings() -> None:
    """A ConfigError unless the module's settings for studies are ones the loop can act on:
    :data:`STEPLESS_BAND_REPLANS` one of its choices, :data:`STALE_BAND_REPLANS` True or False,
    :data:`BAND_SETTLE_TIME_CONSTANTS` a finite number >= 0, :data:`BAND_SETTLE_DIRECTIONS` one of
    its choices, :data:`LOOP_JOINT_LIMIT_MARGIN` in [0, 1) (checked when a replanning loop is made,
    before the replay)."""
    check_stepless_choice()
    if not isinstance(STALE_BAND_REPLANS, bool):
        raise ConfigError(f"STALE_BAND_REPLANS must be True or False, got {STALE_BAND_REPLANS!r}")
    if not finite_number(BAND_SETTLE_TIME_CONSTANTS) or BAND_SETTLE_TIME_CONSTANTS < 0:
        raise ConfigError(f"BAND_SETTLE_TIME_CONSTANTS must be a finite number >= 0 (time constants 1/omega; "
                          f"0: no settling), got {BAND_SETTLE_TIME_CONSTANTS!r}")
    if BAND_SETTLE_DIRECTIONS not in SETTLE_CHOICES:
        raise ConfigError(f"BAND_SETTLE_DIRECTIONS must be one of {SETTLE_CHOICES}, got {BAND_SETTLE_DIRECTIONS!r}")
    if not finite_number(LOOP_JOINT_LIMIT_MARGIN) or not 0.0 <= LOOP_JOINT_LIMIT_MARGIN < 1.0:
        raise ConfigError(f"LOOP_JOINT_LIMIT_MARGIN must be a number in [0, 1) [rad, or m], "
                          f"got {LOOP_JOINT_LIMIT_MARGIN!r}")


def along_heading(dxi: np.ndarray, heading: float) -> bool:
    """Whether the DCM offset ``dxi`` (n,) [m] lies more along the walk's heading ``heading`` [rad]
    (:func:`walk_heading`) than across it (a tie counts as along; a planar robot's offset is along
    its heading)."""
    dxi = np.asarray(dxi, dtype=float)
    if dxi.size < 2:
        return True
    along = dxi[0] * math.cos(heading) + dxi[1] * math.sin(heading)
    across = -dxi[0] * math.sin(heading) + dxi[1] * math.cos(heading)
    return abs(along) >= abs(across)


def adopts_stepless(dxi: np.ndarray, heading: float) -> bool:
    """Whether a band replan that steps no differently, made at the DCM offset ``dxi`` (n,) [m]
    while the walk heads along ``heading`` [rad] (:func:`walk_heading`), is adopted
    (:data:`STEPLESS_BAND_REPLANS`). A planar robot's offset is along its heading."""
    check_stepless_choice()
    if STEPLESS_BAND_REPLANS != "sagittal":
        return STEPLESS_BAND_REPLANS == "all"
    return along_heading(dxi, heading)


def settles_after(dxi: np.ndarray, heading: float) -> bool:
    """Whether the settling (:data:`BAND_SETTLE_TIME_CONSTANTS`) follows a band replan made at the
    DCM offset ``dxi`` (n,) [m] while the walk heads along ``heading`` [rad]
    (:data:`BAND_SETTLE_DIRECTIONS`: after every band replan, or after those whose offset lies
    along the heading, :func:`along_heading`)."""
    return BAND_SETTLE_DIRECTIONS == "all" or along_heading(dxi, heading)


def keeps_last_plan(offset_last: np.ndarray, offset_new: np.ndarray) -> bool:
    """Whether a band replan due now is stale (:data:`STALE_BAND_REPLANS`): the robot's DCM offset
    from the last plan's, ``offset_last`` (n,) [m], is smaller than from the new plan's,
    ``offset_new`` (n,) [m], both at the sample the new plan was to take effect (a tie takes the
    new plan)."""
    if not STALE_BAND_REPLANS:
        return False
    return float(np.linalg.norm(offset_last)) < float(np.linalg.norm(offset_new))


def settle_samples(omega: float, dt: float) -> int:
    """Samples of ``dt`` [s] in :data:`BAND_SETTLE_TIME_CONSTANTS` pendulum time constants 1/``omega``
    [1/s] (rounded up)."""
    return int(math.ceil(BAND_SETTLE_TIME_CONSTANTS / omega / dt - 1e-9))


def walk_heading(meta: dict, t: float) -> float:
    """[rad] the walk's heading at ``t``: the yaw of the next footstep to land after ``t`` (of the
    last one once every footstep has landed; 0 for a plan without footsteps)."""
    steps = [fs for fs in (meta or {}).get("footsteps", ()) if fs.get("step", 0) >= 1]
    ahead = [fs for fs in steps if fs["touch_down_s"] > t + 1e-9]
    chosen = ahead[0] if ahead else (steps[-1] if steps else None)
    return float(chosen.get("yaw", 0.0)) if chosen else 0.0


@dataclass
class ReplanRecord:
    """One replan of the loop (module docstring), as ``validation.json`` lists it."""

    t_s: float  #: [s] the junction: the state's time, the new plan's first sample
    reason: str  #: "touchdown" or "dcm_band"
    #: "replanned", "not_adopted" (a band replan that steps no differently, left to the stabilizer:
    #: :func:`adopts_stepless`; the last plan kept), "stale" (a band replan the robot was farther
    #: from than from the last plan when it was due: :func:`keeps_last_plan`; the last plan kept),
    #: "not_capturable" (the last plan kept) or "failed" (the last plan kept)
    outcome: str
    budget_s: float  #: [s] simulated time the replan took (the plan takes effect t_s + budget_s)
    compute_s: float  #: [s] measured wall time of the replan call (recorded, not simulated)
    effect_t_s: float | None  #: [s] when the new plan took effect (None: kept the last plan)
    dcm_offset_m: list  #: the state's DCM offset from the tracked plan's, relative to the soles [m]
    footsteps_before: list  #: the tracked plan's footsteps not yet landed at t_s (pose, touch_down_s)
    footsteps_after: list  #: the new plan's (empty when the last plan was kept)
    state_source: str = DEFAULT_STATE_SOURCE
    message: str | None = None  #: why the last plan was kept
    capture_step_moved_m: list | None = None  #: the capture rule's move of the next footstep [m]
    #: the capture rule's change of the swing under way's timing (None: as planned): its single support
    #: and touch-down time before and after [s]
    capture_timing: dict | None = None
    newton_iterations: int | None = None
    footsteps_after_horizon: int = 0  #: footsteps planned later (beyond the horizon)
    #: the new plan's horizon: its desired ZMP course [[t, x, y, z], ...] (z: the plane it is taken on)
    #: every HORIZON_PATH_PERIOD from the junction to its end [s, m] (None: no plan made), which the
    #: recording draws
    horizon_zmp: list | None = None

    def to_dict(self) -> dict:
        """The record as validation.json lists it, its times to the nanosecond (a loop's time is a sum of
        steps: 3.3 s, not 3.3000000000000003 s)."""
        out = asdict(self)
        for key in ("t_s", "effect_t_s"):
            if out[key] is not None:
                out[key] = round(out[key], 9)
        return out


def remaining_footsteps(meta: dict, t: float) -> list:
    """The footsteps of a plan's ``plan.json`` record (``meta["footsteps"]``) that land after ``t``,
    with their pose and touchdown time."""
    keys = ("step", "foot", "x", "y", "z", "yaw", "touch_down_s")
    return [{k: fs[k] for k in keys} for fs in (meta or {}).get("footsteps", ())
            if fs.get("step", 0) >= 1 and fs["touch_down_s"] > t + 1e-9]


def splice_reference(old: ReplayReference, new: ReplayReference, k: int) -> ReplayReference:
    """``old``'s samples before index ``k``, then ``new``'s from ``old.t[k]`` on, on ``old``'s grid: a
    ``new`` that ends earlier holds its last sample (at rest, v = a = 0), one that ends later is cut."""
    T = old.t.size
    j = int(round((old.t[k] - new.t[0]) / old.dt))
    fields_ = ("q", "v", "a", "zmp", "sole", "contact", "grf", "grf_point", "tau_ff", "base_residual",
               "free_moment", "zmp_plane")
    out = {}
    for name in fields_:
        a, b = getattr(old, name), getattr(new, name)
        if a is None or b is None:
            out[name] = a
            continue
        tail = b[j:j + T - k]
        if len(tail) < T - k:
            hold = np.repeat(tail[-1:], T - k - len(tail), axis=0)
            if name in ("v", "a"):
                hold = np.zeros_like(hold)
            tail = np.concatenate([tail, hold])
        out[name] = np.concatenate([a[:k], tail])
    return ReplayReference(t=old.t, robot=old.robot, terrain=old.terrain, **out)


def plan_reference(plan, rr, mj_model, contact_height: float, terrain) -> ReplayReference:
    """The :class:`~walkgen.validation.reference.ReplayReference` of a replanned
    :class:`~walkgen.planner.Plan` from its first sample (the junction) on: built on the plan with
    two ghost samples before it, q_{-1} = q_0 ⊕ (q_1 ⊖ q_0 - 2 h v_0) and q_{-2} likewise, so that
    the central differences at the junction are the state's velocity, not a start at rest."""
    table = plan.to_table()
    model = rr.robot.model
    h = table.dt
    q = plan.q
    d01 = pin.difference(model, q[0], q[1])
    ghost1 = pin.integrate(model, q[0], d01 - 2 * h * plan.v[0])
    # q_{-2} = q_{-1} ⊕ (q_{-1} ⊖ q_0): the motion continued backwards (its differences are dropped)
    ghost2 = pin.integrate(model, ghost1, pin.difference(model, q[0], ghost1))
    names = table.coordinate_names
    index = {n: i for i, n in enumerate(rr.coordinate_names)}
    cols = {}
    for name, col in table.columns.items():
        if name == "t":
            cols[name] = np.concatenate([[col[0] - 2 * h, col[0] - h], col])
        elif name in index:
            i = index[name]
            cols[name] = np.concatenate([[ghost2[i], ghost1[i]], col])
        else:
            cols[name] = np.concatenate([[col[0], col[0]], col])
    padded = PlanTable(table.path, cols, names, meta=table.meta, in_memory=True)
    ref = build_reference(padded, rr, mj_model, contact_height, terrain)
    cut = {name: getattr(ref, name)[2:] if getattr(ref, name) is not None else None
           for name in ("t", "q", "v", "a", "zmp", "sole", "contact", "grf", "grf_point", "tau_ff", "base_residual",
                        "free_moment", "zmp_plane")}
    return ReplayReference(robot=ref.robot, terrain=ref.terrain, **cut)


def tracked_metrics(control: ReplanningControl, full: dict) -> dict:
    """The replay's error figures of merit (every ``*_error_*`` of ``full``, the
    :func:`~walkgen.validation.metrics.compute_metrics` of the replay against ``control.ref``: CoP,
    base, joints, footsteps) against the plan the loop actually tracked, the original spliced with
    every replan that took effect (``validation.json``'s ``metrics.against_tracked_plan``;
    ``metrics`` itself stays against the plan given), and how many replans took effect
    (``replans_in_effect``)."""
    out = {k: v for k, v in full.items() if "_error_" in k and not k.startswith("estimator_")}
    out["replans_in_effect"] = len(control.plans)
    return out


def _kept_last_plan(record: ReplanRecord, exc: Exception) -> None:
    """Record on ``record`` the failure ``exc`` of a replan (the last plan kept): ``not_capturable``
    for a :class:`~walkgen.errors.NotCapturableError`, ``failed`` for any other, with its message."""
    record.outcome = "not_capturable" if isinstance(exc, NotCapturableError) else "failed"
    record.message = str(exc)


class PendingPlan(NamedTuple):
    """A replan made in the loop, waiting for its compute budget to pass."""

    step: int  #: the simulation step at which it takes effect
    ref: ReplayReference  #: its reference (MuJoCo's inverse dynamics of the new plan)
    plan: object  #: the new plan (:class:`~walkgen.planner.Plan`)
    record: ReplanRecord
    k: int  #: the sample of the plan's grid at which it takes effect


class StateFromOffsets:
    """The state handed to the planner (module docstring): the tracked plan's at t_j with the
    measured CoM offset from the soles, and its velocity."""

    def __init__(self, robot):
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()

        self.pin = pin
        self.sole_ids = [self.model.getFrameId(robot.sole_frames[s]) for s in SIDE_ORDER]

    def com_from_soles(self, q: np.ndarray, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal (c - a, ċ) (2,) [m, m/s] of (q, v), with the anchor weights w (2,)."""
        pin = self.pin
        c = pin.centerOfMass(self.model, self.data, q, v)
        pin.updateFramePlacements(self.model, self.data)
        a = sum(w[i] * self.data.oMf[f].translation for i, f in enumerate(self.sole_ids))
        return (c - a)[:2].copy(), self.data.vcom[0][:2].copy()

    def state(self, plan, t: float, dc: np.ndarray, dcdot: np.ndarray):
        """The :class:`~walkgen.planner.replan.RobotState` at ``t`` of ``plan`` (a Plan or PlanTable)
        whose CoM is off the plan's by ``dc`` and ``dcdot`` (n_i,) horizontally."""
        pin = self.pin
        source = PlanSource.of(plan, self.robot)
        k = source.node(t)
        dae = DaeSystem(self.robot, source.gait(), posture_joints=self.robot.posture_joints)
        n = dae.n_i
        q0, v0 = source.q[k], source.v[k]
        c = dae.constraints
        c.at(q0)
        T = dae.tangent()
        Jc = pin.jacobianCenterOfMass(self.model, self.data, q0)[:n] @ T  # ∂c/∂χ (n_i x n_i)
        dchi = np.linalg.solve(Jc, dc[:n])
        ref_pos = c.references(np.array([source.t[k]])).pos[0]
        dchi_dot = np.linalg.solve(Jc, dcdot[:n])
        q = dae.position_analysis(c.independent() + dchi, ref_pos, q0, float(source.t[k]))
        c.at(q)
        v = v0 + dae.tangent() @ dchi_dot  # eq. (17): the plan's velocity (central differences) plus the change
        return RobotState(q, v)


class ReplanningControl:
    """The stabilized controller with the walk replanned in the loop (module docstring).

    ``inner``: the :class:`~walkgen.validation.replay.StabilizedControl` that tracks the plan (None:
    the one the loop's options ask for, :func:`~walkgen.validation.replay.controller_for`, on the
    loop's sensor noise and seed, built when the loop starts); ``table``: the plan replayed (a
    :class:`~walkgen.planner.plan.PlanTable` with its ``plan.json``);
    ``nominal_model``: the MuJoCo model the replanned references are built on (the nominal one,
    as the first reference is: before model perturbations); ``budget`` [s]; ``state_source``.
    """

    def __init__(self, table, nominal_model, inner=None, *, budget: float = DEFAULT_REPLAN_BUDGET,
                 state_source: str = DEFAULT_STATE_SOURCE,
                 horizon: int = HORIZON_FOOTSTEPS, band: float = DCM_BAND):
        check_loop_settings()  # (module settings for studies: refused before the replay, not in it)
        check_replannable(table)  # a plan without the walk it follows: refused, not replayed unreplanned
        self.inner, self.table, self.nominal_model = inner, table, nominal_model
        self.budget, self.state_source, self.horizon, self.band = float(budget), state_source, horizon, band
        self.records: list[ReplanRecord] = []
        self.plans: list = []  #: the replanned plans that took effect, in order

    # ------------------------------------------------------------------ Controller
    def start(self, loop) -> None:
        # here, not at the top: an import cycle (validation -> validation.api -> validation.replanning)
        from walkgen.validation.replay import StabilizedControl, controller_for

        self.loop = loop
        if self.inner is None:
            self.inner = controller_for(loop.opts, float(loop.m.opt.timestep), loop.sensor_noise, loop.seed)
        if not isinstance(self.inner, StabilizedControl):
            raise TypeError("ReplanningControl wraps the stabilized controller (replan needs the stabilizer)")
        self.inner.start(loop)
        self.rr = loop.rr
        self.states = StateFromOffsets(self.rr.robot)
        self.current = self.table  #: the plan being tracked (PlanTable, then Plan)
        self.ref = loop.ref
        self.pending: PendingPlan | None = None
        self.touchdowns = self._touchdowns(self.table)
        self.touchdown_due = False  # a touchdown passed while the planner was busy
        self.busy_until = 0  # sample before which the planner is still busy with the last replan
        self.settle_until = 0  # sample before which no band replan is decided (BAND_SETTLE_TIME_CONSTANTS)

    def command(self, step: int, t: float, planned: np.ndarray) -> np.ndarray:
        loop = self.loop
        if self.pending is not None and step >= self.pending.step:
            spliced = splice_reference(self.ref, self.pending.ref, self.pending.k)  # the last plan, then the new one
            if self._is_stale(spliced):
                self.pending = None
            else:
                self._take_effect(step, spliced)
        out = self.inner.command(step, t, loop.ctrl[step])  # its tick's sensors read first
        if step % loop.substeps == 0 and loop.fall is None:  # a fallen robot is not replanned
            self._decide(step // loop.substeps, t)
        return out

    def after_step(self, step: int) -> None:
        self.inner.after_step(step)

    def effort(self) -> dict | None:
        return self.inner.effort()

    def estimator_errors(self, until: float) -> dict:
        return self.inner.estimator_errors(until)

    def estimate_columns(self) -> dict:
        return self.inner.estimate_columns()

    # ------------------------------------------------------------------ decisions
    def _touchdowns(self, plan) -> set:
        """Sample indices (of the loop's grid) of the planned touchdowns of ``plan`` (its
        ``plan.json`` footsteps' ``touch_down_s``)."""
        t0, h = float(self.table.t[0]), self.table.dt
        return {int(round((fs["touch_down_s"] - t0) / h)) for fs in self._meta(plan).get("footsteps", ())
                if fs.get("step", 0) >= 1}

    def _offsets(self, k: int, ref: ReplayReference | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(Δc, Δċ) (2,) of the state now against the tracked plan's at sample k (module docstring;
        ``ref``: against that reference instead)."""
        ref = self.ref if ref is None else ref
        rr, d = self.rr, self.loop.d
        fz = ref.grf[k, :, 2]
        w = fz / fz.sum() if fz.sum() > 0 else np.full(2, 0.5)
        if self.state_source == "estimator":  # from the sensors only: this tick's estimate
            est = self.inner.estimate
            r, cd = (est.com - w @ est.soles)[:2].copy(), est.com_velocity[:2].copy()
        else:  # MuJoCo's state
            q, v = rr.from_mujoco(d.qpos, d.qvel)
            r, cd = self.states.com_from_soles(q, v, w)
        r_plan, cd_plan = self.states.com_from_soles(ref.q[k], ref.v[k], w)
        return r - r_plan, cd - cd_plan

    def _dcm(self, dc: np.ndarray, dcdot: np.ndarray) -> np.ndarray:
        """The DCM offset Δc + Δċ/ω (n,) [m] of the offsets (Δc, Δċ) (2,) (a planar robot's x only)."""
        n = 1 if self.rr.planar else 2
        return (dc + dcdot / self.inner.stabilizer.omega)[:n]

    def _dcm_offset(self, k: int, ref: ReplayReference | None = None) -> np.ndarray:
        """The DCM offset (n,) [m] of the state now from ``ref``'s (None: the tracked plan's) at sample k."""
        return self._dcm(*self._offsets(k, ref))

    def _is_stale(self, spliced: ReplayReference) -> bool:
        """Whether the pending plan, now due (``spliced``: the tracked reference with it from its
        effect sample on), is a band replan the robot has moved away from (:func:`keeps_last_plan`);
        if so it is recorded ``stale``."""
        record, k = self.pending.record, self.pending.k
        if record.reason != "dcm_band" or not STALE_BAND_REPLANS:
            return False
        last = self._dcm_offset(k)
        new = self._dcm_offset(k, spliced)
        if not keeps_last_plan(last, new):
            return False
        record.outcome = "stale"
        record.message = (f"when it was due (t = {float(self.ref.t[k]):.3f} s) the robot's DCM was "
                          f"{np.linalg.norm(last) * 1e3:.1f} mm from the last plan's and "
                          f"{np.linalg.norm(new) * 1e3:.1f} mm from the new plan's: the offset it answered "
                          f"was corrected meanwhile; the last plan kept (STALE_BAND_REPLANS)")
        return True

    def _decide(self, k: int, t: float) -> None:
        ref = self.ref
        T_plan = self.table.t.size
        if k in self.touchdowns:
            self.touchdown_due = True
        if k >= T_plan - 4 or self.pending is not None or k < self.busy_until:
            return
        reason = "touchdown" if self.touchdown_due else None
        self.touchdown_due = False
        if reason is None and k < self.settle_until:
            return
        dc, dcdot = self._offsets(k)
        dxi = self._dcm(dc, dcdot)
        if reason is None and np.max(np.abs(dxi)) > self.band:
            reason = "dcm_band"
        if reason is None:
            return
        self._replan(k, float(ref.t[k]), reason, dc, dcdot, dxi)

    def _replan(self, k: int, t: float, reason: str, dc, dcdot, dxi) -> None:
        before = remaining_footsteps(self._meta(self.current), t)
        record = ReplanRecord(t_s=t, reason=reason, outcome="replanned", budget_s=self.budget, compute_s=0.0,
                              effect_t_s=None, dcm_offset_m=[float(x) for x in dxi], footsteps_before=before,
                              footsteps_after=[], state_source=self.state_source)
        started = time.perf_counter()
        plan = new_ref = None
        left_out = False
        try:
            state = self.states.state(self.current, t, dc, dcdot)
            plan = replan_walk(self.current, t, state, self._footsteps_for(t, reason), horizon=self.horizon,
                               robot=self.rr.robot, latency=self.budget, capture_retries=LOOP_CAPTURE_RETRIES,
                               joint_limit_margin=LOOP_JOINT_LIMIT_MARGIN)
        except (WalkgenError, PositionAnalysisError) as exc:
            _kept_last_plan(record, exc)
        if plan is not None:
            # a plan left to the stabilizer is not tracked: no reference is built for it
            left_out = (reason == "dcm_band" and not steps_differently(plan.meta["replan"])
                        and not adopts_stepless(dxi, walk_heading(self._meta(self.current), t)))
            if not left_out:
                try:
                    new_ref = plan_reference(plan, self.rr, self.nominal_model, self.loop.opts.contact_height,
                                             self.ref.terrain)
                except (WalkgenError, PositionAnalysisError) as exc:
                    _kept_last_plan(record, exc)
                    plan = None
        record.compute_s = time.perf_counter() - started
        self.records.append(record)
        k_effect = min(k + int(math.ceil(self.budget / self.ref.dt - 1e-9)), self.ref.t.size - 1)
        self.busy_until = k_effect  # a failed replan took its time too
        if plan is None:
            return
        info = plan.meta["replan"]
        record.footsteps_after = remaining_footsteps(plan.meta, t)
        record.capture_step_moved_m = info.get("capture_step_moved_m")
        record.capture_timing = info.get("capture_timing")
        record.newton_iterations = int(plan.meta["solver"]["newton_iterations"])
        record.footsteps_after_horizon = len(info.get("footsteps_after_horizon") or ())
        every = max(1, int(round(HORIZON_PATH_PERIOD / self.ref.dt)))
        keep = np.unique(np.r_[np.arange(0, plan.t.size, every), plan.t.size - 1])
        plane = plan.zmp_plane if plan.zmp_plane is not None else np.zeros(plan.t.size)
        record.horizon_zmp = [[round(float(plan.t[i]), 9), round(float(plan.zmp_ref[i, 0]), 5),
                               round(float(plan.zmp_ref[i, 1]) if plan.zmp_ref.shape[1] > 1 else 0.0, 5),
                               round(float(plane[i]), 5)] for i in keep]
        if left_out:
            record.outcome = "not_adopted"
            across = " and the DCM offset lies across the walk's heading" if STEPLESS_BAND_REPLANS == "sagittal" else ""
            record.message = (f"the capture needs no step moved or retimed, only the desired ZMP inside the "
                              f"support{across}: left to the stabilizer, which tracks the last plan "
                              f"(STEPLESS_BAND_REPLANS = {STEPLESS_BAND_REPLANS!r})")
            return
        loop = self.loop
        self.pending = PendingPlan(k_effect * loop.substeps, new_ref, plan, record, k_effect)

    def _footsteps_for(self, t: float, reason: str):
        """The footsteps a replan at ``t`` (for ``reason``) plans over; None: the tracked plan's own
        (a command source regenerates them: :mod:`walkgen.validation.commanded`)."""
        return None

    def _take_effect(self, step: int, spliced: ReplayReference) -> None:
        """The pending plan becomes the tracked one from sample ``k_effect`` on (``spliced``: the
        tracked reference with it from there): the servo references, the stabilizer's plan and the
        fall checks switch to it."""
        # here, not at the top: an import cycle (validation -> validation.api -> validation.replanning)
        from walkgen.validation.replay import interpolate_references

        plan, record, k = self.pending.plan, self.pending.record, self.pending.k
        self.pending = None
        loop = self.loop
        rr = self.rr
        q_ref, v_ref, tau_ff = interpolate_references(spliced, loop.substeps, loop.settle_samples,
                                                      spliced.q[:, rr.q_index], spliced.v[:, rr.v_index])
        if not loop.opts.feedforward:
            tau_ff = np.zeros_like(tau_ff)
        loop.ctrl[step:] = (tau_ff + loop.kp * q_ref + loop.kd * v_ref)[step:]
        self.inner.stabilizer.follow(spliced)
        loop.falls.ref = spliced
        self.ref = spliced
        self.current = plan
        self.plans.append(plan)
        self.touchdowns = self._touchdowns(plan)
        record.effect_t_s = float(spliced.t[k])
        if record.reason == "dcm_band" and settles_after(record.dcm_offset_m,
                                                         walk_heading(self._meta(plan), record.t_s)):
            self.settle_until = k + settle_samples(self.inner.stabilizer.omega, self.ref.dt)

    @staticmethod
    def _meta(plan) -> dict:
        return plan.meta or {}

    def replans(self) -> list[dict]:
        return [r.to_dict() for r in self.records]

    def took_effect(self) -> bool:
        """Whether a replan took effect: the plan tracked is then not the plan given."""
        return any(r.effect_t_s is not None for r in self.records)
