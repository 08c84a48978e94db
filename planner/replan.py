r"""Replanning: a plan that starts from a state (position and velocity) at a time t of a walk.

The same DAE as :mod:`walkgen.planner.bvp` (driving constraints and the multibody ZMP of the
sampled motion at every node), on the nodes from the junction t_j to the end, with other
boundary conditions (``docs/replanning.md`` has the derivation and the count):

* **Junction.** The configuration q_j is the state's. The velocity enters through a ghost node
  before it, :math:`q_{j-1} = q_j \oplus (q_{j+1} \ominus q_j - 2 h v)`, so that the central
  difference at t_j, the plan's velocity (:func:`~walkgen.planner.discrete.finite_difference_velocity`),
  is the state's v whatever q_{j+1} is. It generalises the mirrored ghost of a plan that starts
  at rest (v = 0 gives q_{j-1} = q_{j+1}).
* **Rows and unknowns.** The ZMP rows at t_j .. t_N (n_i each), the constraint rows at
  t_{j+1} .. t_N, rest at t_N (mirrored end); the unknowns q_{j+1} .. q_N. One ZMP row per
  horizontal axis is left over: the desired ZMP over the rest of the current support phase gains
  an unknown amplitude α (n_i) times the decaying profile b(t) = 1 - smoothstep((t - t_j) /
  (t_e - t_j)), solved in the same Newton. The Newton matrix is the block-tridiagonal one of
  :mod:`walkgen.planner.bvp` bordered by the junction's row and α's column; the border is
  eliminated by its Schur complement (:meth:`JunctionSolver.newton_step`).
* **Capture.** Before solving, the linear inverted pendulum says how far the state's divergent
  component of motion ξ = c + ċ/ω is from the plan's, and which α absorbs it. If the ZMP would
  leave the support polygon (less :data:`ZMP_MARGIN` from its edge), α is taken at the edge and
  the next footstep is moved by what is left (:func:`capture_step`); a step out of reach or into
  the other foot raises :class:`~walkgen.errors.NotCapturableError`. The exact solve then checks
  the polygon again.

Entry point: :func:`replan_walk`; the API's door is ``walkgen.replan``.
"""

from __future__ import annotations

import dataclasses
import os
import time
import types
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline
from scipy.linalg import solve_banded
from scipy.spatial import ConvexHull

from walkgen.errors import (
    ConfigError,
    ConvergenceError,
    JointLimitError,
    NotCapturableError,
    PlanFileError,
    ReplanError,
    ResourceError,
    UnreachableStepError,
)
from walkgen.inputs import describe, finite_number, real_array
from walkgen.models.registry import load_robot, robot_of_plan
from walkgen.models.robot import Robot
from walkgen.models.terrain import tread_boxes
from walkgen.planner.api import (
    CONSTRAINT_TOL,
    check_memory,
    initial_guess,
    memory_shortfall,
    standing_guess,
    terrain_record,
    walk_extent,
)
from walkgen.planner.bvp import BvpSolver, Nodes
from walkgen.planner.constraints import PostureRow
from walkgen.planner.dae import DaeSystem, PositionAnalysisError
from walkgen.planner.discrete import BodySet, discrete_zmp, finite_difference_velocity
from walkgen.planner.feasibility import (
    FOOT_GAP,
    check_joint_limits,
    check_leg_clearance,
    check_pendulum,
    check_treads,
    check_walk,
    name_the_stall,
    onto_terrain,
    refuse_blocked_by_reach,
    tread_refusal,
)
from walkgen.planner.gait import OTHER, GaitReference, Phase, Trajectory, smoothstep, smoothstep7, swing_forward
from walkgen.planner.kinematics import BatchKinematics
from walkgen.planner.plan import Plan, PlanTable, previous_node, read_plan_csv
from walkgen.planner.terrain import sole_polygon, swing_clearance
from walkgen.planner.tolerance import tolerances
from walkgen.planner.walk import Footstep, WalkDescription, parse_footsteps, whole_periods
from walkgen.planner.zmp import GRAVITY

#: [s] shortest window for the ZMP's unknown amplitude: a junction closer than this to the end of
#: its support phase lets the amplitude act over the next phase too.
MIN_WINDOW = 0.1
#: [m] the capture rule keeps the shifted ZMP this far inside the support polygon's edge.
ZMP_MARGIN = 0.01
#: [m, rad] largest driving-constraint residual of a given state: the next node holds the
#: prescribed motions exactly, so a state off them by d jumps by d in one sample period.
STATE_TOLERANCE = 1e-4
#: the legs' clearance of a plan whose footsteps the capture rule moved is checked every this many samples
LEG_CHECK_EVERY = 4
#: exact solves the capture rule may take to bring the ZMP inside the support polygon.
CAPTURE_ROUNDS = 3
#: smallest effect of the next footstep's place on the weighed desired ZMP, as a share of the
#: amplitude's (B_step / B_alpha, :func:`capture_step`) for which the rule moves it: below, the step
#: lands after the window and the move the formula gives is meaningless (-10.5 m for a horizon of
#: one footstep replanned in the double support before the next; pushed states give 0.10-0.5)
STEP_INFLUENCE_MIN = 0.02
#: share of the rest of a crossing swing (from the bend to touch-down) spent moving forward only: the
#: move across the stance foot starts after it (:class:`RetargetedGait`, ``docs/replanning.md``)
CROSSING_FORWARD_SHARE = 0.3
#: shares of the swing after a crossing step (the old stance foot's) over which it moves across its
#: heading (the first) and along it (the last): it steps out behind the crossed foot, then forward
UNCROSSING_ACROSS = 0.4
UNCROSSING_ALONG = 0.8
#: [m] a crossing step lands this much further ahead of the stance sole than the soles' gap needs
CROSSING_AHEAD = 0.02
#: share of the rest of a bent swing that lands on another tread over which its height changes: a
#: swing up rises to its new apex over the first share, a swing down drops to its new tread over the
#: last share (:class:`RetargetedGait`); the move in x, y runs over the whole rest
TREAD_CHANGE_SHARE = 0.5
#: [m] how much further along its move the capture rule may put a footstep it moved off its tread, to
#: stand on the terrain: on the next tread (at its height, :data:`TREAD_INSET` inside its edges) or the
#: floor (:func:`~walkgen.planner.feasibility.onto_terrain`)
TREAD_SNAP_REACH = 0.15
#: [m] a footstep the capture rule puts onto a tread lies this far inside the tread's edges
TREAD_INSET = 0.01
#: [m] how far back along its move such a footstep may go instead, if nothing ahead within
#: :data:`TREAD_SNAP_REACH` stands on the terrain (a move past the tread's far edge, back onto it)
TREAD_SNAP_BACK = 0.05
#: [s] the pendulum's starting guess (:func:`_pendulum_guess`) starts from rest this long before the
#: junction, not at the walk's start: its cost does not grow with the walk behind the junction, and
#: the rest it starts from fades as e^{-ω t} (below 1e-4 of the offset after 3 s at ω ≈ 3.5/s).
PENDULUM_LOOKBACK = 3.0
#: [m, rad] tolerance of the warm start's projection onto the constraints. A node off by δ moves
#: the ZMP of the sampled motion by about δ z / (g h²) (3700 δ on Talos at h = 5 ms): the plans
#: from rest's 1e-5 let up to 4 cm of that noise into the first ZMP error, and a pushed state's
#: replan took 3 Newton steps instead of 2. 1e-7 keeps it below 0.4 mm, mostly at no extra
#: projection step (Newton on the projection converges quadratically: 1e-4 -> 5e-8 -> 1e-14).
WARM_START_TOL = 1e-7
#: [rad] the held joints of a state within this of their posture (and their velocity within this / h)
#: are taken as rigid (:meth:`JunctionSolver._make_held_joints_rigid`): a node off by δ moves the
#: sampled ZMP by about δ z / (g h²) (Talos 3700 δ m/rad), 4e-12 m at this. A plan's own states have
#: them exactly at the posture; an estimated state does not (then every body is solved for)
RIGID_TOL = 1e-15
#: the warm start's correction (:meth:`JunctionSolver._coarse_correction`) samples the ZMP at every this
#: many nodes (20 ms on Talos): every 8th aliased the swings' 1-2 mm ripple into it (warm start 1.9 mm
#: instead of 0.5-0.9 mm on Talos's horizons; every 2nd is no better and costs twice the projections)
COARSE_STRIDE = 4


@dataclass(frozen=True)
class RobotState:
    """Configuration q (nq,) and velocity v (nv,) in Pinocchio's conventions (free-flyer
    velocities in the base frame, as ``pin.difference``), SI units."""

    q: np.ndarray
    v: np.ndarray


@dataclass(frozen=True)
class PlanSource:
    """What replanning reads from the plan it starts from: its grid, configurations, velocities
    (central differences, as :class:`~walkgen.planner.plan.Plan` has them), walk and robot."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    walk: WalkDescription
    robot: Robot
    zmp_ref: np.ndarray  #: (T, 2) [m] the desired ZMP the plan follows
    #: swings this plan already bent at a junction, in order: {"step", "t_s", "from": (x, y, z, yaw)}
    retargets: tuple = ()
    #: footsteps beyond a receding horizon (planned later, not in ``walk``)
    pending: tuple = ()
    #: the walk's last footstep only closes a receding horizon (:func:`closing_step`)
    closing: bool = False
    #: [s] the stand at the end of the walk before a receding horizon shortened it (None: not shortened)
    stand_after: float | None = None
    #: the treads the plan walks on (its ``plan.json`` terrain, the floor left out; None: not recorded,
    #: built from the walk's footsteps). A replan keeps the first plan's treads while its footsteps move,
    #: so its gait is rebuilt on those, not on treads made from its own footsteps
    treads: tuple | None = None
    #: the velocity at the first sample is the plan's own (a table whose plan.json records the node before
    #: it, ``replan.previous_node``), not the rest a finite difference mirrors there
    first_velocity_known: bool = False

    @property
    def h(self) -> float:
        return float(self.t[1] - self.t[0])

    @classmethod
    def of(cls, plan: Plan | PlanTable, robot: Robot | None = None) -> PlanSource:
        """From a :class:`Plan` (in memory), a :class:`PlanTable` (a ``plan.csv`` with its
        ``plan.json``) or the path of a ``plan.csv``."""
        if isinstance(plan, (str, os.PathLike)):
            plan = read_plan_csv(plan)  # PlanFileError naming the file
        if isinstance(plan, Plan):
            walk = walk_of_meta(plan.meta, "the plan")
            # in memory, a replanned plan holds its velocity at its first sample (the state's)
            return cls(plan.t, plan.q, plan.v, walk, robot or load_robot(walk.robot), plan.zmp_ref[:, :2],
                       *_replan_history(plan.meta), treads=_plan_treads(plan.meta, "the plan"),
                       first_velocity_known=True)
        if isinstance(plan, PlanTable):
            walk = check_replannable(plan)
            robot = robot or robot_of_plan(plan)
            q = plan.q()
            before = previous_node(plan, robot)
            if before is None:
                v = finite_difference_velocity(robot.model, q, plan.dt)[0]
            else:  # a replanned plan starts moving: its plan.json's node before the junction gives the velocity
                v = finite_difference_velocity(robot.model, np.vstack([before, q]), plan.dt)[0][1:]
            zmp_ref = np.column_stack([plan.columns["zmp_ref_x"], plan.get("zmp_ref_y", np.zeros(len(q)))])
            return cls(plan.t, q, v, walk, robot, zmp_ref, *_replan_history(plan.meta),
                       treads=_plan_treads(plan.meta, plan.path), first_velocity_known=before is not None)
        raise ReplanError(f"replan: a plan is a Plan, a PlanTable or a plan.csv path, not {type(plan).__name__}")

    def node(self, t: float) -> int:
        """Index of the sample nearest ``t``; refuses a time outside the plan or too near its end."""
        if not finite_number(t, (int, float, np.integer, np.floating)):
            raise ReplanError(f"replan: t = {t!r} is not a finite time")
        t = float(t)
        inside = self.t[0] - self.h <= t <= self.t[-1] + self.h  # (before dividing: a far t's periods overflow)
        k = int(round((t - self.t[0]) / self.h)) if inside else -1
        if k < 0 or k > len(self.t) - 4 or abs(t - self.t[min(max(k, 0), len(self.t) - 1)]) > self.h:
            raise ReplanError(f"replan: t = {t:.4f} s is outside the plan: it runs from {self.t[0]:.3f} s to "
                              f"{self.t[-1]:.3f} s, and a replan needs at least 3 samples after t "
                              f"(t <= {self.t[-4]:.3f} s)")
        return k

    def state(self, k: int) -> RobotState:
        return RobotState(self.q[k].copy(), self.v[k].copy())

    def gait(self) -> GaitReference:
        """The references this plan followed: its walk's, with the swings it bent at a junction bent
        the same way (:class:`RetargetedGait`, oldest first)."""
        robot, size = self.robot, (self.robot.sole_length, self.robot.sole_width)
        walks = [self.walk]
        for r in reversed(self.retargets):  # the walk as it was before each bend
            steps = [dict(fs) for fs in walks[0].footsteps]
            x, y, z, yaw = r["from"]
            steps[r["step"] - 1].update(x=x, y=y, z=z, yaw=yaw)
            if "single_support_from" in r:  # the swing was retimed too
                steps[r["step"] - 1]["single_support"] = r["single_support_from"]
            walks.insert(0, walks[0].copy_with(footsteps=tuple(steps)))
        treads = None if self.treads is None else list(self.treads)
        gait = CachedShapesGait(walks[0], robot.foot_lateral, size, None, treads)
        uncrossing = ()  # the swings after the crossing steps bent so far
        for walk, r in zip(walks[1:], self.retargets):
            gait = RetargetedGait(walk, robot.foot_lateral, size, gait, r["t_s"], r["step"], None, treads,
                                  crossing=bool(r.get("crossing", False)), uncrossing=uncrossing,
                                  apex_change=float(r.get("apex_change_m", 0.0)))
            uncrossing = gait.uncrossing
        return gait


def _replan_history(meta: Mapping) -> tuple[tuple, tuple, bool, float | None]:
    record = meta.get("replan") or {}
    pending = tuple(Footstep(**fs) for fs in record.get("footsteps_after_horizon") or ())
    return (tuple(record.get("retargets") or ()), pending, bool(record.get("closing_step")),
            record.get("walk_stand_after_s"))


def _plan_treads(meta: Mapping | None, source: str) -> tuple | None:
    """The treads of a plan's ``terrain`` record (None if it records none)."""
    boxes = ((meta or {}).get("terrain") or {}).get("boxes") if isinstance(meta, Mapping) else None
    if boxes is None:
        return None
    try:
        return tuple(tread_boxes(boxes))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise PlanFileError(f"replan: the terrain recorded with {source} is malformed: {exc}") from None


def check_replannable(plan: Plan | PlanTable) -> WalkDescription:
    """The walk ``plan`` follows, or a :class:`~walkgen.errors.PlanFileError` unless it records what
    a replan of it needs: that walk (its ``plan.json``'s ``walk``, footsteps and timing, in a form
    this version reads). Checked before a replay that replans the plan, so that a plan made elsewhere
    without its ``plan.json`` is refused rather than replayed without a replan."""
    if isinstance(plan, PlanTable):
        if not plan.meta:
            raise PlanFileError(f"plan {plan.path!r} has no plan.json beside it: replanning needs the walk "
                                f"it follows (its footsteps and timing)")
        return walk_of_meta(plan.meta, plan.path)
    if isinstance(plan, Plan):
        return walk_of_meta(plan.meta, "the plan")
    raise ReplanError(f"replan: a plan is a Plan, a PlanTable or a plan.csv path, not {type(plan).__name__}")


def walk_of_meta(meta: Mapping, source: str) -> WalkDescription:
    """The walk a plan follows, from its ``plan.json`` (``meta["walk"]``), explicit footsteps kept."""
    data = dict(meta.get("walk") or {})
    if not data:
        raise PlanFileError(f"{source}: its plan.json records no walk: replanning needs its footsteps and timing")
    try:
        return WalkDescription.from_record(data, source)
    except (TypeError, ConfigError) as exc:
        raise PlanFileError(f"{source}: its plan.json's walk is not one this version reads ({exc})") from None


# ---------------------------------------------------------------------- references
def along_and_across(move: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """(the part along the heading ``yaw`` [rad], the part across it) of a horizontal ``move`` (2,) [m]."""
    heading = np.array([np.cos(yaw), np.sin(yaw)])
    along = heading * float(move @ heading)
    return along, move - along


class CachedShapesGait(GaitReference):
    """A :class:`GaitReference` on given treads (``boxes``: the first plan's, the terrain the robot
    walks on; None: built from the walk's footsteps, as a plan from rest does) that takes its swings'
    shapes (apex, delay, clearance: the costly part over terrain) from ``shapes``, a dict shared by
    the walks one replan tries, keyed on the swing's end poses, the foot lift and the treads.
    ``uncrossing``: the footsteps (1-based) whose swings uncross the feet after a crossing step
    (:meth:`_uncrossing`)."""

    def __init__(self, walk: WalkDescription, foot_lateral: dict, sole_size: tuple, shapes: dict | None = None,
                 boxes: list | None = None, uncrossing: tuple = ()):
        self._shapes = {} if shapes is None else shapes
        self._given_boxes = boxes
        self.uncrossing = tuple(sorted(set(uncrossing)))
        super().__init__(walk, foot_lateral, sole_size)

    def _foot(self, side: str, t: np.ndarray) -> Trajectory:
        out = super()._foot(side, t)
        for step in self.uncrossing:
            out = self._uncrossing(side, step, np.atleast_1d(np.asarray(t, dtype=float)), out)
        return out

    def _uncrossing(self, side: str, step: int, t: np.ndarray, out: Trajectory) -> Trajectory:
        """The swing of footstep ``step`` after a crossing step (the old stance foot's, uncrossing the
        feet): across its heading over the first :data:`UNCROSSING_ACROSS` of the swing (behind the
        crossed foot), along it over the last :data:`UNCROSSING_ALONG` (each by the gait's own
        forward profile)."""
        ph = next((p for p in self.phases if p.kind == "single" and p.step == step and p.swing == side), None)
        if ph is None:
            return out
        tau = (t - ph.t0) / ph.duration
        inside = (tau > 0.0) & (tau < 1.0)
        if not inside.any():
            return out
        along, across = along_and_across((ph.swing_to - ph.swing_from)[:2], ph.swing_to[3])
        a, f, T = UNCROSSING_ACROSS, UNCROSSING_ALONG, ph.duration
        sa, dsa, ddsa = swing_forward(np.clip(tau[inside] / a, 0.0, 1.0), ph.delay)
        sf, dsf, ddsf = swing_forward(np.clip((tau[inside] - (1 - f)) / f, 0.0, 1.0), ph.delay)
        out.pos[inside, :2] = ph.swing_from[:2] + sa[:, None] * across + sf[:, None] * along
        out.vel[inside, :2] = (dsa / (a * T))[:, None] * across + (dsf / (f * T))[:, None] * along
        out.acc[inside, :2] = (ddsa / (a * T) ** 2)[:, None] * across + (ddsf / (f * T) ** 2)[:, None] * along
        return out

    def _build(self) -> None:
        if self._given_boxes is not None:
            self.boxes = list(self._given_boxes)
        super()._build()

    def _swing_shape(self, pose_from, pose_to) -> tuple[float, tuple, float]:
        key = (np.asarray(pose_from, dtype=float).tobytes(), np.asarray(pose_to, dtype=float).tobytes(),
               self.walk.foot_lift, repr(self.boxes))
        if key not in self._shapes:
            self._shapes[key] = super()._swing_shape(pose_from, pose_to)
        return self._shapes[key]


class RetargetedGait(CachedShapesGait):
    """The gait of a walk whose swing in progress at ``t_junction`` lands elsewhere, or at another
    time, than first planned.

    Before ``t_junction`` the swinging sole follows its old path (``old``'s); from it to touch-down
    the move to the new target is added by a septic smoothstep s7, whose velocity, acceleration and
    jerk vanish at both ends, so the swing's references stay C3 at the junction. A swing that lands
    at t1' instead of t1 (the capture rule's timing, ``docs/replanning.md``) runs the rest of its old
    path on the warped clock τ(t) = t + (t1 - t1') s7((t - t_j) / (t1' - t_j)): τ(t_j) = t_j and
    τ(t1') = t1, with dτ/dt = 1 and its first two derivatives 0 at both ends, so the path stays C3 at
    the junction and touches down as the old one did. Every other reference is the new walk's. The
    bent swing keeps the old one's apex and delay, and its clearance from the treads is that of the
    bent path itself."""

    def __init__(self, walk: WalkDescription, foot_lateral: dict, sole_size: tuple, old: GaitReference,
                 t_junction: float, step: int, shapes: dict | None = None, boxes: list | None = None,
                 crossing: bool = False, uncrossing: tuple = (), apex_change: float | None = None):
        self.old, self.t_junction, self._step, self._swings = old, t_junction, step, 0
        #: a crossing step (the capture rule's): the move's part across the swing's heading waits until
        #: :data:`CROSSING_FORWARD_SHARE` of the rest of the swing is over (forward first, then across),
        #: and the next footstep's swing uncrosses the feet
        self.crossing = crossing
        super().__init__(walk, foot_lateral, sole_size, shapes, boxes,
                         tuple(uncrossing) + ((step + 1,) if crossing else ()))
        self.retarget = None  #: (side, phase, change of the target (x, y, z, yaw), old touch-down t1 [s])
        phase = next(p for p in self.phases if p.kind == "single" and p.step == step)
        before = next(p for p in old.phases if p.kind == "single" and p.step == step)
        delta = phase.swing_to - before.swing_to
        retimed = abs(phase.t1 - before.t1) > 1e-9
        bent = getattr(old, "retarget", None)  # the old swing already bent at an earlier junction: it keeps
        if np.any(delta) or retimed or (bent is not None and bent[1].step == step):  # its path, moved (maybe 0)
            self.retarget = (phase.swing, phase, delta, before.t1)
        #: [m] a swing onto another tread: the change of its apex, from the old swing's to the one a swing
        #: from its lift-off to the new target takes over the treads (the rise to it early, the rest late);
        #: ``apex_change`` given: a plan's record of it (:meth:`PlanSource.gait`)
        self.apex_change = 0.0 if apex_change is None else apex_change
        if apex_change is None and abs(delta[2]) > 1e-9:
            fresh = CachedShapesGait._swing_shape(self, phase.swing_from, phase.swing_to)[0]
            prior = old.apex_change if bent is not None and bent[1].step == step else 0.0
            self.apex_change = max(fresh - before.apex - prior, 0.0)
        if self.boxes and self.retarget is not None:  # the bent path's own clearance

            ts = np.linspace(phase.t0, phase.t1, 201)
            clear = swing_clearance(self._foot(phase.swing, ts).pos, phase.swing_from, phase.swing_to, self.boxes,
                                    self.sole_size)
            i = self.phases.index(phase)
            self.phases[i] = dataclasses.replace(phase, clearance=clear)
            self.retarget = (phase.swing, self.phases[i], delta, before.t1)

    def _swing_shape(self, pose_from, pose_to) -> tuple[float, tuple, float]:
        self._swings += 1
        if self._swings != self._step:
            return super()._swing_shape(pose_from, pose_to)
        ph = next(p for p in self.old.phases if p.kind == "single" and p.step == self._step)
        return ph.apex, ph.delay, float("inf")  # the bent swing: the old path's shape (its clearance: above)

    def _foot(self, side: str, t: np.ndarray) -> Trajectory:
        out = super()._foot(side, t)
        if self.retarget is None or side != self.retarget[0]:
            return out
        _, ph, delta, t1_old = self.retarget
        t = np.atleast_1d(np.asarray(t, dtype=float))
        inside = (t > ph.t0) & (t < ph.t1)
        if not inside.any():
            return out
        span = ph.t1 - self.t_junction
        s, ds, dds = smoothstep7((t[inside] - self.t_junction) / span)
        shift = t1_old - ph.t1  # the warped clock τ = t + shift s7 (0 if the timing stays)
        tau, dtau, ddtau = t[inside] + shift * s, 1.0 + shift * ds / span, shift * dds / span**2
        old = self.old._foot(side, tau)
        # the move by s7 over the rest of the swing; a crossing step's: only its part along the swing's
        # heading (and in z, yaw), the part across it by s7 over the last (1 - CROSSING_FORWARD_SHARE)
        ahead, across = delta, None
        if self.crossing:
            along, across_xy = along_and_across(delta[:2], ph.swing_to[3])
            ahead, across = delta.copy(), np.zeros_like(delta)
            ahead[:2], across[:2] = along, across_xy
        if abs(delta[2]) > 1e-9:  # onto another tread: the height by its own windows (below)
            ahead = ahead.copy()
            ahead[2] = 0.0
        out.pos[inside] = old.pos + s[:, None] * ahead
        out.vel[inside] = old.vel * dtau[:, None] + (ds / span)[:, None] * ahead
        out.acc[inside] = (old.acc * dtau[:, None] ** 2 + old.vel * ddtau[:, None]
                           + (dds / span**2)[:, None] * ahead)
        if abs(delta[2]) > 1e-9:
            # up to the new apex over the first share of the rest, the rest of the height change over the last
            share = TREAD_CHANGE_SHARE * span
            for amount, t0 in ((self.apex_change, self.t_junction),
                               (delta[2] - self.apex_change, ph.t1 - share)):
                if amount == 0.0:
                    continue
                z, dz, ddz = smoothstep7(np.clip((t[inside] - t0) / share, 0.0, 1.0))
                out.pos[inside, 2] += amount * z
                out.vel[inside, 2] += amount * dz / share
                out.acc[inside, 2] += amount * ddz / share**2
        if across is not None:
            t_c = self.t_junction + CROSSING_FORWARD_SHARE * span
            late = ph.t1 - t_c
            c, dc, ddc = smoothstep7(np.clip((t[inside] - t_c) / late, 0.0, 1.0))
            out.pos[inside] += c[:, None] * across
            out.vel[inside] += (dc / late)[:, None] * across
            out.acc[inside] += (ddc / late**2)[:, None] * across
        return out


def bump_basis(gait: GaitReference, t: np.ndarray, t_junction: float) -> tuple[np.ndarray, float]:
    """b(t) (T,) of the desired ZMP's unknown amplitude and the end t_e [s] of its window: 1 at the
    junction, falling by 1 - smoothstep to 0 at the end of the current support phase (of the next
    one too if fewer than :data:`MIN_WINDOW` seconds of it are left); 0 before the junction."""
    i = int(gait.phase_index(np.array([t_junction]))[0])
    end = gait.phases[i].t1
    if end - t_junction < MIN_WINDOW - 1e-9 and i + 1 < len(gait.phases):
        end = gait.phases[i + 1].t1
    end = min(end, float(t[-1]))
    b = 1.0 - smoothstep((t - t_junction) / (end - t_junction))[0]
    b[t < t_junction - 1e-9] = 0.0
    return b, end


def support_regions(gait: GaitReference, t: np.ndarray, planar: bool) -> tuple[np.ndarray, list]:
    """The support polygon at each time of ``t`` as half-planes: (phase index per time, {phase
    index: (A, c)}) with A p <= c inside, unit normals (planar: the x interval). The soles in
    contact do not move within a phase, so one polygon per phase."""
    L, W = gait.sole_size
    index = gait.phase_index(t)
    regions = {}
    for i in np.unique(index):
        ph = gait.phases[int(i)]
        tm = np.array([0.5 * (ph.t0 + ph.t1)])
        poses = [gait._foot(side, tm).pos[0] for side in ph.stance]
        if planar:
            lo = min(p[0] for p in poses) - L / 2
            hi = max(p[0] for p in poses) + L / 2
            regions[int(i)] = (np.array([[1.0], [-1.0]]), np.array([hi, -lo]))
            continue

        corners = np.vstack([sole_polygon(p, (L, W)) for p in poses])
        eq = ConvexHull(corners).equations  # n . p + d <= 0 inside, |n| = 1
        regions[int(i)] = (eq[:, :2], -eq[:, 2])
    return index, regions


def polygon_margin(index: np.ndarray, regions: dict, p: np.ndarray) -> np.ndarray:
    """Signed distance [m] of points p (T, n_i) to the edge of their support polygon (> 0 inside)."""
    out = np.empty(len(p))
    for i, (A, c) in regions.items():
        mask = index == i
        out[mask] = np.min(c[None, :] - p[mask] @ A.T, axis=1)
    return out


def largest_fraction(index, regions, p: np.ndarray, shift: np.ndarray, margin: float) -> float:
    """Largest λ in [0, 1] with p + λ shift inside every polygon less ``margin`` (p (T, n_i) inside it)."""
    lam = 1.0
    for i, (A, c) in regions.items():
        mask = index == i
        if not mask.any():
            continue
        room = c[None, :] - margin - p[mask] @ A.T  # (n, faces)
        push = shift[mask] @ A.T
        out = push > 1e-15
        if out.any():
            lam = min(lam, float(np.min(np.maximum(room[out], 0.0) / push[out])))
    return max(lam, 0.0)


# ---------------------------------------------------------------------- warm starts
class WarmStartFailed(Exception):
    """The warm start cannot be made from the state (internal: the solver starts cold instead)."""


@dataclass(frozen=True)
class WarmStart:
    """An earlier plan on the solver's grid: its configurations (T, nq) (NaN where it has none),
    where they follow this walk's prescribed motions (``given``, T), its desired ZMP (T, n_i) [m]
    and amplitude (n_i) [m], and its χ̇ at the junction (n_i) [m/s]."""

    q: np.ndarray
    given: np.ndarray
    zmp_ref: np.ndarray
    bump: np.ndarray
    chi_rate: np.ndarray
    end_rate: np.ndarray  #: (n_i) [m/s] its χ̇ at the grid's last time (0 where it is at rest)


def pendulum_change(t: np.ndarray, omega: float | np.ndarray, dp: np.ndarray, basis: np.ndarray, rate: np.ndarray,
                    end_rate: np.ndarray, offset: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The linear inverted pendulum's version of the junction problem, for a change: Δχ (T, n_i)
    and Δα (n_i) with Δχ - Δχ̈/ω² = Δp + Δα b at nodes 1.. (central differences), Δχ = ``offset``
    (default 0) at the junction (node 1), the ghost at Δχ_2 - 2 h ``rate`` (the change of the junction's velocity)
    and the end's ghost at Δχ_{N-1} + 2 h ``end_rate`` (the change of velocity that brings the
    earlier plan to rest there): a tridiagonal system bordered by Δα's column, per axis (``omega``
    [1/s] one, or one per axis), solved for the right-hand side and Δα's column, then the junction's
    row for Δα."""
    T, ni = dp.shape
    h = float(t[1] - t[0])
    omegas = np.broadcast_to(np.asarray(omega, dtype=float), (ni,))
    n = T - 2  # unknowns Δχ_2 .. Δχ_{T-1} (rows: nodes 2 .. T-1, tridiagonal), then Δα (row: the junction's)
    off = np.zeros(ni) if offset is None else np.asarray(offset, dtype=float)
    out, bump = np.zeros((T, ni)), np.zeros(ni)
    for i in range(ni):
        c = 1.0 / (omegas[i] * h) ** 2
        bands = np.empty((3, n))
        bands[0], bands[1], bands[2] = -c, 1 + 2 * c, -c
        bands[2, -2] = -2 * c  # the last row: the mirrored end
        rhs = np.column_stack([dp[2:, i], basis[2:]])
        rhs[0, 0] += c * off[i]  # node 2's neighbour Δχ_1, known
        rhs[-1, 0] += 2 * h * c * end_rate[i]  # -c Δχ_N+1 = -c Δχ_N-1 - 2 h c end_rate
        Y = solve_banded((1, 1), bands, rhs)
        # the junction's row: (1 + 2c) Δχ_1 - c Δχ_0 - c Δχ_2 - b_1 Δα = Δp_1, Δχ_0 = Δχ_2 - 2 h rate
        r0 = dp[1, i] - (1 + 2 * c) * off[i] - 2 * h * c * rate[i]
        bump[i] = (r0 + 2 * c * Y[0, 0]) / (-2 * c * Y[0, 1] - basis[1])
        out[2:, i] = Y[:, 0] + bump[i] * Y[:, 1]
    out[1] = off
    out[0] = out[2] - 2 * h * rate
    return out, bump


# ---------------------------------------------------------------------- the solver
#: (model id, rigid joints, posture) -> (model, lumped BodySet, BatchKinematics skipping the rigid
#: joints): made once per robot and posture in a process (3 ms on Talos), not at every replan
_RIGID_BODIES: dict = {}


class JunctionSolver(BvpSolver):
    """The full-space Newton of :class:`~walkgen.planner.bvp.BvpSolver` on the grid ``t`` = (t_j - h,
    t_j, ..., t_N): node 0 is the ghost, node 1 the junction (q = ``state.q``), nodes 2.. unknown;
    plus the amplitude α (n_i) of the desired ZMP's profile ``basis`` (T,).

    ``warm``: a :class:`WarmStart` (configurations of an earlier plan) or None: start from the
    position analysis at the pendulum's χ (``chi_guess()``), as :func:`~walkgen.planner.plan_walk` does."""

    def __init__(self, dae: DaeSystem, t: np.ndarray, state: RobotState, basis: np.ndarray,
                 chi_guess: Callable[[], tuple], warm: WarmStart | None = None,
                 zmp_offset: np.ndarray | None = None, previous: np.ndarray | None = None, **options):
        super().__init__(dae, t, **options)
        #: the sample before the junction, held instead of the ghost (``hold_previous``): None, the ghost
        self.previous = None if previous is None else np.array(previous, dtype=float)
        if zmp_offset is not None:  # (T, 2) [m] added to the gait's desired ZMP (an earlier replan's shift)
            self.zmp_ref = Trajectory(self.zmp_ref.pos + zmp_offset, self.zmp_ref.vel, self.zmp_ref.acc)
        self.state = state
        self.chi_guess = chi_guess  #: () -> (χ (T, n_i), α (n_i)) to start from without an earlier plan
        self.basis = basis
        self.warm = warm
        self.bump = np.zeros(self.n_i)  #: [m] α at the point last swept
        self._from_bump, self._dbump = self.bump, np.zeros(self.n_i)
        self.started = "cold"  #: how :meth:`start` found the starting configurations
        #: the warm start's placements (T, njoints, 4, 4) at its configurations, the ghost's row not
        #: (the first :meth:`sweep` takes them instead of a kinematics sweep)
        self._start_placements = None
        #: the held joints made rigid (:meth:`_make_held_joints_rigid`): their q indices and values
        self.rigid_q, self.rigid_values = None, None
        self._make_held_joints_rigid()

    def _make_held_joints_rigid(self) -> None:
        """If the state (and the held previous sample) has the held joints at their posture, to
        round-off (:data:`RIGID_TOL` rad, :data:`RIGID_TOL` / h rad/s), they stay there at every
        node: the held subtrees are rigid bodies on the joints that carry them. The ZMP and its
        Jacobian are then those of the lumped bodies (:meth:`BodySet.lumped
        <walkgen.planner.discrete.BodySet.lumped>`: the same numbers to round-off, over fewer
        bodies), and the kinematics skips the rigid joints (no constraint reads them). Talos: 33
        bodies -> 16, 34 joints -> 14."""
        posture = next((r for r in self.dae.constraints.rows if isinstance(r, PostureRow)), None)
        if posture is None or not self.kinematics.vectorised:
            return
        model = self.dae.model
        held = self.bodies.joint_of_v[posture.v_index]
        rigid = BodySet.rigid_joints(model, held)
        keep = np.isin(held, list(rigid))
        if not keep.any():
            return
        iq, iv, values = posture.q_index[keep], posture.v_index[keep], posture.values[keep]
        samples = [self.state.q] + ([] if self.previous is None else [self.previous])
        if (max(float(np.max(np.abs(q[iq] - values))) for q in samples) > RIGID_TOL
                or float(np.max(np.abs(self.state.v[iv]))) > RIGID_TOL / self.h):
            return
        q_ref = self.dae.robot.q_neutral.copy()
        q_ref[iq] = values
        key = (id(model), rigid, q_ref.tobytes())
        entry = _RIGID_BODIES.get(key)
        if entry is None or entry[0] is not model:  # (a model at a reused id is another model)
            entry = _RIGID_BODIES[key] = (model, BodySet.lumped(model, held, q_ref),
                                          BatchKinematics(model, skip=rigid))
        _, self.bodies, self.kinematics = entry
        self.rigid_q, self.rigid_values = iq, values

    # ------------------------------------------------------------------ junction
    def ghost(self, q_next: np.ndarray) -> np.ndarray:
        """q_{j-1} = q_j ⊕ (q_{j+1} ⊖ q_j - 2 h v): the central difference at the junction is v."""
        if self.previous is not None:
            return self.previous
        model, q0 = self.dae.model, self.state.q
        return pin.integrate(model, q0, pin.difference(model, q0, q_next) - 2 * self.h * self.state.v)

    def ghost_jacobian(self, q_next: np.ndarray) -> np.ndarray:
        """∂q_{j-1}/∂q_{j+1} (nv, nv), tangent to tangent (the identity on vector spaces; 0 for a
        held previous sample)."""
        if self.previous is not None:
            return np.zeros((self.dae.model.nv, self.dae.model.nv))
        model, q0 = self.dae.model, self.state.q
        w = pin.difference(model, q0, q_next) - 2 * self.h * self.state.v
        return (pin.dIntegrate(model, q0, w, pin.ArgumentPosition.ARG1)
                @ pin.dDifference(model, q0, q_next, pin.ArgumentPosition.ARG1))

    lazy_jacobians = True  # a warm start is often the solution (0 Newton steps)
    #: from the pendulum (and from the warm start of before, 3 cm off) the second step leaves 2e-8 m
    #: from 4e-5 m: the stale-G prediction for the third, 1.1e-11 m, missed the plans from rest's 10×
    #: margin by a hair, and G kept gives 2.4e-11 m (tolerance 1e-10; 1.07-1.12× faster). From the warm
    #: start of now (0.7-1.3 mm) the second step, from 3e-8-1e-7 m, is predicted at 1e-12-5e-12 m and
    #: leaves 4e-12-6e-11 m with G kept (8 % faster than a fresh G); the prediction is up to 35×
    #: optimistic there (from a 2 mm start it left 1.1e-10-5.4e-10 m), so a start much worse than the
    #: bench's takes a third step, as before
    stale_margin = 3.0

    def sweep(self, q: np.ndarray, jacobians: bool, known: tuple | None = None) -> Nodes:
        """:meth:`BvpSolver.sweep` with the junction and the ghost put in, the profile's amplitude
        taken off the ZMP error, and the rows not imposed (the ghost's, the junction's Φ) zeroed.
        The first sweep after a warm start reuses its placements (only the ghost's computed)."""
        q = np.array(q, copy=True)
        q[1] = self.state.q
        q[0] = self.ghost(q[2])
        if self.rigid_q is not None:  # exactly at the posture after the junction (they are to round-off): rigid
            q[2:, self.rigid_q] = self.rigid_values
        placements, self._start_placements = self._start_placements, None
        if placements is not None:
            placements[0] = self.kinematics(q[:1], False)[0][0]
        nodes = super().sweep(q, jacobians, placements=placements)
        nodes.zmp_error = nodes.zmp_error - self.basis[:, None] * self.bump[None, :]
        nodes.zmp_error[0] = 0.0
        nodes.phi = nodes.phi.copy()
        nodes.phi[:2] = 0.0
        return nodes

    def trial(self, nodes: Nodes, dq: np.ndarray, alpha: float, jacobians: bool) -> Nodes:
        self.bump = self._from_bump + alpha * self._dbump
        return super().trial(nodes, dq, alpha, jacobians)

    # ------------------------------------------------------------------ start
    def start(self, chi: np.ndarray) -> tuple[np.ndarray, None]:
        """The warm start (:meth:`_warm`), else (or if it fails) the cold start of
        :meth:`BvpSolver.start` at ``chi_guess()`` (the argument ``chi`` is not used)."""
        if self.warm is not None:
            try:
                q = self._warm(self.warm)
                self.started = "warm"
                return q, None
            except (PositionAnalysisError, WarmStartFailed, np.linalg.LinAlgError):  # (a singular pendulum too)
                self.started = "cold (the warm start failed)"
        chi, self.bump = self.chi_guess()
        return super().start(chi)[0], None

    def _warm(self, warm: WarmStart) -> np.ndarray:
        """The earlier plan's configurations moved to a target χ (``docs/replanning.md``, "Speed"):
        χ_old + Δχ, Δχ the answer of the sampled motion's own pendulum (:meth:`_pendulum_response`:
        Δzmp = A Δχ - B Δχ̈ at the state) to the change of desired ZMP and of the junction's velocity
        (:func:`pendulum_change`, which also gives the amplitude to start from); where the new walk
        parts from the earlier plan (a horizon that stops where the plan walks on, a footstep the plan
        does not make), to the new walk's own pendulum (:meth:`_parted_change`). Then projected onto
        the constraints (position analysis, all nodes at once) at every :data:`COARSE_STRIDE`-th
        node, the target corrected by the pendulum for the ZMP sampled there
        (:meth:`_coarse_correction`), those nodes projected again, and the others started from cubic
        splines through them (of the change from the earlier plan where it gives the motion, of the
        configurations where it does not) and projected. Where the new walk follows the earlier plan
        throughout (a pushed state's replan of the same footsteps) the linear pendulum and no
        correction, as before: the change there is the junction's velocity, the sampled motion's
        pendulum started no closer on Talos (2.6-8.8 mm off against 1.2-12 mm) and took a Newton step
        more on the paper biped from standing, and the correction saved no Newton step on Talos's
        1300-1700 nodes."""
        q = np.where(np.isfinite(warm.q), warm.q, np.nan)
        have = np.all(np.isfinite(q), axis=1)
        have[:2] = True
        q[:2] = self.state.q
        last = int(np.flatnonzero(have)[-1])
        q[~have] = q[last]
        H, _ = self.kinematics(q, False)
        phi, chi_old, _, _ = self.dae.constraints.evaluate(q, H, self.ref.pos, None, self.t)
        c = self.dae.constraints
        c.at(self.state.q)
        rate = c.independent_jacobian() @ self.state.v - warm.chi_rate
        hold = ~warm.given
        hold[:2] = False
        gain, omega = np.ones(self.n_i), self.omega()
        if hold.any():
            alpha, beta = self._pendulum_response(self.state.q)
            gain = np.diag(alpha).copy()  # per axis (the cross terms are below 1 % on Talos)
            ratio = gain / np.diag(beta)
            if not np.all(np.isfinite(ratio) & (ratio > 0)):  # a state whose sampled ZMP is no pendulum's
                raise WarmStartFailed(f"the sampled motion's pendulum at the state has gain {gain.tolist()} and "
                                      f"lag {np.diag(beta).tolist()} s^2: no rate to move it by")
            omega = np.sqrt(ratio)
        dp = (self.zmp_ref.pos[:, :self.n_i] - warm.zmp_ref) / gain
        if hold.any():
            k_held = int(np.flatnonzero(~hold)[-1])
            dp[hold] = self._parted_change(k_held, q[k_held], chi_old, omega, warm.end_rate)[hold]
            q[hold] = q[k_held]
        dchi, bump = pendulum_change(self.t, omega, dp, self.basis, rate, -warm.end_rate)
        self.bump = warm.bump + gain * bump
        target = chi_old + dchi
        tol, T = WARM_START_TOL, len(self.t)
        off = hold | (np.max(np.abs(phi), axis=1) > tol) | (np.max(np.abs(dchi), axis=1) > tol)
        off[:2] = False
        if hold.any() and T > 4 * COARSE_STRIDE:
            grid = np.arange(1, T, COARSE_STRIDE)  # from the junction
            held = np.flatnonzero(hold)
            knots = np.unique(np.r_[grid[1:], held[:1] - 1, T - 1]).astype(int)
            start = q.copy()
            Hk = np.empty_like(H)  # (only the knots' rows written)
            q[knots] = self._project_each(q[knots], knots, target, tol, into=Hk)
            H_new = H[grid].copy()  # (the junction's: the state's)
            H_new[1:] = Hk[grid[1:]]
            dchi_c, dbump = self._coarse_correction(grid, H_new, H[grid], hold, warm.zmp_ref, omega, gain)
            target = target + dchi_c
            self.bump = self.bump + gain * dbump
            q[knots] = self._project_each(q[knots], knots, target, tol)
            # the nodes the correction moves, and the knots (projected, maybe within tol of χ_old now):
            # projected again below, so that the placements the first sweep takes are theirs
            off |= np.max(np.abs(target - chi_old), axis=1) > tol
            off[knots] = True
            off[:2] = False
            if held.size:
                at = knots[knots >= held[0] - 1]
                q[held] = self._spline(at, q[at], held)
            at = np.r_[1, knots[~hold[knots]]]  # the junction and the nodes the earlier plan gives
            given = np.flatnonzero(off & ~hold)
            given = given[given < at[-1]]
            if given.size:
                change = CubicSpline(at, q[at] - start[at], axis=0)(given)
                q[given] = self.kinematics.normalize(start[given] + change)
        nodes = np.flatnonzero(off)
        if nodes.size:
            q[nodes] = self._project_each(q[nodes], nodes, target, tol, into=H)
        self._start_placements = H  # at q (the held and projected nodes: the projection's last)
        return q

    def _parted_change(self, k_held: int, q_held: np.ndarray, chi_old: np.ndarray, omega: float,
                       end_rate: np.ndarray) -> np.ndarray:
        """Δp (T, n_i) [m, χ's units] that takes χ_old to the new walk's own pendulum where the new walk
        parts from the earlier plan: the pendulum's χ - χ̈/ω² = χ_s, χ_s the static balance (centre of
        mass c on the desired ZMP p) of the configuration held at node ``k_held`` (χ_h, c_h, the centre
        of mass's share κ = ∂c/∂χ along Φ = const) carried along by the soles' midpoint m:
        c_h + κ (χ_s - χ_h) + (I - κ)(m - m_h) = p. So Δp = χ_s - (χ_old - χ̈_old/ω²), central
        differences, the end's ghost at the earlier plan's velocity there (``end_rate``). (χ_old + Δχ
        with the change of desired ZMP alone keeps the earlier plan's steps there, 1-3 cm off on Talos.)"""
        model, data, c = self.dae.model, self.dae.data, self.dae.constraints
        c.at(q_held)
        chi_h = c.independent()
        com_h = pin.centerOfMass(model, data, q_held)[:self.n_i]
        kappa = pin.jacobianCenterOfMass(model, data, q_held)[:self.n_i] @ self.dae.tangent()
        gait, axes = self.dae.gait, list(c.independent_axes)
        feet = 0.5 * (gait.sole("left", self.t).pos + gait.sole("right", self.t).pos)[:, axes]
        moved = feet - feet[k_held]
        shift = self.zmp_ref.pos[:, :self.n_i] - com_h - moved @ (np.eye(self.n_i) - kappa).T
        chi_new = chi_h + np.linalg.solve(kappa, shift.T).T
        h2 = (np.asarray(omega) * self.h) ** 2
        p_old = chi_old.copy()
        p_old[1:-1] -= (chi_old[2:] - 2 * chi_old[1:-1] + chi_old[:-2]) / h2
        p_old[-1] -= 2 * (chi_old[-2] + self.h * end_rate - chi_old[-1]) / h2
        return chi_new - p_old

    def _coarse_zmp(self, nodes: np.ndarray, H: np.ndarray) -> np.ndarray:
        """The sampled ZMP (len(nodes), n_i) [m] of the placements H at ``nodes``, every COARSE_STRIDE-th
        node, as if sampled at that period (the ends mirrored: only the interior is meaningful)."""
        Hb = H[:, list(self.bodies.joint_ids)]
        R = Hb[..., :3, :3]
        plane = None if self.zmp_plane is None else self.zmp_plane[nodes]
        return discrete_zmp(self.bodies, Hb[..., :3, 3], R, COARSE_STRIDE * self.h, plane)[:, :self.n_i]

    def _coarse_correction(self, grid, H_new, H_old, hold, zmp_old, omega, gain) -> tuple:
        """(δχ (T, n_i), δα (n_i)): the pendulum's correction of the target for the sampled ZMP's
        error at every COARSE_STRIDE-th node (``grid``, from the junction), sampled at that period:
        where the earlier plan gives the motion, the change of that coarse ZMP from the earlier
        plan's configurations to the new ones against the change of the desired ZMP (the earlier
        plan's ZMP is exact: the coarse sampling's own error cancels); elsewhere the coarse ZMP
        against the desired ZMP. Linear between the grid's nodes."""
        z_new, z_old = self._coarse_zmp(grid, H_new), self._coarse_zmp(grid, H_old)
        inner = grid[1:-1]
        want = self.zmp_ref.pos[inner, :self.n_i] + self.basis[inner, None] * self.bump[None, :]
        base = np.where(hold[inner, None], 0.0, z_old[1:-1] - zmp_old[inner])
        err = z_new[1:-1] - want - base
        e = np.zeros((len(self.t), self.n_i))
        for i in range(self.n_i):
            e[1:, i] = np.interp(np.arange(1, len(self.t)), inner, err[:, i])
        zero = np.zeros(self.n_i)
        return pendulum_change(self.t, omega, -e / gain, self.basis, zero, zero)

    def _pendulum_response(self, q: np.ndarray, eps: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) (n_i, n_i): the sampled ZMP's response to the base's χ moved along Φ = const at ``q``,
        Δzmp ≈ A Δχ - B Δχ̈ (the linear pendulum's A = I, B = I / ω²; Talos A = 0.85 I,
        B = 0.083 s² I), by finite differences of the sampled ZMP on three nodes (one
        configuration, the same moved by ``eps`` [m] along each axis, and it moved at the middle node
        only)."""
        dae, c, ni = self.dae, self.dae.constraints, self.n_i
        c.at(q)
        N = dae.tangent()
        groups = [np.array([q, q, q])]
        for a in range(ni):
            qp = pin.integrate(dae.model, q, eps * N[:, a])
            groups += [np.array([qp, qp, qp]), np.array([q, qp, q])]
        Q = np.concatenate(groups)
        H, _ = self.kinematics(Q, False)
        Hb = H[:, list(self.bodies.joint_ids)]
        R = Hb[..., :3, :3]
        plane = None if self.zmp_plane is None else np.full(len(Q), self.zmp_plane[1])
        z = discrete_zmp(self.bodies, Hb[..., :3, 3], R, self.h, plane)[1::3, :ni]
        alpha = np.column_stack([(z[1 + 2 * a] - z[0]) / eps for a in range(ni)])
        middle = np.column_stack([(z[2 + 2 * a] - z[0]) / eps for a in range(ni)])
        return alpha, (middle - alpha) * self.h**2 / 2

    def _project_each(self, q: np.ndarray, nodes: np.ndarray, chi: np.ndarray, tol: float,
                      into: np.ndarray | None = None) -> np.ndarray:
        """Newton on [Φ; χ(q) - χ] = 0 at ``nodes`` from q (len(nodes), nq), each node to ``tol`` and
        then left alone (:meth:`BvpSolver._project` iterates them all until the last is done): the nodes
        the earlier plan gives converge in 2-3 steps, the held ones, 7 cm off, in 4-5. Jacobians only
        of the nodes not done. Returns q; the placements there are written into ``into`` (the grid's
        (T, njoints, 4, 4), at ``nodes``' rows) if given."""
        dae, c = self.dae, self.dae.constraints
        q = np.array(q, copy=True)
        active = np.arange(len(nodes))
        err = np.zeros(0)
        for _ in range(dae.max_iter):
            at = nodes[active]
            H, _ = self.kinematics(q[active], False)
            phi, chi_q, _, _ = c.evaluate(q[active], H, self.ref.pos[at], None, self.t[at])
            F = np.concatenate([phi, chi_q - chi[at]], axis=1)
            err = np.max(np.abs(F), axis=1)
            left = err > tol
            if into is not None:
                into[at[~left]] = H[~left]
            if not left.any():
                return q
            active, at, H, F = active[left], at[left], H[left], F[left]
            J = self.kinematics.jacobians(H)
            _, _, M = c.evaluate_stacked(q[active], H, self.ref.pos[at], J, self.t[at])
            stepped = self._projection_step(q[active], M, F)
            if stepped is None:
                break
            q[active] = stepped
        k = int(nodes[active][int(np.argmax(err[err > tol]))]) if np.any(err > tol) else int(nodes[active][0])
        cause = dae.reach_diagnosis(chi[k], self.ref.pos[k], self.t[k])
        raise PositionAnalysisError(f"position analysis failed at t = {self.t[k]:.3f} s: {cause}", cause)

    def omega(self) -> float:
        """[1/s] √(g / z_com) of the state: the pendulum's rate."""
        return float(np.sqrt(GRAVITY / pin.centerOfMass(self.dae.model, self.dae.data, self.state.q)[2]))

    # ------------------------------------------------------------------ Newton matrix
    def newton_step(self, nodes: Nodes) -> np.ndarray:
        """The Newton step (T, nv) and (kept for :meth:`trial`) the amplitude's step Δα.

        Φ's rows eliminated node by node as in :meth:`BvpSolver.newton_step`, Δq_k = a_k + N_k Δχ_k
        at nodes 2.. (Δq_1 = 0; the ghost's Δq_0 = J_g Δq_2); then the ZMP rows, linear in Δχ_2..
        and Δα,

        .. math::

            \\begin{bmatrix} A & c \\\\ r & d \\end{bmatrix}
            \\begin{bmatrix} Δχ \\\\ Δα \\end{bmatrix} = \\begin{bmatrix} f \\\\ f_1 \\end{bmatrix},

        A the block-tridiagonal rows of nodes 2.. (banded LU, LAPACK's gbsv), c = -b_k at the profile's nodes, r the
        junction's row (on Δχ_2 only), d = -b_1: Δα = S⁻¹ (f_1 - r A⁻¹ f), S = d - r A⁻¹ c (n_i x n_i),
        Δχ = A⁻¹ (f - c Δα).
        """
        T, ni, m, nv = len(self.t), self.n_i, self.dae.constraints.m, self.dae.model.nv
        rhs = np.zeros((T - 2, nv, 1 + ni))
        rhs[:, :m, 0] = -nodes.phi[2:]
        rhs[:, m:, 1:] = np.eye(ni)
        try:
            X = self.blocks.solve(nodes.M[2:], rhs)
        except np.linalg.LinAlgError:
            raise PositionAnalysisError("singular [Φ_q; S] at some node: a leg is straight", "singular") from None
        a, Nk = np.zeros((T, nv)), np.zeros((T, nv, ni))
        a[2:], Nk[2:] = X[:, :, 0], X[:, :, 1:]
        Jg = self.ghost_jacobian(nodes.q[2])
        a[0], Nk[0] = Jg @ a[2], Jg @ Nk[2]
        G = nodes.G
        idx = np.clip(np.arange(T)[:, None] + np.arange(-1, 2)[None, :], 0, T - 1)
        B = G @ Nk[idx]  # (T, 3, ni, ni): ∂zmp_k/∂χ at node idx[k, s] (the ghost's through node 2)
        f = -nodes.zmp_error - np.einsum("ksrv,ksv->kr", G, a[idx])
        col_node = np.where(idx == 0, 2, idx)  # the ghost's column is node 2's (through J_g)
        keep = col_node >= 2  # the junction's column is known (Δq_1 = 0)
        keep[-1, 2] = False  # the folded mirror at the end
        n = (T - 2) * ni
        # A, banded: node k's rows ((k - 2) n_i + r) touch nodes k-1..k+1's columns, within 2 n_i - 1 of
        # the diagonal; stored as LAPACK's band (row u + i - j of column j holds A[i, j])
        band = 2 * ni - 1
        rows = np.broadcast_to((np.arange(T)[:, None, None, None] - 2) * ni + np.arange(ni)[None, None, :, None],
                               B.shape)
        cols = np.broadcast_to((col_node[:, :, None, None] - 2) * ni + np.arange(ni)[None, None, None, :], B.shape)
        inner = keep.copy()
        inner[:2] = False  # the ghost's own row is not imposed; the junction's is the border r
        ab = np.zeros((2 * band + 1, n))
        ab[band + rows[inner] - cols[inner], cols[inner]] = B[inner]
        r = np.zeros((ni, n))  # the junction's row: on Δχ_2, twice (directly and through the ghost), summed
        np.add.at(r, (rows[1][keep[1]] + ni, cols[1][keep[1]]), B[1][keep[1]])
        k_bump = np.flatnonzero(self.basis[2:]) + 2
        c = np.zeros((n, ni))
        c[(k_bump - 2)[:, None] * ni + np.arange(ni)[None, :], np.arange(ni)[None, :]] = -self.basis[k_bump, None]
        d = -self.basis[1] * np.eye(ni)
        rhs_all = f[1:].ravel()
        try:
            Y = solve_banded((band, band), ab, np.column_stack([rhs_all[ni:], c]), overwrite_ab=True,
                             overwrite_b=True, check_finite=False)
        except np.linalg.LinAlgError as exc:
            raise PositionAnalysisError(f"singular Newton matrix ({exc})", "singular") from None
        y0, Yc = Y[:, 0], Y[:, 1:]
        S = d - r @ Yc
        dbump = np.linalg.solve(S, rhs_all[:ni] - r @ y0)
        dchi = (y0 - Yc @ dbump).reshape(T - 2, ni)
        dq = np.zeros((T, nv))
        dq[2:] = a[2:] + (Nk[2:] @ dchi[:, :, None])[..., 0]
        self._from_bump, self._dbump = self.bump.copy(), dbump
        return dq


# ---------------------------------------------------------------------- the request
@dataclass(frozen=True)
class Junction:
    """Where in the walk the junction falls: the phase and the footstep that moves next."""

    node: int  #: index of t_j in the walk's full grid (0 at the walk's start)
    time: float  #: [s] t_j
    phase: Phase
    next_step: int  #: 1-based footstep that is in the air (single support) or lifts off next; N+1 if none


def junction_of(gait: GaitReference, t_j: float, node: int) -> Junction:
    ph = gait.support_phase_at(t_j)
    if ph.step:
        nxt = ph.step  # the swing under way, or the one the double support leads to
    elif ph is gait.phases[0]:
        nxt = 1
    else:
        nxt = len(gait.footsteps) + 1
    return Junction(node, t_j, ph, nxt)


def remaining_footsteps(footsteps, walk: WalkDescription, robot: Robot, gait: GaitReference,
                        junction: Junction, pending: tuple = (), closing: bool = False) -> list[Footstep]:
    """The footsteps given (Footstep objects or mappings of the TOML ``[[footstep]]`` keys), checked
    against the walk at the junction; None: the plan's own remaining ones (and ``pending``, those
    beyond its receding horizon, without the step that only closed it, ``closing``, unless it is
    under way)."""
    old = gait.footsteps
    k = junction.next_step
    if footsteps is None:
        mine = list(old[k - 1:])
        # the step that only closed the horizon goes, unless its swing is under way (in the double support
        # before it, it has not started: kept, the walk would bring the feet together and then step on)
        closing_under_way = k == len(old) and junction.phase.kind == "single"
        if closing and pending and k <= len(old) and not closing_under_way:
            mine = mine[:-1]
        return mine + list(pending)
    if isinstance(footsteps, (str, bytes)) or not isinstance(footsteps, Sequence):
        raise ReplanError(f"replan: footsteps are a list of Footstep or of mappings, not {type(footsteps).__name__}")
    out = []
    for n, fs in enumerate(footsteps, start=1):
        if not isinstance(fs, (Footstep, Mapping)):
            raise ReplanError(f"replan: footstep {n} is a {type(fs).__name__}, not a Footstep or a mapping")
    # a Footstep as the table that says the same: what it leaves out is the walk's, as for a mapping
    tables = [fs.given() if isinstance(fs, Footstep) else dict(fs) for fs in footsteps]
    for values in parse_footsteps(tables, robot.planar, robot.name, "replan"):
        side = values["foot"]
        out.append(Footstep(side, values["x"], values.get("y", robot.foot_lateral[side]), values.get("z", 0.0),
                            values.get("yaw", 0.0), values.get("single_support", walk.single_support),
                            values.get("double_support", walk.double_support)))
    h = walk.sample_period
    for n, fs in enumerate(out, start=1):
        for key in ("single_support", "double_support"):
            value = getattr(fs, key)
            if not (isinstance(value, (int, float)) and value > 0 and whole_periods(value, h)):
                raise ReplanError(f"replan: footstep {n}: {key} = {value!r} s is not a positive whole number of "
                                  f"sample periods ({h} s)")
    t_j, ph = junction.time, junction.phase
    landed = old[:k - 1]
    if out:
        first = out[0]
        for i, fs in enumerate(landed, start=1):
            if _same_place(fs, first) and not (k <= len(old) and _same_place(old[k - 1], first)):
                raise ReplanError(f"replan: footstep 1 ({first.foot} foot to x = {first.x:.3f} m) is footstep {i} of "
                                  f"the plan, already made (footsteps 1-{k - 1} have landed by t = {t_j:.3f} s); "
                                  f"give the remaining ones, from footstep {k}")
    if out and k > len(old) and ph.kind == "stand":
        raise ReplanError(f"replan: at t = {t_j:.3f} s the walk stands after its last footstep (since "
                          f"{ph.t0:.3f} s): footsteps can be added up to the end of its final double support, "
                          f"not after it")
    if ph.kind == "single":
        swing = old[k - 1]
        where = (f"at t = {t_j:.3f} s the {ph.swing} foot is in the air (footstep {k} of the plan, touching down "
                 f"at {ph.t1:.3f} s)")
        if not out:
            raise ReplanError(f"replan: no footsteps given, but {where}: the footsteps start with its landing")
        first = out[0]
        if first.foot != ph.swing:
            raise ReplanError(f"replan: footstep 1 moves the {first.foot} foot, but {where}: the footsteps start "
                              f"with its landing")
        if first.single_support != swing.single_support:
            raise ReplanError(f"replan: footstep 1 changes the swing under way (single_support "
                              f"{swing.single_support} -> {first.single_support} s); {where}: its timing stays, "
                              f"its place (x, y, yaw) and tread (z) may change")
    return out


def _same_place(a: Footstep, b: Footstep) -> bool:
    return a.foot == b.foot and max(abs(a.x - b.x), abs(a.y - b.y), abs(a.z - b.z), abs(a.yaw - b.yaw)) < 1e-9


def check_state(state, robot: Robot) -> RobotState:
    """A :class:`RobotState`, a (q, v) pair or a mapping with ``q`` and ``v``, checked for size and finiteness."""
    if isinstance(state, RobotState):
        q, v = state.q, state.v
    elif isinstance(state, Mapping):
        if "q" not in state or "v" not in state or len(state) != 2:
            raise ReplanError(f"replan: a state mapping has the keys 'q' and 'v' (and no other), got "
                              f"{sorted(map(str, state))}")
        q, v = state["q"], state["v"]
    elif isinstance(state, Sequence) and len(state) == 2:
        q, v = state
    else:
        raise ReplanError(f"replan: a state is a RobotState, a (q, v) pair or a mapping with q and v, not "
                          f"{type(state).__name__}")
    model = robot.model
    out = []
    for name, x, n in (("q", q, model.nq), ("v", v, model.nv)):
        given, x = x, real_array(x)
        if x is None:  # (a complex array was cast with a ComplexWarning, its imaginary part dropped)
            raise ReplanError(f"replan: state {name} is not an array of real numbers, got {describe(given)}")
        if x.shape != (n,):
            raise ReplanError(f"replan: state {name} has shape {x.shape}; robot {robot.name!r} needs ({n},) "
                              f"({'configuration' if name == 'q' else 'velocity'} coordinates)")
        if not np.all(np.isfinite(x)):
            raise ReplanError(f"replan: state {name} has a non-finite entry at index {int(np.argmax(~np.isfinite(x)))}")
        out.append(x.copy())
    q = out[0]
    if not pin.isNormalized(model, q, 1e-6):  # (a quaternion of zeros normalises to itself)
        raise ReplanError("replan: state q's base orientation is not a unit quaternion (off by more than 1e-6)")
    return RobotState(q, out[1])


# ---------------------------------------------------------------------- capture
@dataclass(frozen=True)
class CaptureModel:
    """The linear inverted pendulum's view of the junction (``docs/replanning.md``): weights
    w_k = ω h e^{-ω (t_k - t_j)} of the desired ZMP in the bounded DCM, ξ(t_j) = Σ w_k p_k."""

    omega: float  #: [1/s] √(g / z), z the state's CoM height over the ZMP's plane
    weights: np.ndarray  #: (T,) over the solver's grid (0 at the ghost), the tail's weight on the last node
    dcm_offset: np.ndarray  #: (n_i,) [m] ξ of the state minus ξ of the plan at t_j
    needed: np.ndarray  #: (n_i,) [m] the DCM change the new desired ZMP must make: the offset less the
    #: change of the weighted desired ZMP (new footsteps)

    def amplitude(self, basis: np.ndarray) -> np.ndarray:
        """α (n_i,) [m] that absorbs :attr:`needed` with the profile ``basis``."""
        return self.needed / float(self.weights @ basis)


def capture_model(dae: DaeSystem, source: PlanSource, k_old: int, state: RobotState, t: np.ndarray,
                  zmp_new: np.ndarray, old_gait: GaitReference) -> CaptureModel:
    model, data, ni = dae.model, pin.Data(dae.model), dae.n_i  # (pin.Data: createData's, faster)
    plane = 0.0 if dae.gait.flat else float(dae.gait.zmp_plane(t[1:2]).pos[0, 0])

    def dcm(q, v, omega=None):
        c = pin.centerOfMass(model, data, q, v)
        w = omega if omega is not None else np.sqrt(GRAVITY / (c[2] - plane))
        return c[:2] + data.vcom[0][:2] / w, w

    xi, omega = dcm(state.q, state.v)
    xi_old, _ = dcm(source.q[k_old], source.v[k_old], omega)
    h = float(t[1] - t[0])
    w = np.zeros(len(t))
    w[1:] = omega * h * np.exp(-omega * (t[1:] - t[1]))
    w[-1] += np.exp(-omega * (t[-1] - t[1]))  # the desired ZMP stays at its last value after the horizon
    change = w @ (zmp_new[:, :ni] - source_zmp(source, t, old_gait, ni))
    offset = (xi - xi_old)[:ni]
    return CaptureModel(float(omega), w, offset, offset - change)


def capture_step(capture: CaptureModel, basis: np.ndarray, allowed: np.ndarray, zmp_ref: np.ndarray,
                 moved_zmp: np.ndarray, probe: float) -> np.ndarray:
    """The move (n_i,) [m] of the next footstep that absorbs what the ZMP's amplitude ``allowed``
    leaves of the needed DCM change: (needed - B_α α) / B_step, B_α = Σ w b, B_step = Σ w ∂p/∂(step),
    the latter from the desired ZMP with the step moved by ``probe`` m in x (``moved_zmp``)."""
    B_alpha, B_step = capture_gains(capture, basis, zmp_ref, moved_zmp, probe)
    return (capture.needed - B_alpha * allowed) / B_step


def capture_gains(capture: CaptureModel, basis: np.ndarray, zmp_ref: np.ndarray, moved_zmp: np.ndarray,
                  probe: float) -> tuple[float, float]:
    """(B_α, B_step) of :func:`capture_step`: the weighed effect on the desired ZMP of the amplitude's
    profile ``basis`` and of the next footstep moved ``probe`` m in x (``moved_zmp``)."""
    B_alpha = float(capture.weights @ basis)
    B_step = float(capture.weights @ ((moved_zmp[:, 0] - zmp_ref[:, 0]) / probe))
    return B_alpha, B_step


# ---------------------------------------------------------------------- capture: the step's timing
#: [s] spacing of the touch-down times the timing rule tries for the swing under way
TIMING_STEP = 0.05
#: choices of the capture rule the exact solve may find blocked (the base where a leg cannot follow, a
#: joint past its limits) before the state is refused: each is a failed solve (0.1-0.5 s on the G1)
MAX_BLOCKED_CHOICES = 2
#: [s] the latest the timing rule may put off a swing's touch-down
MAX_SWING_DELAY = 0.2
#: share of each swing-leg joint's velocity limit (the URDF's) a retimed swing may ask for: the
#: rest is the servos' and the stabilizer's room (a swing that already asks more keeps its timing)
SWING_SPEED_SHARE = 0.5


def swing_times(phase: Phase, t_bend: float, h: float) -> list[float]:
    """Single-support durations [s] the timing rule tries for the swing under way in ``phase``
    (:func:`_least_change_times`), leaving at least :data:`MIN_WINDOW` of swing after ``t_bend``
    (when the new plan takes effect)."""
    return _least_change_times(phase.duration, t_bend - phase.t0 + MIN_WINDOW, h)


def next_swing_times(nominal: float, h: float) -> list[float]:
    """Single-support durations [s] the timing rule tries for the next swing when it is not under way
    yet (the junction in the double support before it, the swing starting after the new plan takes
    effect; :func:`_least_change_times`), none shorter than :data:`MIN_WINDOW`."""
    return _least_change_times(nominal, MIN_WINDOW, h)


def _least_change_times(nominal: float, shortest: float, h: float) -> list[float]:
    """Single-support durations [s] by least change from ``nominal``: it, then landing
    :data:`TIMING_STEP` sooner, later, 2 steps sooner, ... (sooner first), none shorter than
    ``shortest`` nor more than :data:`MAX_SWING_DELAY` longer than ``nominal``. On the sample grid (h)."""
    out = [nominal]
    n = 1
    while True:
        sooner, later = nominal - n * TIMING_STEP, nominal + n * TIMING_STEP
        ok_sooner = sooner >= shortest - 1e-9
        ok_later = n * TIMING_STEP <= MAX_SWING_DELAY + 1e-9
        if not (ok_sooner or ok_later):
            return [round(x / h) * h for x in out]
        out += ([sooner] if ok_sooner else []) + ([later] if ok_later else [])
        n += 1


def leg_velocity_indices(robot: Robot, side: str) -> np.ndarray:
    """Velocity indices of the joints of the ``side`` leg: between its sole and the joints both legs
    share (the base's, whatever the robot's root: a free-flyer, or the planar x, z, pitch)."""
    model = robot.model

    def chain(s: str) -> set:
        j, out = model.frames[robot.frame_id(robot.sole_frames[s])].parentJoint, set()
        while j > 0:
            out.add(j)
            j = model.parents[j]
        return out

    other = [s for s in robot.sole_frames if s != side]
    own = chain(side) - (chain(other[0]) if other else set())
    return np.array(sorted(i for j in own for i in range(model.joints[j].idx_v,
                                                         model.joints[j].idx_v + model.joints[j].nv)), dtype=int)


def swing_speed_share(gait: GaitReference, robot: Robot, state: RobotState, side: str, t0: float, t1: float,
                      h: float) -> float:
    """Largest ratio of joint speed to its limit, max_i abs(q̇_i) / q̇max_i, over the ``side`` leg's
    joints, that the swing's references ask for
    between ``t0`` and ``t1`` [s]: q̇ = J_leg⁺ (v_sole - J_base v_base), J the sole's 6-D Jacobian
    (world-aligned) at the state's configuration, v_sole the reference's (x, y, z) velocity and yaw
    rate (roll and pitch held), v_base the state's base velocity (the leg's configuration changes
    little over the rest of a swing; this is the estimate the timing rule uses)."""
    model = robot.model
    data = pin.Data(model)  # (createData's, faster)
    pin.computeJointJacobians(model, data, state.q)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, robot.frame_id(robot.sole_frames[side]), pin.LOCAL_WORLD_ALIGNED)
    cols = leg_velocity_indices(robot, side)
    legs = np.concatenate([leg_velocity_indices(robot, s) for s in robot.sole_frames])
    base = np.setdiff1d(np.arange(model.nv), legs)  # the base's (and the arms', held) velocities
    ts = np.arange(t0, t1 + h / 2, h)
    if not cols.size or not ts.size:
        return 0.0
    f = gait._foot(side, ts)
    v6 = np.zeros((ts.size, 6))
    v6[:, :3], v6[:, 5] = f.vel[:, :3], f.vel[:, 3]
    free = v6 - (J[:, base] @ state.v[base])[None, :]
    qd = np.linalg.lstsq(J[:, cols], free.T, rcond=None)[0]
    limit = model.velocityLimit[cols]
    return float(np.max(np.abs(qd) / np.where(limit > 0, limit, np.inf)[:, None]))


@dataclass
class TimingChoice:
    """The capture rule's answer (:func:`capture_timing`)."""

    result: tuple | None  #: the capture rule's answer at the chosen timing (moved steps, move, walk, frame)
    refusal: UnreachableStepError | None  #: why the planned timing's step was refused (if none worked)
    tried: list  #: (single support [s] or None, (follow, crossing), "ok" | "refused" | "too fast") in order
    follow: bool = False  #: the footsteps after the next one move with it
    crossing: bool = False  #: the next footstep lands ahead of the stance foot, across it if need be
    key: tuple | None = None  #: (single support or None, (follow, crossing)) of the choice, for ``skip``

    def describe(self) -> str:
        kinds = {(False, False): "one footstep", (True, False): "every footstep",
                 (True, True): "every footstep, crossing"}
        return ", ".join(f"{'the planned timing' if ss is None else f'{ss:.2f} s'} moving "
                         f"{kinds[mode]} ({why})" for ss, mode, why in self.tried)


def capture_timing(attempt: Callable, build: Callable, ahead: list[Footstep], phase: Phase, t_bend: float,
                   h: float, robot: Robot, state: RobotState, closing: bool = False,
                   crossing: bool = False, takes_effect: float | None = None,
                   skip: frozenset = frozenset(), memo: dict | None = None) -> TimingChoice:
    """The capture rule's choice of step (``docs/replanning.md``), by least change: first the next
    footstep alone, then the next footstep and every later one of the horizon moved with it (the
    walk displaced: for a push outward, the swing lands near the stance foot and the stance foot
    steps out after it); for each, the touch-down time of a swing under way (``phase`` in single
    support) as an unknown, the first of :func:`swing_times` (least change of timing) whose step
    passes the footstep checks (``attempt``, see :func:`replan_walk`), skipping a changed timing
    whose swing asks more than :data:`SWING_SPEED_SHARE` of a leg joint's velocity limit
    (:func:`swing_speed_share`) and more than the planned swing does.

    ``crossing`` (a swing under way only, with a footstep after it): last, a crossing step, the
    footsteps moved as in the second choice with the next one landing ahead of the stance sole, across
    the stance foot if need be (``attempt(..., crossing=True)``), its path forward first, then across
    (:class:`RetargetedGait`), each timing's speed checked since its path changes.

    In the double support before a footstep whose swing starts no sooner than ``takes_effect`` (the
    time the new plan takes effect), that swing's single support is the unknown instead
    (:func:`next_swing_times`), its speed checked the same way. ``skip``: choices (``TimingChoice.key``)
    not to make again (the exact solve found them blocked: :func:`replan_walk`), and with each the
    later timings of its kind (landing later, the DCM runs further: a step too far for the legs
    gets farther). ``memo``: the footstep checks' answers of an earlier call with the same
    ``attempt`` (dict, filled in)."""
    tried, refusal = [], None
    planned_share, too_fast = None, set()
    single = phase.kind == "single"
    upcoming = (phase.kind == "double" and phase.step >= 1 and bool(ahead) and takes_effect is not None
                and phase.t1 >= takes_effect - 1e-9)
    if single:  # the swing under way: (its side, when its single support began, its planned duration)
        side, swing_t0, nominal, speed_from = phase.swing, phase.t0, phase.duration, t_bend
        times = swing_times(phase, t_bend, h)
    elif upcoming:  # the swing the double support leads to
        side, swing_t0, nominal, speed_from = ahead[0].foot, phase.t1, ahead[0].single_support, phase.t1
        times = next_swing_times(nominal, h)
    else:
        times = [None]
    modes = [(False, False)]
    if len(ahead) - int(closing) > 1:
        modes.append((True, False))
        if crossing and single:
            modes.append((True, True))

    def tried_step(steps, ss, mode):
        """``attempt`` of ``steps`` as ``mode`` asks: (its result, or None if it failed outright;
        whether the footstep checks refused it, recorded in ``tried``)."""
        nonlocal refusal
        follow, cross = mode
        if (ss, mode) not in memo:
            try:
                memo[ss, mode] = (attempt(steps, follow, crossing=True) if cross else attempt(steps, follow)), None
            except UnreachableStepError as exc:
                memo[ss, mode] = None, exc
        result, exc = memo[ss, mode]
        if exc is not None:
            tried.append((ss, mode, "refused"))
            refusal = refusal or exc
            return None, True
        return result, False

    def later_than_blocked(ss, mode) -> bool:
        return any(m == mode and s is not None and ss is not None and ss > s for s, m in skip)

    memo = {} if memo is None else memo

    for mode in modes:
        follow, cross = mode
        for ss in times:
            if (ss, mode) in skip:
                tried.append((ss, mode, "blocked"))
                continue
            if later_than_blocked(ss, mode) and memo.get((ss, mode), (None, None))[1] is None:
                tried.append((ss, mode, "later than a blocked one"))
                continue
            steps = list(ahead) if ss is None else [dataclasses.replace(ahead[0], single_support=ss), *ahead[1:]]
            if ss is not None and (abs(ss - nominal) > 1e-9 or cross):
                if planned_share is None:
                    planned_share = swing_speed_share(build(ahead, True).gait, robot, state, side, speed_from,
                                                      swing_t0 + nominal, h)
                if cross:  # the path goes round the stance foot: its speed depends on the move, known after it
                    result, refused = tried_step(steps, ss, mode)
                    if refused:
                        continue
                    if result is None:
                        return TimingChoice(None, None, tried)
                    share = swing_speed_share(result[2].gait, robot, state, side, speed_from, swing_t0 + ss, h)
                    if share > max(SWING_SPEED_SHARE, planned_share):
                        tried.append((ss, mode, "too fast"))
                        continue
                    tried.append((ss, mode, "ok"))
                    return TimingChoice(result, None, tried, follow, True, (ss, mode))
                share = swing_speed_share(build(steps, True).gait, robot, state, side, speed_from, swing_t0 + ss, h)
                if ss in too_fast or share > max(SWING_SPEED_SHARE, planned_share):
                    too_fast.add(ss)  # (the same timing moving more footsteps is as fast)
                    tried.append((ss, mode, "too fast"))
                    continue
            result, refused = tried_step(steps, ss, mode)
            if refused:
                continue
            if result is None:
                return TimingChoice(None, None, tried)
            tried.append((ss, mode, "ok"))
            return TimingChoice(result, None, tried, follow, key=(ss, mode))
    return TimingChoice(None, refusal, tried)


# ---------------------------------------------------------------------- replanning
def replan_walk(plan: Plan | PlanTable, t: float, state=None, footsteps=None, *, horizon: int | None = None,
                settle: float | None = None, warm_start: bool = True, robot: Robot | None = None,
                tol: float = 1e-10, progress: Callable[[str], None] | None = None,
                hold_previous: bool = False, latency: float = 0.0, capture_retries: int | None = None,
                joint_limit_margin: float | None = None) -> Plan:
    """A new plan from time ``t`` of ``plan`` on, starting at ``state`` (default: the plan's own at
    t), over ``footsteps`` (default: the plan's remaining ones), ending at rest.

    ``horizon``: plan only the next ``horizon`` footsteps, then stop (a receding horizon), standing
    ``settle`` seconds at the end (default: the walk's ``stand_after``; the motion is exact and
    ends at rest either way, a shorter stand leaves the centre of mass e^{-ω settle} as far from its
    final ZMP at the last sample);
    ``warm_start``: start Newton from ``plan``'s configurations (else from the pendulum, as
    :func:`~walkgen.planner.plan_walk` does). ``t`` is taken to the nearest sample of the plan.
    ``hold_previous`` (the plan's own state only): the node before the junction is the plan's own
    sample there instead of the ghost, so that the plan up to t_j followed by the new one is one
    sampled motion whose ZMP is exact at t_j too (:mod:`walkgen.planner.receding`); the new plan's
    velocity at t_j is then its own central difference, not the old plan's.
    ``latency`` [s]: the new plan takes effect this long after t (the loop's compute budget), the old
    one being followed until then: a swing under way is bent (moved, retimed) only from then on, and
    lands no sooner than its minimum swing time after it (:func:`capture_timing`).
    ``capture_retries``: how many of the capture rule's choices the exact solve may find blocked
    before the state is refused (default :data:`MAX_BLOCKED_CHOICES`; each is a failed solve).
    ``joint_limit_margin`` [rad, or m]: how far inside its position limits a planned joint of the new
    plan must stay (default :data:`~walkgen.planner.feasibility.JOINT_LIMIT_MARGIN`, as a plan from
    rest; the replanning loop asks less of an emergency step:
    :data:`walkgen.validation.replanning.LOOP_JOINT_LIMIT_MARGIN`).

    The new plan's samples run from t_j to the end; q and the central-difference velocity at t_j
    are the state's, and its desired ZMP (``zmp_ref``) includes the solved amplitude over the
    current support phase (``meta["replan"]``). Raises :class:`~walkgen.errors.ReplanError` for a
    request that cannot be met as asked, :class:`~walkgen.errors.NotCapturableError` for a state
    no step within reach brings to rest, :class:`~walkgen.errors.UnreachableStepError` for given
    footsteps the robot cannot make.
    """
    started = time.perf_counter()
    if progress is not None and not callable(progress):
        raise ReplanError(f"replan: progress is a function of one message (e.g. print), got {describe(progress)}")
    options = dict(horizon=horizon, settle=settle, warm_start=warm_start, robot=robot, tol=tol, progress=progress,
                   hold_previous=hold_previous, latency=latency, capture_retries=capture_retries,
                   joint_limit_margin=joint_limit_margin)
    off_terrain: list = []
    try:
        return _replan_walk(plan, t, state, footsteps, started=started, onto_treads=False, off_terrain=off_terrain,
                            **options)
    except NotCapturableError as refused:
        if not off_terrain:
            raise
        # a choice the rule made was refused for landing off the terrain: once more, each such footstep put
        # on along its move onto the next tread or the floor (onto_terrain), and refused if that fails too
        try:
            return _replan_walk(plan, t, state, footsteps, started=started, onto_treads=True, off_terrain=[],
                                **options)
        except NotCapturableError as again:
            raise NotCapturableError(
                f"{refused}; with its moved footsteps put onto the treads along their moves, as well: {again}",
                refused.time, refused.dcm_offset, refused.needed_step) from None


def _replan_walk(plan: Plan | PlanTable, t: float, state=None, footsteps=None, *, horizon: int | None = None,
                 settle: float | None = None, warm_start: bool = True, robot: Robot | None = None,
                 tol: float = 1e-10, progress: Callable[[str], None] | None = None,
                 hold_previous: bool = False, latency: float = 0.0, capture_retries: int | None = None,
                 joint_limit_margin: float | None = None, started: float, onto_treads: bool,
                 off_terrain: list) -> Plan:
    """:func:`replan_walk`, the capture rule's footsteps put onto the terrain along their moves or not
    (``onto_treads``); the tread refusals of its choices are appended to ``off_terrain``."""
    source = PlanSource.of(plan, robot)
    robot, walk, h = source.robot, source.walk, source.h
    if source.stand_after is not None:  # the walk's own end, which an earlier horizon shortened
        walk = walk.copy_with(stand_after=source.stand_after)
    if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1):
        raise ReplanError(f"replan: horizon is a number of footsteps >= 1, got {horizon!r}")
    if settle is not None:
        if horizon is None:
            raise ReplanError("replan: settle is the stand at the end of a receding horizon; give horizon too")
        if not (finite_number(settle) and whole_periods(settle, h) and settle / h >= 2):
            raise ReplanError(f"replan: settle = {settle!r} s is not a whole number (>= 2) of sample periods ({h} s)")
        # before its grid is made: a stand of 1e9 s asked for 1.5 TiB (MemoryError)
        short = memory_shortfall(types.SimpleNamespace(model=robot.model), settle / h)
        if short is not None:
            need, have = short
            raise ResourceError(f"replan: settle = {settle:g} s stands {settle / h:.3g} samples, which need about "
                                f"{need / 1e9:.3g} GB to plan, and {have / 1e9:.1f} GB are available: stand less long")
    k_old = source.node(t)
    size = (robot.sole_length, robot.sole_width)
    old_gait = source.gait()
    node = int(round(source.t[k_old] / h))
    t_j = node * h
    junction = junction_of(old_gait, t_j, node)
    own_state = state is None
    state = source.state(k_old) if own_state else check_state(state, robot)
    if hold_previous and not (own_state and k_old >= 1):
        raise ReplanError("replan: hold_previous keeps the plan's own sample before t: it needs the plan's own "
                          "state (no state given) and a sample before t")
    if own_state and k_old == 0 and source.t[0] > h / 2 and not source.first_velocity_known:
        raise ReplanError(f"replan: t = {t_j:.3f} s is the first sample of a replanned plan.csv, whose velocity "
                          f"there the file does not hold; replan at a later sample or give the state")
    given = remaining_footsteps(footsteps, walk, robot, old_gait, junction, source.pending, source.closing)
    user_steps = footsteps is not None
    landed = list(old_gait.footsteps[:junction.next_step - 1])
    if not landed and not given:
        raise ReplanError("replan: no footsteps: a walk needs at least one")
    ahead = given if horizon is None else given[:horizon]
    if not (isinstance(latency, (int, float)) and not isinstance(latency, bool) and 0.0 <= latency < 10.0):
        raise ReplanError(f"replan: latency is a time >= 0 [s], got {latency!r}")
    if t_j + latency > old_gait.duration - h + 1e-9:  # the new plan would take effect after the walk it replans
        raise ReplanError(f"replan: latency {latency:g} s takes the new plan's effect to t = {t_j + latency:.3f} s, "
                          f"past the plan's end at t = {old_gait.duration:.3f} s")
    if joint_limit_margin is not None and not (finite_number(joint_limit_margin) and 0.0 <= joint_limit_margin < 1.0):
        raise ReplanError(f"replan: joint_limit_margin is how far inside its limits a planned joint stays, "
                          f"0 <= margin < 1 [rad or m], got {joint_limit_margin!r}")
    if capture_retries is None:
        capture_retries = MAX_BLOCKED_CHOICES
    if isinstance(capture_retries, bool) or not isinstance(capture_retries, int) or capture_retries < 0:
        raise ReplanError(f"replan: capture_retries is a number of choices >= 0, got {capture_retries!r}")
    # the swing under way is bent from the time the new plan takes effect, if enough of it is left then:
    # the junction's, or the one a double support leads to if it lifts off before then
    t_effect = t_j + round(latency / h) * h
    swing_phase, ph = None, junction.phase
    if ph.kind == "single":
        swing_phase = ph
    elif ph.kind == "double" and ph.step >= 1 and ph.t1 < t_effect - 1e-9:
        lifted = next(p for p in old_gait.phases if p.kind == "single" and p.step == ph.step)
        if lifted.t1 - t_effect >= MIN_WINDOW - 1e-9:
            swing_phase = lifted
    t_bend = t_j
    if swing_phase is not None and swing_phase.t1 - t_effect >= MIN_WINDOW - 1e-9:
        t_bend = t_effect

    cut = horizon is not None and len(given) > horizon  # the horizon stops before the walk does
    # a crossing step only while its swing is under way when the new plan takes effect (bent from then on):
    # a swing bent at the junction but followed on its old path until the latency is over lands where it was
    crossing_allowed = not robot.planar and t_bend - t_j >= latency - 1e-9

    # a crossing step that has landed (an earlier replan's) stays allowed: the footstep after it uncrosses
    crossed_landed = tuple(r["step"] for r in source.retargets if r.get("crossing") and r["step"] < junction.next_step)
    # an earlier replan's crossing swing still under way keeps its shape and the uncrossing swing after it
    crossing_under_way = any(r.get("crossing") and r["step"] == junction.next_step for r in source.retargets)
    uncrossed = tuple(r["step"] + 1 for r in source.retargets if r.get("crossing"))  # their uncrossing swings
    shapes: dict = {}  # the swings' shapes, shared by the walks this replan tries
    flat: dict = {}

    def build(steps: list[Footstep], light: bool = False, crossing: bool = False):
        """The DaeSystem of the walk over ``steps``; ``light``: only its gait (as ``.gait``), without
        treads (the capture rule's probes: the desired ZMP and the swing under way do not depend on
        them, its path being the old plan's; the swings' shapes over terrain are the costly part);
        ``crossing``: the swing under way is a crossing step (forward first, then across)."""
        new_walk = walk.copy_with(footsteps=tuple(landed + steps))
        if cut and settle is not None:
            new_walk = new_walk.copy_with(stand_after=float(settle))
        boxes, cache = ([], flat) if light else (old_gait.boxes, shapes)
        if swing_phase is not None:
            gait = RetargetedGait(new_walk, robot.foot_lateral, size, old_gait, t_bend, junction.next_step, cache,
                                  boxes, crossing or crossing_under_way, uncrossed)
        else:
            gait = CachedShapesGait(new_walk, robot.foot_lateral, size, cache, boxes, uncrossed)
        if light:
            return types.SimpleNamespace(gait=gait)
        return DaeSystem(robot, gait, posture_joints=robot.posture_joints)

    dae = build(ahead)
    t_full = dae.gait.times()
    t_grid = t_full[node - 1:] if node >= 1 else np.r_[-h, t_full]
    check_memory(dae, t_grid)  # many footsteps given: the solve's memory, as a plan from rest's
    closing = False
    if len(ahead) < len(given) and ahead:  # a receding horizon: can the robot stop in its last stride?

        try:
            check_pendulum(dae, t_grid[1:], _pendulum_guess(dae, t_full, node, state)[0][1:])
        except UnreachableStepError:
            ahead, closing = ahead + [closing_step(ahead[-1], robot, walk)], True
            dae = build(ahead)
            t_full = dae.gait.times()
            t_grid = t_full[node - 1:] if node >= 1 else np.r_[-h, t_full]
    if len(t_grid) < 5:
        raise ReplanError(f"replan: t = {t_j:.3f} s leaves {len(t_grid) - 2} samples to plan; at least 3 are needed")
    _check_state_on_references(dae, state, t_j, robot)
    if user_steps:  # the footsteps given stay on the plan's terrain, as the capture rule's moves do
        check_treads(dae, old_gait.boxes)  # (first: a footstep off the terrain fails the walk's checks too)
        check_walk(dae, t_grid[1:], crossed_landed)
    # far from the origin round-off bounds how exactly the ZMP can be computed (docs/long-walks.md)
    zmp_tol, constraint_tol = tolerances(tol, CONSTRAINT_TOL, walk_extent(dae), walk.base_height, h)

    def frame(d: DaeSystem):
        """What depends on the walk's grid (a retimed swing changes it): the grid, the ZMP's
        profile and window, the shift an earlier replan gave the desired ZMP (kept: the new
        amplitude adds to it, so a plan replanned again from its own state needs no change) and
        the pendulum's capture model."""
        tf = d.gait.times()
        tg = tf[node - 1:] if node >= 1 else np.r_[-h, tf]
        b, end = bump_basis(d.gait, tg, t_j)
        car = source_zmp(source, tg, old_gait, 2) - old_gait.zmp(tg).pos[:, :2]
        return tg, b, end, car, capture_model(d, source, k_old, state, tg, d.gait.zmp(tg).pos + car, old_gait)

    t_grid, basis, window_end, carried, capture = frame(dae)

    def nominal(d: DaeSystem) -> np.ndarray:
        return d.gait.zmp(t_grid).pos + carried

    def warm_for(d: DaeSystem):
        if not warm_start:
            return None
        d.constraints.at(source.q[k_old])
        rate_old = d.constraints.independent_jacobian() @ source.v[k_old]  # the source's χ̇ at t_j
        k_end = k_old + len(t_grid) - 2
        rate_end = np.zeros(d.n_i)
        if k_end < len(source.t):  # the source still moves at the horizon's end
            d.constraints.at(source.q[k_end])
            rate_end = d.constraints.independent_jacobian() @ source.v[k_end]
        return _warm_configurations(source, t_grid, old_gait, d.gait, d.n_i, rate_old, rate_end)

    def moved_walk(steps: list[Footstep], shift: np.ndarray, follow: bool, tg: np.ndarray, crossing: bool = False):
        """(the footsteps moved by the capture rule's ``shift`` [m], the walk over them, the
        UnreachableStepError of the footstep checks or of a step off its tread, or None);
        ``crossing``: the next footstep may land across the stance foot (the footstep after it uncrossing)."""
        out = _moved(steps, shift, follow)
        if crossing:  # ahead of the stance sole, the footsteps after it with it
            out = _moved(out, crossing_ahead(old_gait, out[0], junction.next_step, size), True)
        if onto_treads and old_gait.boxes and np.any(shift):  # on along the move, onto the terrain
            direction = np.r_[shift, 0.0][:2] / np.hypot(*np.r_[shift, 0.0][:2])
            placed = onto_terrain(out[0], direction, old_gait.boxes, size, TREAD_SNAP_REACH, TREAD_INSET,
                                  TREAD_SNAP_BACK)
            if placed is not None:
                out[0] = placed
        if closing:
            out[-1] = closing_step(out[-2], robot, walk)
        try:
            d = build(out, crossing=crossing)
        except ConfigError as exc:  # a move past any place a footstep can be (a state pushed at 1e6 m/s)
            far = float(np.hypot(*np.r_[shift, 0.0][:2]))
            return out, None, UnreachableStepError(f"footstep {junction.next_step} moved {far:.3g} m: {exc}",
                                                   junction.next_step, far)
        try:
            check_walk(d, tg[1:], crossed_landed + ((junction.next_step,) if crossing else ()))
            check_treads(d, old_gait.boxes)
        except UnreachableStepError as exc:
            if old_gait.boxes and tread_refusal(out[0], old_gait.boxes, size) is not None:
                off_terrain.append(exc)  # (the moved footstep off the terrain: onto_treads may place it)
            return out, d, exc
        return out, d, None

    def attempt(steps: list[Footstep], follow: bool = False, bias=0.0, crossing: bool = False):
        """The capture rule's step for the walk over ``steps``: (moved steps, move, walk, frame, the
        amplitude the pendulum expects) for the pendulum's amplitude plus ``bias`` [m] (the exact
        solve's correction, in later rounds); UnreachableStepError if the moved walk fails the
        footstep checks, None if no step remains. ``crossing``: the moved footsteps are then put
        ahead of the stance sole (:func:`crossing_ahead`), and the next one may land across the stance
        foot."""
        d = build(steps, crossing=crossing)
        fr = frame(d)
        tg, b, _, car, cap = fr
        zr = d.gait.zmp(tg).pos[:, :d.n_i] + car[:, :d.n_i]
        want = cap.amplitude(b) + bias
        lam_ = _polygon_fraction(d.gait, tg, b, zr, robot.planar)(want, ZMP_MARGIN)
        shift = np.zeros(d.n_i)
        if lam_ < 1.0:
            shift = _capture_move(d, cap, b, want, lam_, zr, tg, steps, build, car, follow)
            if shift is None:
                return None
        out, d, refusal = moved_walk(steps, shift, follow, tg, crossing)
        if onto_treads and not crossing and np.any(shift):  # the move as made: on along it onto the terrain
            shift = np.array([out[0].x - steps[0].x, out[0].y - steps[0].y])[:d.n_i]
        if refusal is not None:
            refusal.moved, refusal.steps = shift, out  # for the refusal's message
            raise refusal
        return out, shift, d, fr, min(lam_, 1.0) * want

    none_left = "no footstep remains to step with"  # the refusal when no footstep is left to move
    if user_steps and not given:
        none_left += (" (footsteps = [] ends the walk in the support it is in; the walk's DCM, moving on with the "
                      "walk, cannot be stopped over it: give the next footstep)")
    moved = np.zeros(dae.n_i)  # the capture rule's move of the next footstep [m]
    follow = False  # the capture rule moves the footsteps after the next one with it
    crossing = False  # the capture rule's step is a crossing step (docs/replanning.md)
    timing = None  # the capture rule's change of the swing under way: {"from_s", "to_s"} of its single support
    rounds = []
    warm = warm_for(dae)
    solution = None
    ahead_given = list(ahead)  # before the capture rule's moves
    expected = capture.amplitude(basis)  # the amplitude the pendulum expects of the walk being solved
    tried = []  # what the capture rule tried, each time it chose (capture_timing)
    rechosen = False  # the choice made again with the exact solve's correction (at most once)
    choice = None  # the capture rule's last choice (TimingChoice.key)
    chosen_bias = 0.0  # the amplitude's correction it was made with
    blocked_why = ""  # why the exact solve found the last of them blocked
    memos: dict = {}  # per amplitude correction: the footstep checks' answers, for the rule's next choice
    blocked_choices: list = []  # its choices the exact solve found blocked by a leg's reach, not made again

    def crossing_refused(exc: Exception) -> NotCapturableError:
        """The crossing step is the capture rule's last choice: a step it cannot make, or a joint it
        takes past its limits, refuses the state."""
        return _not_capturable(capture, t_j, moved, ahead, f"the crossing step, after: {tried[-1]}: {exc}")

    def choose(bias):
        """capture_timing over the footsteps as given; adopts its answer or refuses the state."""
        nonlocal ahead, moved, dae, t_grid, basis, window_end, carried, capture, follow, timing, warm, expected
        nonlocal crossing, choice, chosen_bias
        chosen_bias = bias
        chosen = capture_timing(lambda st, fo, crossing=False: attempt(st, fo, bias, crossing), build, ahead_given,
                                swing_phase or junction.phase, t_bend, h, robot, state, closing,
                                crossing=crossing_allowed,
                                takes_effect=t_j + latency, skip=frozenset(blocked_choices),
                                memo=memos.setdefault(np.asarray(bias, dtype=float).tobytes(), {}))
        choice = chosen.key
        if chosen.result is None:
            exc = chosen.refusal
            if exc is None and blocked_choices:  # every choice left was blocked in the exact solve
                raise _not_capturable(capture, t_j, moved if np.any(moved) else None, ahead,
                                      f"every choice of the capture rule was blocked or refused (tried: "
                                      f"{chosen.describe()}); the last one's motion to rest {blocked_why}")
            if exc is None:
                raise _not_capturable(capture, t_j, None, ahead, none_left)
            raise _not_capturable(capture, t_j, exc.moved, exc.steps,
                                  f"{exc} (tried: {chosen.describe()})") from None
        ahead, moved, dae, (t_grid, basis, window_end, carried, capture), expected = chosen.result
        tried.append(chosen.describe())
        follow, crossing = chosen.follow, chosen.crossing
        if crossing:  # the move counts from the footsteps as given: the step ahead of the stance sole is part of it
            moved = np.array([ahead[0].x - ahead_given[0].x, ahead[0].y - ahead_given[0].y])[:dae.n_i]
        timing = None
        ph = swing_phase or junction.phase
        # the swing retimed: the one under way (single support), or the one the double support leads to
        swing_t0, planned = ((ph.t0, ph.duration) if ph.kind == "single" else (ph.t1, ahead_given[0].single_support))
        if abs(ahead[0].single_support - planned) > 1e-9:
            timing = {"single_support_from_s": float(planned),
                      "single_support_s": float(ahead[0].single_support),
                      "touch_down_from_s": float(swing_t0 + planned),
                      "touch_down_s": float(swing_t0 + ahead[0].single_support)}
        warm = warm_for(dae)
        rounds.append([float(x) for x in moved])

    def solve(d: DaeSystem, warm_from: WarmStart | None):
        """The exact solve of walk ``d`` on the current grid: (nodes, report, solver). Newton from the
        warm start, and if that fails, once more from the pendulum (a warm start can put Newton where
        its steps diverge: a G1 loop trial's replan whose full step sent the base 20 m away solved in
        3 steps from the pendulum)."""
        nonlocal cold_restarts
        full_t = d.gait.times()
        try:
            with d.gait.kept_feet():  # the soles' poses on the grid once, for the references and the warm start
                solver = JunctionSolver(d, t_grid, state, basis,
                                        lambda d=d, tf=full_t: _pendulum_guess(d, tf, node, state), warm=warm_from,
                                        zmp_offset=carried, tol=zmp_tol, constraint_tol=constraint_tol,
                                        progress=progress, previous=source.q[k_old - 1] if hold_previous else None)
                nodes, report = solver.solve(np.zeros((len(t_grid), d.n_i)))
        except ConvergenceError:
            if warm_from is None:
                raise
            cold_restarts += 1
            return solve(d, None)
        return nodes, report, solver

    cold_restarts = 0  # warm solves that failed and were made again from the pendulum

    failure = None  # the exact solve's ConvergenceError, when it is not the state's refusal
    capture_off_plan = not own_state and not user_steps  # a state off the plan, the footsteps the plan's
    round_ = -1
    while round_ < CAPTURE_ROUNDS:
        round_ += 1
        zmp_ref = nominal(dae)[:, :dae.n_i]
        fraction = _polygon_fraction(dae.gait, t_grid, basis, zmp_ref, robot.planar)
        if solution is None:
            wanted = capture.amplitude(basis)  # the pendulum's estimate
        else:
            wanted = solution[1]  # the exact solve's
            if fraction(wanted, ZMP_MARGIN / 2) >= 1.0 or round_ == CAPTURE_ROUNDS:
                break
        lam = fraction(wanted, ZMP_MARGIN)
        if lam < 1.0 and solution is None:
            # the pendulum's step: where, when the swing under way lands, and whether the footsteps
            # after it follow (capture_timing)
            choose(0.0)
        elif lam < 1.0:  # the ZMP can go only lam of the way: the next footstep takes the rest
            try:
                shift = _capture_move(dae, capture, basis, wanted, lam, zmp_ref, t_grid, ahead, build, carried,
                                      follow)
            except UnreachableStepError as exc:
                raise _not_capturable(capture, t_j, None, ahead, str(exc)) from None
            if shift is None:
                raise _not_capturable(capture, t_j, None, ahead, none_left)
            moved = moved + shift
            before = ahead[0]
            ahead, dae, refusal = moved_walk(ahead, shift, follow, t_grid, crossing)
            if crossing:
                moved = moved - shift + np.array([ahead[0].x - before.x, ahead[0].y - before.y])[:dae.n_i]
            if refusal is None:
                rounds.append([float(x) for x in moved])
            elif rechosen:
                raise _not_capturable(capture, t_j, moved, ahead, str(refusal))
            else:  # the exact amplitude asks more than the pendulum said: choose again with its correction
                rechosen = True
                choose(solution[1] - expected)
        elif solution is not None:
            break
        while True:
            try:
                nodes, report, solver = solve(dae, warm)
            except ConvergenceError as exc:
                blocked = exc.reach is not None or not np.isfinite(exc.residual)  # blocked by reach, or no start
                if not (blocked and capture_off_plan and not crossing):
                    failure = exc
                    break
                where = f" at t = {exc.reach[0]:.2f} s {exc.reach[1]}" if exc.reach is not None else f": {exc}"
                why = f"needs the base where a leg cannot follow{where}"
            else:
                if choice is None or not capture_off_plan or crossing:
                    break
                try:  # (the plan's own check, made on the result below, made here on the capture rule's choice)
                    check_joint_limits(robot, solver.t[2:], nodes.q[2:],
                                       finite_difference_velocity(dae.model, nodes.q, solver.h)[0][2:],
                                       joint_limit_margin)
                    break
                except JointLimitError as exc:
                    why = f"takes a joint past its limits: {exc}"
            blocked_why = why
            if choice is not None and len(blocked_choices) < capture_retries:
                # the capture rule's choice (or its moves with the exact amplitude) is one the legs
                # cannot make: its next choice, whose moves get their rounds again
                blocked_choices.append(choice)
                rounds.clear()
                choose(chosen_bias)
                round_ = 0
                continue
            # a state off the plan whose capture, as the rule chose it, needs the base where a leg
            # cannot follow (or has no configuration to start from), or a joint past its limits: the
            # state is refused, not the walk
            chose = f" (the capture rule's choice, after: {tried[-1]})" if tried else ""
            raise _not_capturable(capture, t_j, moved if np.any(moved) else None, ahead,
                                  f"its motion to rest over these footsteps{chose} {why}") from None
        if failure is not None:
            exc, failure = failure, None
            try:
                if exc.reach is not None:  # the ZMP's course needs the base where the legs cannot follow
                    refuse_blocked_by_reach(dae, exc)
                if user_steps:  # footsteps given that the legs cannot make in their timing: named, as a plan's are
                    check_pendulum(dae, t_grid[1:], _pendulum_guess(dae, dae.gait.times(), node, state)[0][1:])
            except UnreachableStepError as refusal:
                if crossing:
                    raise crossing_refused(refusal) from None
                raise
            named = name_the_stall(dae, exc) if user_steps else exc  # footsteps given: the one where it stalled
            raise ConvergenceError(f"replan at t = {t_j:.3f} s: {named}", exc.iterations, exc.residual,
                                   reach=exc.reach, at=exc.at) from None
        solution = (nodes, solver.bump.copy(), solver, report)
        c = dae.constraints
        c.at(state.q)
        warm = WarmStart(nodes.q, np.ones(len(t_grid), dtype=bool), nominal(dae)[:, :dae.n_i],
                         solution[1], c.independent_jacobian() @ state.v, np.zeros(dae.n_i))
    nodes, bump, solver, report = solution
    # the capture rule moved or retimed a step, or a crossing step has landed: the legs keep clear
    if np.any(moved) or timing is not None or crossed_landed:

        try:
            what = ("the walk after the crossing step" if not ahead else  # (no footstep left: the walk ends)
                    f"the capture step ({ahead[0].foot} foot moved by "
                    + ", ".join(f"{a} {x * 1e3:+.0f} mm" for a, x in zip("xy", moved)) + ")")
            check_leg_clearance(robot, t_grid[1::LEG_CHECK_EVERY], nodes.q[1::LEG_CHECK_EVERY], what,
                                junction.next_step)
        except UnreachableStepError as exc:
            chose = f" (the capture rule's choice, after: {tried[-1]})" if tried else ""
            raise _not_capturable(capture, t_j, moved, ahead, f"{exc}{chose}") from None
    zmp_ref = nominal(dae)
    zmp_ref[:, :dae.n_i] += basis[:, None] * bump[None, :]
    index, regions = support_regions(dae.gait, t_grid, robot.planar)
    margin = polygon_margin(index[1:], regions, zmp_ref[1:, :dae.n_i])
    if np.min(margin) < 0:
        raise _not_capturable(capture, t_j, moved, ahead,
                              f"after {CAPTURE_ROUNDS} moves of the step the desired ZMP is still "
                              f"{-np.min(margin) * 1e3:.1f} mm outside the support polygon")
    record = {
        "t_s": t_j, "t_requested_s": float(t), "from_plan_state": own_state,
        "footsteps_given": user_steps, "horizon_footsteps": horizon, "footsteps_planned": len(ahead),
        "settle_s": dae.gait.walk.stand_after, "walk_stand_after_s": walk.stand_after,
        "latency_s": float(latency), "takes_effect_s": t_j + float(latency),
        "zmp_amplitude_m": [float(x) for x in bump], "zmp_window_s": [t_j, float(window_end)],
        "zmp_profile": "1 - smoothstep over the window (walkgen.planner.replan.bump_basis)",
        "zmp_polygon_margin_m": float(np.min(margin)),
        "zmp_carried_m": float(np.max(np.abs(carried))),
        "dcm_offset_m": [float(x) for x in capture.dcm_offset], "omega_1_s": capture.omega,
        "capture_step_moved_m": [float(x) for x in moved] if np.any(moved) else None,
        "capture_rounds": rounds, "capture_timing": timing, "capture_tried": tried, "capture_crossing": crossing,
        "capture_steps_moved": 0 if not np.any(moved) else (len(ahead) - int(closing) if follow else 1),
        "start": solver.started, "cold_restarts": cold_restarts,
        "retargets": list(source.retargets) + _retarget_record(dae.gait, t_bend),
        "footsteps_after_horizon": [fs.to_dict() for fs in _after_horizon(given, horizon, ahead, ahead_given, closing,
                                                                         follow, bool(old_gait.boxes))],
        "closing_step": closing,
        "junction_previous_node": "the plan's own sample (held)" if hold_previous else "ghost (the state's velocity)",
        "state_constraint_residual": float(np.max(np.abs(_state_phi(dae, state, t_j)))),
        # the node before the junction (the ghost of the state's velocity, or the plan's own sample): with it
        # the first sample's velocity and acceleration are the plan's, which plan.csv alone does not hold
        "previous_node": dict(zip(robot.coordinate_names, (float(x) for x in nodes.q[0]))),
    }
    solver_meta = {"newton_iterations": report.iterations, "newton_matrices": report.jacobians,
                   "residual_history_m": report.residual_history, "line_search_steps": report.step_history,
                   "tolerance_m": zmp_tol, "tolerance_requested_m": tol, "constraint_tolerance": constraint_tol,
                   "nodes": int(len(t_grid) - 1),
                   "rigid_joints": 0 if solver.rigid_q is None else int(len(solver.rigid_q)),
                   "zmp_definition": "sampled motion, central differences (walkgen.planner.discrete); the first "
                                     "sample's uses the ghost node of the state's velocity"}
    out = assemble(dae, solver, nodes, zmp_ref, solver_meta)
    # as a plan from rest is: a replan that takes a joint past its limits is refused (the junction's
    # sample is the state's own, not the replan's doing)
    try:
        check_joint_limits(robot, out.t[1:], out.q[1:], out.v[1:], joint_limit_margin)
    except JointLimitError as exc:
        if not crossing:
            raise
        raise crossing_refused(exc) from None
    record["seconds"] = time.perf_counter() - started
    out.meta["replan"] = record
    out.meta["timings"] = {"newton_s": report.seconds, "total_s": record["seconds"]}
    return out


def _after_horizon(given: list[Footstep], horizon: int | None, ahead: list[Footstep], ahead_given: list[Footstep],
                   closing: bool, follow: bool, treads: bool) -> list[Footstep]:
    """The footsteps beyond a receding horizon (planned by a later replan): as given, or, when the
    capture rule displaced the horizon's footsteps together (a second step, a crossing step), displaced
    with them, so that the walk goes on from where its feet now are (on flat ground only: a footstep
    on a tread keeps its place, checked when a horizon reaches it)."""
    after = list(given[horizon:]) if horizon is not None else []
    last = len(ahead) - 1 - int(closing)  # the horizon's last footstep of the walk (not the closing one)
    if not (after and follow and not treads and last >= 0):
        return after
    dx, dy = ahead[last].x - ahead_given[last].x, ahead[last].y - ahead_given[last].y
    return [dataclasses.replace(fs, x=fs.x + dx, y=fs.y + dy) for fs in after]


def _polygon_fraction(gait: GaitReference, t: np.ndarray, basis: np.ndarray, zmp_ref: np.ndarray, planar: bool):
    """(amplitude, margin) -> the largest fraction of ``amplitude`` (n_i,) [m] the profile ``basis``
    can carry with the desired ZMP ``margin`` [m] inside the support polygon over the window."""
    window = basis > 0
    index, regions = support_regions(gait, t[window], planar)
    return lambda amplitude, margin: largest_fraction(index, regions, zmp_ref[window],
                                                      basis[window, None] * amplitude[None, :], margin)


def _retarget_record(gait: GaitReference, t_bend: float) -> list:
    if not isinstance(gait, RetargetedGait) or gait.retarget is None:
        return []
    _, ph, delta, t1_old = gait.retarget
    retimed = abs(t1_old - ph.t1) > 1e-9
    if not (np.any(delta) or retimed):
        return []
    out = {"step": ph.step, "t_s": t_bend, "from": [float(x) for x in ph.swing_to - delta]}
    if gait.crossing:
        out["crossing"] = True
    if gait.apex_change:
        out["apex_change_m"] = float(gait.apex_change)
    if retimed:
        out["single_support_from"] = float(t1_old - ph.t0)
    return [out]


def _state_phi(dae: DaeSystem, state: RobotState, t_j: float) -> np.ndarray:
    ref = dae.constraints.references(np.array([t_j])).pos[0]
    dae.constraints.at(state.q)
    return dae.constraints.residual(state.q, ref)


def _check_state_on_references(dae: DaeSystem, state: RobotState, t_j: float, robot: Robot) -> None:
    phi = np.abs(_state_phi(dae, state, t_j))
    k = int(np.argmax(phi))
    if phi[k] > STATE_TOLERANCE:
        label = dae.constraints.row_labels()[k]
        raise ReplanError(f"replan: the state is off the walk's prescribed motions at t = {t_j:.3f} s by "
                          f"{phi[k]:.2e} (row {label}, m or rad; at most {STATE_TOLERANCE:.0e}): the next sample "
                          f"would jump back onto them")


def source_zmp(source: PlanSource, t: np.ndarray, old: GaitReference, n_i: int) -> np.ndarray:
    """(T, n_i) [m] the desired ZMP the source plan follows at times ``t`` (with its own amplitude, if
    it was replanned), its gait's where it has no samples."""
    out = old.zmp(t).pos[:, :n_i]
    k = np.rint((t - source.t[0]) / source.h).astype(int)
    ok = (k >= 0) & (k < len(source.t))
    out[ok] = source.zmp_ref[k[ok], :n_i]
    return out


def _warm_configurations(source: PlanSource, t: np.ndarray, old: GaitReference, new: GaitReference,
                         n_i: int, rate_old: np.ndarray, rate_end: np.ndarray) -> WarmStart:
    """The source plan on the grid: its configurations where it has them, ``given`` up to the first
    time the new walk's prescribed motions (soles, base height) part from the old walk's (after it
    the old configurations are far from the new constraints: a receding horizon stops where the old
    plan walks on)."""
    q = np.full((len(t), source.q.shape[1]), np.nan)
    k = np.rint((t - source.t[0]) / source.h).astype(int)
    ok = (k >= 0) & (k < len(source.t))
    q[ok] = source.q[k[ok]]
    zmp = source_zmp(source, t, old, n_i)
    same = ok.copy()
    for side in ("left", "right"):
        same &= np.all(np.abs(new._foot(side, t).pos - old._foot(side, t).pos) < 1e-9, axis=1)
    same &= np.abs(new.base_height(t).pos[:, 0] - old.base_height(t).pos[:, 0]) < 1e-9
    parted = np.flatnonzero(~same[2:])
    given = np.ones(len(t), dtype=bool)
    if parted.size:
        given[2 + parted[0]:] = False
    return WarmStart(q, given, zmp, np.zeros(n_i), rate_old, rate_end)


def bend(chi: np.ndarray, k: int, value: np.ndarray, rate: np.ndarray, omega: float, h: float) -> np.ndarray:
    """χ (T, n_i) bent from node k on to pass through ``value`` at rate ``rate`` there, by the
    pendulum's stable mode: + (Δ + (Δ' + ω Δ) τ) e^{-ω τ}, τ = t - t_k, Δ = value - χ_k and
    Δ' = rate - χ̇_k (central difference), so the change is Δ at t_k with slope Δ', and fades."""
    tau = np.maximum(np.arange(len(chi)) - k, 0)[:, None] * h
    delta = value - chi[k]
    d_rate = rate - (chi[min(k + 1, len(chi) - 1)] - chi[max(k - 1, 0)]) / (2 * h)
    out = chi + (delta + (d_rate + omega * delta) * tau) * np.exp(-omega * tau)
    out[:k] = chi[:k]
    return out


def _pendulum_guess(dae: DaeSystem, t_full: np.ndarray, node: int, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
    """χ (T, n_i) and α (n_i) to start from without an earlier plan: the linear inverted pendulum
    over the new walk from rest (as :func:`~walkgen.planner.plan_walk` starts; from
    :data:`PENDULUM_LOOKBACK` before the junction), on the solver's grid, bent onto the state's χ
    and χ̇ at the junction (:func:`bend`); α = 0. (The
    pendulum's own junction problem, :func:`pendulum_change`, is no better a start here: its χ
    differs from the multibody robot's by the swing leg's share, which it reads as a DCM offset.)"""
    q_stand = standing_guess(dae)
    h = float(t_full[1] - t_full[0])
    first = max(node - 1 - int(round(PENDULUM_LOOKBACK / h)), 0)
    chi = initial_guess(dae, t_full[first:], q_stand)
    chi = chi[node - 1 - first:] if node >= 1 else np.vstack([chi[:1], chi])
    c = dae.constraints
    c.at(state.q)
    omega = np.sqrt(GRAVITY / pin.centerOfMass(dae.model, dae.data, q_stand)[2])
    return bend(chi, 1, c.independent(), c.independent_jacobian() @ state.v, omega, h), np.zeros(dae.n_i)


def closing_step(last: Footstep, robot: Robot, walk: WalkDescription) -> Footstep:
    """The footstep that brings the other foot alongside ``last`` (at the feet's standing lateral
    distance, in ``last``'s heading, on its tread), as a straight walk ends: a receding horizon
    closes with it when the pendulum says the robot cannot stop in its last stride."""
    other = "left" if last.foot == "right" else "right"
    lateral = robot.foot_lateral[other] - robot.foot_lateral[last.foot]
    return Footstep(other, last.x - np.sin(last.yaw) * lateral, last.y + np.cos(last.yaw) * lateral, last.z,
                    last.yaw, walk.single_support, walk.double_support)


def crossing_ahead(gait: GaitReference, step: Footstep, k: int, sole_size: tuple) -> np.ndarray:
    """The move (x, y) [m] along the stance foot's heading that puts footstep ``k`` (``step``, the
    swing under way) with its sole ahead of the stance sole by the feet's gap (``FOOT_GAP``) and
    :data:`CROSSING_AHEAD`, so that it may land across the stance foot (0 if it is that far ahead
    already): the stance foot's pose is its last footstep before ``k`` (or its standing place)."""
    other = OTHER[step.foot]
    stance = np.asarray(gait.start[other], dtype=float)
    for fs in gait.footsteps[:k - 1]:
        if fs.foot == other:
            stance = np.array([fs.x, fs.y, fs.z, fs.yaw])
    heading = np.array([np.cos(stance[3]), np.sin(stance[3])])
    ahead = float((np.array([step.x, step.y]) - stance[:2]) @ heading)
    need = sole_size[0] + FOOT_GAP + CROSSING_AHEAD
    return heading * max(0.0, need - ahead)


def _moved(steps: list[Footstep], shift: np.ndarray, follow: bool = False) -> list[Footstep]:
    """``steps`` with the first moved by ``shift`` (x, y) [m]; ``follow``: every later one too."""
    dx, dy = float(shift[0]), float(shift[1]) if len(shift) > 1 else 0.0
    n = len(steps) if follow else 1
    return [dataclasses.replace(fs, x=fs.x + dx, y=fs.y + dy) for fs in steps[:n]] + list(steps[n:])


def _capture_move(dae, capture: CaptureModel, basis, wanted, lam, zmp_ref, t, ahead, build,
                  carried, follow: bool = False) -> np.ndarray | None:
    """:func:`capture_step` for what the amplitude ``wanted`` asks beyond the fraction ``lam`` the
    polygon allows; None if no footstep remains."""
    if not ahead:
        return None
    probe = 0.01
    probed = build(_moved(ahead, np.r_[probe, np.zeros(dae.n_i - 1)], follow), True)
    moved_zmp = probed.gait.zmp(t).pos[:, :dae.n_i] + carried[:, :dae.n_i]
    B_alpha, B_step = capture_gains(capture, basis, zmp_ref, moved_zmp, probe)
    if abs(B_step) < STEP_INFLUENCE_MIN * abs(B_alpha):  # the step hardly acts where the capture is weighed
        refusal = UnreachableStepError(
            f"moving the next footstep ({ahead[0].foot} foot) hardly moves the desired ZMP where the capture is "
            f"weighed (by {abs(B_step / B_alpha):.1%} of what the ZMP's amplitude does: it lands after that "
            f"window): no place of it brings the state to rest", step=0, excess=0.0)
        refusal.moved, refusal.steps = None, ahead
        raise refusal
    excess = dataclasses.replace(capture, needed=B_alpha * (1.0 - lam) * wanted)
    return capture_step(excess, basis, np.zeros(dae.n_i), zmp_ref, moved_zmp, probe)


def _not_capturable(capture: CaptureModel, t_j, moved, ahead, reason: str) -> NotCapturableError:
    off = ", ".join(f"{a} {x * 1e3:+.0f} mm" for a, x in zip("xy", capture.dcm_offset))
    need = ""
    if moved is not None and ahead:
        fs = ahead[0]
        need = (f"; with the ZMP kept {ZMP_MARGIN * 1e3:.0f} mm inside the support polygon it would take moving "
                f"the next step ({fs.foot} foot) by " + ", ".join(f"{a} {x * 1e3:+.0f} mm" for a, x in zip("xy", moved))
                + f" (to x = {fs.x:.3f} m" + ("" if len(moved) < 2 else f", y = {fs.y:.3f} m") + ")")
    return NotCapturableError(
        f"the state at t = {t_j:.3f} s cannot be brought to rest: its DCM (c + ċ/ω, ω = {capture.omega:.2f}/s) is "
        f"off the plan's by {off}{need}, and {reason}", t_j, capture.dcm_offset.copy(),
        None if moved is None else np.asarray(moved).copy())


def assemble(dae: DaeSystem, solver: JunctionSolver, nodes: Nodes, zmp_ref: np.ndarray, solver_meta: dict) -> Plan:
    """The :class:`Plan` of the solved nodes from the junction on (the ghost dropped)."""
    robot, model, gait = dae.robot, dae.model, dae.gait
    t = solver.t[1:]
    v, a = finite_difference_velocity(model, nodes.q, solver.h)
    q = nodes.q[1:]
    mass = solver.bodies.mass
    com = np.einsum("i,kij->kj", mass, nodes.c[1:]) / mass.sum()
    residual = np.max(np.abs(nodes.phi[1:]), axis=1)
    residual[0] = float(np.max(np.abs(_state_phi(dae, solver.state, float(t[0])))))
    contact = np.column_stack([gait.in_contact(s, t) for s in ("left", "right")])
    meta = {
        "walk": gait.walk.record(),
        "robot": {**robot.identity(), "mass_kg": dae.mass, "planar": robot.planar, "source": robot.source},
        "solver": solver_meta,
        "joints_beyond_limits": robot.joints_beyond_limits(q),
        "footsteps": gait.footstep_records(),
        "terrain": terrain_record(gait),
        "phases": [{"kind": p.kind, "t0": p.t0, "t1": p.t1, "stance": list(p.stance), "step": p.step}
                   for p in gait.phases],
    }
    return Plan(t=t, q=q, v=v[1:], a=a[1:], zmp_ref=zmp_ref[1:], zmp=nodes.zmp[1:], com=com, contact=contact,
                coordinate_names=robot.coordinate_names, planar=robot.planar, method="bvp",
                constraint_residual=residual, meta=meta,
                zmp_plane=None if gait.flat else solver.zmp_plane[1:])


def pushed_state(plan: Plan | PlanTable | str | os.PathLike, t: float, base_velocity,
                 robot: Robot | None = None) -> RobotState:
    """The plan's state at ``t`` with ``base_velocity`` (n_i,) [m/s] added to the base's horizontal
    velocity χ̇, the joints moving so that every prescribed motion keeps its velocity (eq. 17:
    v + ∂q/∂χ Δχ̇): a push on the trunk with the stance foot held by the ground."""
    source = PlanSource.of(plan, robot)
    k = source.node(t)
    dae = DaeSystem(source.robot, GaitReference(source.walk, source.robot.foot_lateral,
                                                (source.robot.sole_length, source.robot.sole_width)),
                    posture_joints=source.robot.posture_joints)
    dv = real_array(base_velocity)
    if dv is None:  # (a complex array was cast with a ComplexWarning, its imaginary part dropped)
        raise ReplanError(f"pushed_state: base_velocity is not an array of real numbers [m/s], got "
                          f"{describe(base_velocity)}")
    if dv.shape != (dae.n_i,):
        raise ReplanError(f"pushed_state: base_velocity has shape {dv.shape}; this robot's base moves in "
                          f"{dae.n_i} horizontal axes")
    if not np.all(np.isfinite(dv)):
        raise ReplanError(f"pushed_state: base_velocity {dv.tolist()} is not finite")
    q = source.q[k]
    dae.constraints.at(q)
    return RobotState(q.copy(), source.v[k] + dae.tangent() @ dv)


def splice(before: Plan, after: Plan) -> np.ndarray:
    """Configurations (T, nq) of ``before`` up to ``after``'s first sample, then ``after``'s: the
    motion the robot makes when the replan takes over."""
    h = float(before.t[1] - before.t[0])
    k = int(round((after.t[0] - before.t[0]) / h))
    return np.vstack([before.q[:k], after.q])
