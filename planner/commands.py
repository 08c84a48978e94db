"""Velocity commands to footsteps: walk on a schedule of (forward, sideways, turning) speeds.

A command holds from its time ``t`` until the next one: forward speed ``vx`` [m/s], sideways
speed ``vy`` [m/s] (to the left positive) and turning rate ``wz`` [rad/s] (to the left
positive), all in the frame of the walking path. A schedule is a list of commands and a total
``duration`` [s]; command times run on the walk's clock from the moment walking starts (the end
of ``stand_before``), so the k-th footstep touches down at ``t = k T``, ``T`` the step period
(single + double support).

**The stepping model** (:class:`Stepper`). The path runs midway between the feet. At each
touchdown the stance foot's mirror point on the path (the stance sole moved by minus its
standing lateral offset, in its own frame) is advanced by the commanded twist integrated over one
step period (:meth:`Stepper.advance`); the swing foot lands at that advanced point moved by its
own standing lateral offset, yawed like the path. So the soles stay one stance width apart across
the path, and a straight command reproduces the straight walk's footsteps. After the schedule's
last period the trailing foot comes alongside (one stance width from the stance foot). The first
footstep is chosen from the first command: a sideways command leads with the foot on its side,
a turn with the foot on the turning side (that hip opens first), otherwise the walk's
``first_foot``; the feet then alternate.

Each footstep depends only on the stance foot and the schedule from its touchdown on
(:meth:`Stepper.next_footstep`): a replanner can re-read a changed schedule at every touchdown.

**Limits** (:class:`StepLimits`), per step period, from the robot: the step the legs reach in
double support at the walk's base height (the feasibility module's leg reach), the yaw step the
hip-yaw joints allow (each foot turns half of it from the base), and the soles' collision
margin, which limits side steps (the inner foot closes the stance by one step) and turns in
place (the soles splay by the step's yaw). The robot file's ``[walk]`` may set them
(:data:`LIMIT_KEYS`). A command beyond a limit is refused (:class:`~walkgen.errors.ConfigError`,
exit 2), naming the command, the limit and by how much: clipping would walk a path other than
the one asked for, which the plan's user might not notice. The generated footsteps then pass the
planner's usual footstep checks (:mod:`walkgen.planner.feasibility`), which also judge the
combinations (an arc, a step too long for its timing).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from walkgen.errors import ConfigError, UnreachableStepError
from walkgen.inputs import check_table, checked_number, finite_number
from walkgen.models.robot_file import COMMAND_LIMIT_KEYS

COMMAND_KEYS = ("t", "vx", "vy", "wz")
#: The robot file's ``[walk]`` keys that bound a command, per step period.
#: the robot file's ``[walk]`` limit keys (read, as positive numbers, by :mod:`walkgen.models.robot_file`)
LIMIT_KEYS = COMMAND_LIMIT_KEYS
OTHER = {"left": "right", "right": "left"}


@dataclass(frozen=True)
class Command:
    """From time ``t`` [s] on: forward ``vx`` [m/s], sideways ``vy`` [m/s], turning ``wz`` [rad/s]."""

    t: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0

    def __post_init__(self) -> None:
        for key in COMMAND_KEYS:
            checked_number(getattr(self, key), f"Command key {key!r}")

    def to_dict(self) -> dict:
        return {"t": self.t, "vx": self.vx, "vy": self.vy, "wz": self.wz}

    def label(self, index: int) -> str:
        """``command 2 (t = 3.00 s: vx = 0.2 m/s, vy = 0 m/s, wz = 0.1 rad/s)`` (1-based index)."""
        return (f"command {index} (t = {self.t:g} s: vx = {self.vx:g} m/s, vy = {self.vy:g} m/s, "
                f"wz = {self.wz:g} rad/s)")


@dataclass(frozen=True)
class CommandSchedule:
    """Commands in increasing time, the first at t = 0, and the total ``duration`` [s]."""

    commands: tuple
    duration: float

    def __post_init__(self) -> None:
        if not isinstance(self.commands, tuple) or not self.commands or \
                not all(isinstance(c, Command) for c in self.commands):
            raise ConfigError(f"a command schedule is a non-empty tuple of Command, got {self.commands!r}")
        if self.commands[0].t != 0.0:
            raise ConfigError(f"{self.commands[0].label(1)}: the first command must start at t = 0 (when the "
                              f"walk starts), got t = {self.commands[0].t:g} s")
        for i in range(1, len(self.commands)):
            a, b = self.commands[i - 1], self.commands[i]
            if not b.t > a.t:
                raise ConfigError(f"{b.label(i + 1)}: command times must increase; t = {b.t:g} s is not after "
                                  f"command {i}'s t = {a.t:g} s")
        checked_number(self.duration, "'duration'", positive=True, unit="s")  # after the commands: a duration
        if not self.duration > self.commands[-1].t:  # left out is derived from them (commands_option)
            raise ConfigError(f"'duration' = {self.duration:g} s must be after the last command's time "
                              f"(t = {self.commands[-1].t:g} s, {self.commands[-1].label(len(self.commands))})")

    # ------------------------------------------------------------------ reading
    @classmethod
    def from_input(cls, items, duration, source: str = "walk description") -> CommandSchedule:
        """From ``[[command]]`` tables (or dicts, or :class:`Command` objects) and ``duration``;
        a :class:`CommandSchedule` or its :meth:`to_dict` is taken as it is. Errors name the
        command (1-based) and the key."""
        if isinstance(items, CommandSchedule):
            if duration is not None:
                return cls(items.commands, checked_number(duration, f"{source}: 'duration'", positive=True, unit="s"))
            return items
        if isinstance(items, Mapping) and set(items) <= {"command", "duration"}:  # to_dict's form
            if duration is None:
                duration = items.get("duration")
            items = items.get("command")
        if isinstance(items, (Command, Mapping)):
            items = [items]
        if isinstance(items, (list, tuple)) and items and duration is None:
            raise ConfigError(f"{source}: a command schedule needs a 'duration' [s] (how long the commands "
                              f"drive the walk; the feet then come side by side)")
        if duration is not None:
            duration = checked_number(duration, f"{source}: 'duration'", positive=True, unit="s")
        return cls(parse_commands(items, source), duration)

    def to_dict(self) -> dict:
        """``{"duration": ..., "command": [...]}``: the walk file's form, read back by :meth:`from_input`."""
        return {"duration": self.duration, "command": [c.to_dict() for c in self.commands]}

    # ------------------------------------------------------------------ time
    def pieces(self, t0: float, t1: float) -> list[tuple[Command, float]]:
        """(command, seconds) over [t0, t1], each command for the time it holds; nothing after
        ``duration`` (the commands stop)."""
        t1 = min(t1, self.duration)
        out = []
        bounds = [c.t for c in self.commands[1:]] + [math.inf]
        for c, end in zip(self.commands, bounds):
            lo, hi = max(t0, c.t), min(t1, end)
            if hi > lo:
                out.append((c, hi - lo))
        return out

    def path(self, times, start: tuple = (0.0, 0.0, 0.0)) -> np.ndarray:
        """(T, 3) the path's pose (x, y [m], yaw [rad], yaw unwrapped) at command ``times`` [s] from
        ``start`` at t = 0, the commanded twist integrated exactly (as :class:`HolonomicStepper`
        moves it); it stands after ``duration``."""
        out = []
        for t in np.atleast_1d(np.asarray(times, dtype=float)):
            pose, yaw = _se2(*start), start[2]
            for c, dt in self.pieces(0.0, float(t)):
                pose = pose * pin.exp6(pin.Motion(np.array([c.vx, c.vy, 0.0, 0.0, 0.0, c.wz]) * dt))
                yaw += c.wz * dt
            out.append((pose.translation[0], pose.translation[1], yaw))
        return np.array(out, dtype=float).reshape(-1, 3)

    def known_at(self, t: float) -> CommandSchedule:
        """The schedule as a teleoperator has sent it by command time ``t`` [s]: the commands that
        started by then, the last of them held to ``duration``."""
        return CommandSchedule(tuple(c for c in self.commands if c.t <= t + 1e-9), self.duration)

    def periods(self, period: float) -> int:
        """Number of step periods the schedule drives (the last may end after ``duration``)."""
        return max(math.ceil(self.duration / period - 1e-9), 1)

    # ------------------------------------------------------------------ checks
    def check(self, walk, robot) -> None:
        """Refuse a command the robot cannot follow: sideways or turning on a planar robot, or
        beyond :class:`StepLimits` (:class:`~walkgen.errors.ConfigError`, exit 2)."""
        period = walk.single_support + walk.double_support
        limits = StepLimits.of(robot, walk)
        timing = f"per step period of {period:g} s ({walk.single_support:g} s single + {walk.double_support:g} s " \
                 f"double support)"
        for i, c in enumerate(self.commands, start=1):
            if robot.planar and (c.vy or c.wz):
                raise ConfigError(f"{c.label(i)}: robot {robot.name!r} is planar (it walks in the x-z plane): it can "
                                  f"neither side-step nor turn; give only vx (vy = wz = 0)")
            for value, limit, unit in ((c.vx, limits.forward, "m"), (c.vy, limits.sideways, "m"),
                                       (c.wz, limits.turn, "rad")):
                step = abs(value) * period
                if step > limit.value + 1e-12:
                    raise ConfigError(
                        f"{c.label(i)}: {step:.4g} {unit} {timing}, beyond the robot's {limit.name} "
                        f"{limit.value:.3f} {unit} ({limit.why}) by {step - limit.value:.3g} {unit} "
                        f"({(step - limit.value) / period:.3g} {unit}/s); command less or shorten the steps")

    def origin(self, step: int, period: float) -> str:
        """Which command(s) made footstep ``step`` (1-based) of a walk with step ``period`` [s]."""
        t0, t1 = (step - 1) * period, step * period
        if step > self.periods(period):
            return f"footstep {step} brings the feet side by side after the schedule's end (t = {self.duration:g} s)"
        made = [f"{self.commands[i].label(i + 1)}" for i, c in enumerate(self.commands)
                if any(c is p for p, _ in self.pieces(t0, t1))]
        return f"footstep {step} is made by {' and '.join(made)} over command time {t0:g}-{t1:g} s"


def parse_commands(items, source: str) -> tuple:
    """:class:`Command` s from ``[[command]]`` tables (dicts, or :class:`Command` objects: the same
    list of either means the same); each table's keys and numbers checked, not yet their order
    (:class:`CommandSchedule` does that). Errors name the command (1-based) and the key."""
    if not isinstance(items, (list, tuple)) or not items:
        raise ConfigError(f"{source}: 'command' must be a non-empty list of tables ([[command]]) with keys "
                          f"{', '.join(COMMAND_KEYS)}, got {items!r}")
    out = []
    for n, item in enumerate(items, start=1):
        where = f"{source}: command {n}"
        if isinstance(item, Command):
            item = item.to_dict()
        check_table(item, COMMAND_KEYS, where)
        if "t" not in item and n > 1:
            raise ConfigError(f"{where}: missing key 't' (the time [s] it starts; only the first command "
                              f"may leave it out, starting at 0)")
        values = {k: checked_number(item[k], f"{where}: key {k!r}") for k in COMMAND_KEYS if k in item}
        out.append(Command(**values))
    return tuple(out)


def names_the_command(plan_walk):
    """Decorate ``plan_walk(walk, ...)``: a footstep of a command walk refused by a footstep check
    (:class:`~walkgen.errors.UnreachableStepError`) is also named by the command that made it."""
    @functools.wraps(plan_walk)
    def wrapper(walk, *args, **kwargs):
        try:
            return plan_walk(walk, *args, **kwargs)
        except UnreachableStepError as exc:
            if walk.commands is None or not exc.step:
                raise
            origin = walk.commands.origin(exc.step, walk.single_support + walk.double_support)
            raise UnreachableStepError(f"{exc}; {origin}", step=exc.step, excess=exc.excess) from None

    return wrapper


def pop_schedule(data: dict, source: str) -> CommandSchedule | None:
    """The schedule of a walk description's ``[[command]]`` tables (or ``commands``: a list, a
    CommandSchedule or its ``to_dict``) and ``duration``, taken out of ``data`` (the walk's keys);
    None without them. Footsteps or the straight walk's ``steps``, ``step_length`` beside them are
    refused: the commands make the steps."""
    if "command" in data and data.get("commands") is not None:
        raise ConfigError(f"{source}: give the commands once, as 'command' or as 'commands'")
    items = data.pop("command", None)
    alternative = data.pop("commands", None)
    if items is None:
        items = alternative
    duration = data.pop("duration", None)
    if items is None:
        if duration is not None:
            raise ConfigError(f"{source}: 'duration' = {duration!r} is the length of a command schedule; this walk "
                              f"has no commands ([[command]] tables)")
        return None
    if "footstep" in data:
        raise ConfigError(f"{source}: a walk has either [[footstep]] tables or [[command]] tables, not both")
    generator = [k for k in ("steps", "step_length") if k in data]
    if generator:
        one = len(generator) == 1
        raise ConfigError(f"{source}: {', '.join(repr(k) for k in generator)} belong{'s' if one else ''}"
                          f" to a straight walk; a walk driven by [[command]] tables takes its steps from the "
                          f"commands: remove {'it' if one else 'them'}")
    return CommandSchedule.from_input(items, duration, source)


# ---------------------------------------------------------------------- limits
@dataclass(frozen=True)
class Limit:
    """One bound on a command, per step period: its ``name``, ``value`` [m or rad] and where it comes from."""

    name: str
    value: float
    why: str


@dataclass(frozen=True)
class StepLimits:
    """How far one step period may move the path: ``forward`` (and backward) [m], ``sideways`` [m],
    ``turn`` [rad]."""

    forward: Limit
    sideways: Limit
    turn: Limit

    @classmethod
    def of(cls, robot, walk) -> StepLimits:
        """The robot file's ``[walk]`` limits (``robot.command_limits``), the rest derived from the
        model (once per robot and base height: every walk description with commands asks)."""
        key = (id(robot), walk.base_height)
        cached = _LIMITS.get(key)
        if cached is None or cached[0] is not robot:
            cached = _LIMITS[key] = (robot, cls._derive(robot, walk))
        return cached[1]

    @classmethod
    def _derive(cls, robot, walk) -> StepLimits:
        # here, not at the top: an import cycle (planner -> planner.api -> planner.commands)
        from walkgen.planner.feasibility import FOOT_GAP, TURN_MARGIN, hip_yaw_joints, leg_limits

        given = check_limit_keys(robot.command_limits, f"robot file {robot.file!r} [walk]")
        gap = given.get("min_foot_gap", FOOT_GAP)
        view = _ModelView(robot)
        reach = double_support_reach(robot, walk, leg_limits(view))
        forward = Limit("max_step_forward", reach, f"the legs' reach in double support at base height "
                        f"{walk.base_height:g} m")
        if robot.planar:
            none = Limit("sideways and turning limit", 0.0, "a planar robot")
            out = {"forward": forward, "sideways": none, "turn": none}
        else:
            width = robot.foot_lateral["left"] - robot.foot_lateral["right"]
            close = width - robot.sole_width - gap
            sideways = Limit("max_step_sideways", close, f"the inner foot closes the {width:.3f} m stance by one "
                             f"step; soles {robot.sole_width:g} m wide keep {gap:g} m apart") \
                if close <= reach else Limit("max_step_sideways", reach, forward.why)
            splay = splay_limit(width - robot.sole_width, robot.sole_length, gap)
            turn = Limit("max_step_turn", splay, f"the soles splay by the step's yaw; {robot.sole_length:g} m long "
                         f"soles keep {gap:g} m apart")
            joints = hip_yaw_joints(view)
            for side, (iq, _sign, lo, hi) in joints.items():
                q0 = float(robot.q_neutral[iq])
                half = min(hi - TURN_MARGIN - q0, q0 - (lo + TURN_MARGIN))
                if 2 * half < turn.value:
                    turn = Limit("max_step_turn", 2 * half, f"each foot turns half the step from the base; the "
                                 f"{side} hip's yaw range [{lo:.3f}, {hi:.3f}] rad, {TURN_MARGIN} rad kept")
            out = {"forward": forward, "sideways": sideways, "turn": turn}
        names = {"forward": "max_step_forward", "sideways": "max_step_sideways", "turn": "max_step_turn"}
        for axis, key in names.items():
            if key in given:
                out[axis] = Limit(key, float(given[key]), "the robot file's [walk]")
        return cls(**out)


#: (id(robot), base height) -> (robot, its StepLimits); the robot kept so that its id stays its own
_LIMITS: dict = {}


class _ModelView:
    """What the feasibility module's :func:`~walkgen.planner.feasibility.leg_limits` and
    :func:`~walkgen.planner.feasibility.hip_yaw_joints` read of a DaeSystem: its robot and model
    (no gait is needed for them)."""

    def __init__(self, robot):
        self.robot, self.model = robot, robot.model


def double_support_reach(robot, walk, limits: dict) -> float:
    """[m] The longest step along the path both legs reach in double support with the base
    between the feet, at the walk's base height: the feasibility check's annuli
    (:func:`walkgen.planner.feasibility.check_reach`) around the two ankles touch. The hip and
    ankle offsets are the standing posture's (base and sole frames upright)."""
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.q_neutral)
    base = data.oMf[robot.frame_id(robot.base_frame)].translation
    centre, radius = {}, {}
    for side in robot.sole_frames:
        hip = data.oMf[robot.frame_id(robot.hip_frames[side])].translation - base
        sole = data.oMf[robot.frame_id(robot.sole_frames[side])].translation
        ankle = data.oMf[robot.frame_id(robot.ankle_frames[side])].translation - sole
        dz = walk.base_height + hip[2] - ankle[2]
        radius[side] = math.sqrt(max(limits[side][1] ** 2 - dz**2, 0.0))
        centre[side] = (np.array([0.0, robot.foot_lateral[side]]) + ankle[:2] - hip[:2])
        if robot.planar:
            centre[side][1] = 0.0
    gap = centre["left"] - centre["right"]
    total = radius["left"] + radius["right"]
    return float(math.sqrt(max(total**2 - gap[1] ** 2, 0.0)) - abs(gap[0]))


def splay_limit(clearance: float, length: float, gap: float) -> float:
    """[rad] The largest yaw step θ at which two soles ``length`` long, ``clearance`` apart side by
    side (stance width minus sole width), each turned θ/2 from their mean heading, keep ``gap``
    between their inner heel (or toe) corners: (clearance) cos(θ/2) − length sin(θ/2) ≥ gap."""
    r = math.hypot(clearance, length)
    if gap >= r:
        return 0.0
    return max(2 * (math.acos(gap / r) - math.atan2(length, clearance)), 0.0)


def check_limit_keys(values: Mapping, where: str) -> dict:
    """The robot file's ``[walk]`` limit keys, each a positive number (``min_foot_gap`` at least the
    placement check's :data:`~walkgen.planner.feasibility.FOOT_GAP`)."""
    # here, not at the top: an import cycle (planner -> planner.api -> planner.commands)
    from walkgen.planner.feasibility import FOOT_GAP

    out = {}
    for key in LIMIT_KEYS:
        if key not in values:
            continue
        value = values[key]
        if not finite_number(value) or value <= 0:
            raise ConfigError(f"{where}: {key!r} must be a positive number, got {value!r}")
        if key == "min_foot_gap" and value < FOOT_GAP:
            raise ConfigError(f"{where}: 'min_foot_gap' = {value:g} m is below the {FOOT_GAP:g} m the footstep "
                              f"check keeps between the soles")
        out[key] = float(value)
    return out


# ---------------------------------------------------------------------- stepping
@dataclass(frozen=True)
class Placement:
    """A footstep made from a command: ``foot`` to sole ``x``, ``y`` [m], ``yaw`` [rad] (unwrapped),
    touching down at command time ``t`` [s]."""

    foot: str
    x: float
    y: float
    yaw: float
    t: float


class Stepper:
    """Footsteps from a schedule, one step period at a time (the model is in the module's docstring).

    A subclass says how the path moves over a period (:meth:`advance`); the placement of the
    swing foot across the path, the choice of the leading foot and the closing step are here.
    ``lateral``: each foot's standing lateral offset [m] (``Robot.foot_lateral``); ``period``:
    single + double support [s]."""

    def __init__(self, lateral: Mapping, period: float):
        self.lateral = dict(lateral)
        self.period = period

    def advance(self, schedule: CommandSchedule, pose: pin.SE3, t0: float, t1: float) -> tuple[pin.SE3, float]:
        """The path's pose at ``t1`` from ``pose`` at ``t0``, and the yaw it turned [rad]."""
        raise NotImplementedError

    def leading_foot(self, schedule: CommandSchedule, default: str) -> str:
        """The foot that steps first: toward a sideways command, else toward a turn, else ``default``."""
        c = schedule.commands[0]
        for value in (c.vy, c.wz):
            if value:
                return "left" if value > 0 else "right"
        return default

    def next_footstep(self, schedule: CommandSchedule, stance: str, stance_pose: tuple, t: float) -> Placement:
        """The footstep of the swing foot (the other than ``stance``, whose sole is at
        ``stance_pose`` = (x, y, yaw)) over the period that starts at touchdown time ``t``."""
        swing = OTHER[stance]
        x, y, yaw = stance_pose
        path = _se2(x, y, yaw) * pin.SE3(np.eye(3), np.array([0.0, -self.lateral[stance], 0.0]))
        path, turned = self.advance(schedule, path, t, t + self.period)
        foot = path * pin.SE3(np.eye(3), np.array([0.0, self.lateral[swing], 0.0]))
        return Placement(swing, float(foot.translation[0]), float(foot.translation[1]), yaw + turned,
                         t + self.period)

    def footsteps(self, schedule: CommandSchedule, first_foot: str = "left") -> list[Placement]:
        """Every footstep of the schedule from standing (feet side by side at x = 0, yaw 0), then
        the trailing foot brought alongside."""
        stance = OTHER[self.leading_foot(schedule, first_foot)]
        return self.footsteps_from(schedule, stance, (0.0, self.lateral[stance], 0.0), 0.0)

    def footsteps_from(self, schedule: CommandSchedule, stance: str, stance_pose: tuple, t: float) -> list[Placement]:
        """The footsteps from the touchdown of the ``stance`` foot (its sole at ``stance_pose`` =
        (x, y, yaw)) at command time ``t`` [s] on: one per step period that starts before the
        schedule's ``duration``, the feet alternating, then the trailing foot brought alongside
        (only that when the schedule has ended by ``t``). A replanner that changes the schedule
        mid-walk regenerates the remaining footsteps by it (``walkgen.validation.commanded``)."""
        out = []
        remaining = max(math.ceil((schedule.duration - t) / self.period - 1e-9), 0)
        for i in range(remaining):
            step = self.next_footstep(schedule, stance, stance_pose, t + i * self.period)
            out.append(step)
            stance, stance_pose = step.foot, (step.x, step.y, step.yaw)
        swing = OTHER[stance]
        x, y, yaw = stance_pose  # the last foot placed: the other comes one stance width beside it
        side = _se2(x, y, yaw) * pin.SE3(np.eye(3), np.array([0.0, self.lateral[swing] - self.lateral[stance], 0.0]))
        out.append(Placement(swing, float(side.translation[0]), float(side.translation[1]), yaw,
                             (out[-1].t if out else t) + self.period))
        return out


class HolonomicStepper(Stepper):
    """The path moves by the commanded twist (vx, vy, wz), integrated exactly over each piece of
    constant command (the SE(3) exponential of the body twist, ``pin.exp6``): straight lines,
    arcs, side steps and turns in place."""

    def advance(self, schedule, pose, t0, t1):
        turned = 0.0
        for c, dt in schedule.pieces(t0, t1):
            pose = pose * pin.exp6(pin.Motion(np.array([c.vx, c.vy, 0.0, 0.0, 0.0, c.wz]) * dt))
            turned += c.wz * dt
        return pose, turned


def _se2(x: float, y: float, yaw: float) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), np.array([x, y, 0.0]))


def command_footsteps(schedule: CommandSchedule, walk, foot_lateral: Mapping) -> list:
    """The walk's :class:`~walkgen.planner.walk.Footstep` list from its schedule (the walk's
    timing, ``first_foot`` when the first command neither side-steps nor turns)."""
    stepper = HolonomicStepper(foot_lateral, walk.single_support + walk.double_support)
    return _footsteps(stepper.footsteps(schedule, walk.first_foot), walk)


def command_footsteps_from(schedule: CommandSchedule, walk, foot_lateral: Mapping, stance: str, stance_pose: tuple,
                           t: float) -> list:
    """The remaining :class:`~walkgen.planner.walk.Footstep` s of ``schedule`` from the touchdown of
    the ``stance`` foot at ``stance_pose`` (x, y, yaw) at command time ``t`` [s]
    (:meth:`Stepper.footsteps_from`), by the stepper and timing that plan a walk from commands."""
    stepper = HolonomicStepper(foot_lateral, walk.single_support + walk.double_support)
    return _footsteps(stepper.footsteps_from(schedule, stance, stance_pose, t), walk)


def _footsteps(placements: list, walk) -> list:
    # here, not at the top: an import cycle (planner -> planner.api -> planner.commands)
    from walkgen.planner.walk import Footstep

    return [Footstep(p.foot, p.x, p.y, 0.0, p.yaw, walk.single_support, walk.double_support) for p in placements]
