r"""Commands changed mid-walk: a velocity schedule the plan did not know, followed in the replay loop.

A teleoperator (a joystick, a navigation stack) sends velocity commands while the robot walks
(:class:`~walkgen.planner.commands.Command`: forward ``vx``, sideways ``vy`` [m/s], turning ``wz``
[rad/s], each from its time ``t`` on the walk's clock: from the end of ``stand_before``).
:class:`CommandedReplanning` is the replanning controller
(:class:`~walkgen.validation.replanning.ReplanningControl`) with such a schedule as a source of
footsteps:

* **When.** At the first planned touchdown at or after a command's time (the loop replans at
  every touchdown anyway), the remaining footsteps are regenerated; commands between touchdowns
  wait for the next one. What the robot knows then is the schedule sent so far
  (:meth:`~walkgen.planner.commands.CommandSchedule.known_at`: the last command held), not the
  commands still to come.
* **How.** From the stance footstep that just landed (the tracked plan's, where the planner puts
  the sole), by the stepper and timing that plan a walk from commands
  (:func:`~walkgen.planner.commands.command_footsteps_from`: one footstep per step period up to
  the schedule's ``duration``, then the trailing foot alongside), and replanned from the robot's
  state in the loop's receding horizon (:func:`~walkgen.planner.replan.replan_walk` with those
  footsteps). A replan that fails keeps the last plan; the commands then act at the next
  touchdown.
* **Checked before the replay** (:meth:`CommandSource.of`, every error a
  :class:`~walkgen.errors.WalkgenError`, exit 2): the schedule's form (as a walk file's
  ``[[command]]`` tables), the robot's command limits (:meth:`~walkgen.planner.commands.CommandSchedule.check`,
  the same message as planning), times inside the walk (every command must reach a touchdown
  that still has footsteps after it, and the commanded footsteps must land by the plan's last
  touchdown: the replay runs on the plan's clock), flat ground, and the footsteps the schedule
  makes on the unperturbed walk (:func:`~walkgen.planner.feasibility.check_walk` and the
  pendulum's timing check :func:`~walkgen.planner.feasibility.check_pendulum` from rest, naming
  the command that made a refused footstep). What depends on the state a replan starts from (its
  solve, its own timing check, the joint limits) is known only in the loop.

``duration`` may be left out: it is then the plan's walking time (its last touchdown less one
step period, the walk's length when the plan was made from commands).

**The record** (:class:`CommandChange`, ``validation.json``'s ``command_changes``): the
touchdown, the command time, the commands that arrived, the command in force, the stance
footstep, the footsteps before (the tracked plan's remaining ones, those beyond its horizon
included) and after (the regenerated ones), the replan's outcome and when it took effect.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from walkgen.errors import ConfigError, PlanFileError, UnreachableStepError
from walkgen.inputs import read_toml, refuse_unknown_keys
from walkgen.planner.api import initial_guess, make_dae, standing_guess
from walkgen.planner.commands import Command, CommandSchedule, command_footsteps_from, parse_commands
from walkgen.planner.feasibility import check_pendulum, check_walk
from walkgen.planner.replan import walk_of_meta
from walkgen.planner.walk import Footstep
from walkgen.validation.replanning import ReplanningControl, remaining_footsteps

#: the keys of a command file (``walkgen validate --commands FILE.toml``)
FILE_KEYS = ("command", "duration")
#: [s] a command this close before a touchdown acts at it
TIME_TOLERANCE = 1e-9


def commands_option(value) -> dict | None:
    """``ReplayOptions.commands`` in its canonical form, ``{"command": [...], "duration": D or None,
    "source": path or None}``, from a command file path, a mapping (``{"command": [...],
    "duration": ...}``, the walk file's form), a list of command tables, or a
    :class:`~walkgen.planner.commands.CommandSchedule`; the commands' keys, numbers and order
    checked (:class:`~walkgen.errors.ConfigError` naming the command and the key)."""
    if value is None:
        return None
    source = None
    if isinstance(value, CommandSchedule):
        value = value.to_dict()
    elif isinstance(value, (str, os.PathLike)):
        source = str(value)
        value = read_toml(value, "command file")
    if isinstance(value, Mapping) and "source" in value and set(value) <= {*FILE_KEYS, "source"}:
        source = value["source"]  # the canonical form, given again
        value = {k: v for k, v in value.items() if k != "source"}
    where = f"command file {source!r}" if source else "replay option 'commands'"
    if isinstance(value, (list, tuple)):
        value = {"command": list(value)}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: commands are a command file path, a table {{command = [...], duration = ...}}, "
                          f"a list of command tables or a CommandSchedule, got {type(value).__name__} {value!r}")
    refuse_unknown_keys(value, FILE_KEYS, where)
    if "command" not in value:
        raise ConfigError(f"{where}: no commands ([[command]] tables)")
    duration = value.get("duration")
    items = value["command"]
    if isinstance(items, Mapping):  # a file's [command]: one table, not an array of them
        raise ConfigError(f"{where}: 'command' is one table ([command]); the commands are an array of tables, "
                          f"one per command: write [[command]]")
    if duration is None:  # the plan's walking time, known later (CommandSource.of): check the commands now
        commands = parse_commands(items, where)
        # a duration just after the last command's time, only for CommandSchedule's checks of the
        # commands (first at 0, times increasing), which come before its duration's
        schedule = CommandSchedule(commands, math.nextafter(max(commands[-1].t, 0.0), math.inf))
    else:
        schedule = CommandSchedule.from_input(items, duration, where)
    return {"command": [c.to_dict() for c in schedule.commands],
            "duration": None if duration is None else schedule.duration, "source": source}


@dataclass
class CommandChange:
    """One change of the commands in the loop (module docstring), as ``validation.json`` lists it."""

    t_s: float  #: [s] the touchdown (plan clock) at which the footsteps were regenerated
    command_time_s: float  #: [s] the same on the commands' clock (from the end of stand_before)
    arrived: list  #: the commands (t, vx, vy, wz) that started since the last change acted
    command: dict  #: the command in force from then on
    stance: dict  #: the footstep the regenerated ones start from (step, foot, x, y, yaw)
    footsteps_before: list  #: the tracked plan's remaining footsteps (pose, touch_down_s)
    footsteps_after: list  #: the regenerated ones
    outcome: str = "pending"  #: the replan's: "replanned", "not_capturable" or "failed"
    effect_t_s: float | None = None  #: [s] when the replanned plan took effect
    message: str | None = None  #: why the last plan was kept
    replan: object = field(default=None, repr=False)  #: the loop's ReplanRecord (not written)

    def to_dict(self) -> dict:
        out = {k: v for k, v in asdict(self).items() if k != "replan"}
        if self.replan is not None:
            out.update(outcome=self.replan.outcome, effect_t_s=self.replan.effect_t_s, message=self.replan.message)
        return out


def footstep_dicts(steps, first_step: int, t_touchdown: float, double_support: float) -> list[dict]:
    """Footsteps (:class:`~walkgen.planner.walk.Footstep`) numbered from ``first_step``, after a
    touchdown at ``t_touchdown`` [s] followed by ``double_support`` [s] (the landed footstep's), each
    then with its own timing, as the record lists them."""
    out, t, ds = [], t_touchdown, double_support
    for i, fs in enumerate(steps):
        t += ds + fs.single_support
        ds = fs.double_support
        out.append({"step": first_step + i, "foot": fs.foot, "x": float(fs.x), "y": float(fs.y), "z": float(fs.z),
                    "yaw": float(fs.yaw), "touch_down_s": float(t)})
    return out


class CommandSource:
    """A command schedule checked against a plan (module docstring): what regenerates the footsteps."""

    def __init__(self, schedule: CommandSchedule, walk, robot, option: dict):
        self.schedule, self.walk, self.robot = schedule, walk, robot
        self.option = option
        self.stand_before = float(walk.stand_before)
        self.period = walk.single_support + walk.double_support
        self.acted = 0  #: commands (in order) whose footsteps have been regenerated
        self.predicted: list = []  #: the commanded footsteps of the unperturbed walk (:meth:`of`)
        #: [m] (2,) the base's horizontal offset from the path's start (the feet's midpoint) standing, in its frame
        self.base_offset = np.zeros(2)

    @classmethod
    def of(cls, option: dict, table, robot) -> CommandSource:
        """The schedule of ``option`` (:func:`commands_option`'s form) for the plan ``table`` (with
        its ``plan.json``) of ``robot``, every check of the module docstring made."""
        if not table.meta:
            raise PlanFileError(f"plan {table.path!r} has no plan.json beside it: commands in the loop need the walk "
                                f"it follows (its footsteps and timing)")
        walk = walk_of_meta(table.meta, str(table.path))
        steps = [fs for fs in table.meta.get("footsteps", ()) if fs.get("step", 0) >= 1]
        if not steps:
            raise ConfigError("commands in the loop: the plan has no footsteps to change")
        raised = [fs["step"] for fs in steps if abs(fs.get("z", 0.0)) > 1e-12]
        treads = [b for b in (table.meta.get("terrain") or {}).get("boxes") or () if b.get("name") != "floor"]
        if raised or treads:
            raise ConfigError(f"commands in the loop walk on flat ground; this plan walks on terrain (footsteps "
                              f"{raised or 'on treads'} off the floor): give its footsteps instead")
        period = walk.single_support + walk.double_support
        walking = steps[-1]["touch_down_s"] - walk.stand_before - period  # [s] the plan's walking time
        duration = option.get("duration")
        where = f"command file {option['source']!r}" if option.get("source") else "commands"
        if duration is None:
            duration = round(walking, 9)
            if not duration > option["command"][-1]["t"]:
                raise ConfigError(f"{where}: command {len(option['command'])} at t = {option['command'][-1]['t']:g} s "
                                  f"starts after the walk's {walking:g} s of walking (its last touchdown, "
                                  f"{steps[-1]['touch_down_s']:g} s on the plan's clock, less a step period)")
        schedule = CommandSchedule.from_input(option["command"], duration, where)
        schedule.check(walk, robot)
        out = cls(schedule, walk, robot, option)
        names = [n for n in ("base_x", "base_y") if n in table.columns]
        out.base_offset = np.array([float(table.columns[n][0]) for n in names] + [0.0] * (2 - len(names)))
        out.predicted = out._predict(table.meta, steps[-1]["touch_down_s"], where)
        return out

    # ------------------------------------------------------------------ the unperturbed walk
    def _predict(self, meta: dict, last_touchdown: float, where: str) -> list:
        """The footsteps the loop makes of the plan's when nothing pushes the robot: at each touchdown
        after a command, regenerated from that footstep. Refuses commands that arrive too late to
        act, a schedule that walks longer than the plan and footsteps the robot cannot make."""
        steps = [Footstep(fs["foot"], fs["x"], fs["y"], fs.get("z", 0.0), fs.get("yaw", 0.0), fs["single_support"],
                          fs["double_support"]) for fs in meta["footsteps"] if fs.get("step", 0) >= 1]
        touchdowns = [fs["touch_down_s"] for fs in meta["footsteps"] if fs.get("step", 0) >= 1]
        origin = {}  # footstep (1-based) -> the commands that made it
        acted, k = 0, 1
        commands = self.schedule.commands
        while k < len(steps):
            tau = touchdowns[k - 1] - self.stand_before
            arrived = [c for c in commands[acted:] if c.t <= tau + TIME_TOLERANCE]
            if arrived and tau >= self.schedule.duration - TIME_TOLERANCE:
                break  # the schedule drives no footstep after this touchdown
            if arrived:
                known = self.schedule.known_at(tau)
                fs = steps[k - 1]
                new = command_footsteps_from(known, self.walk, self.robot.foot_lateral, fs.foot, (fs.x, fs.y, fs.yaw),
                                             tau)
                steps = steps[:k] + new
                touchdowns = touchdowns[:k] + [d["touch_down_s"] for d in
                                               footstep_dicts(new, k + 1, touchdowns[k - 1], fs.double_support)]
                acted += len(arrived)
                for i in range(len(new)):
                    t0, t1 = tau + i * self.period, tau + (i + 1) * self.period
                    made = [f"{c.label(n)}" for n, c in enumerate(known.commands, start=1)
                            if any(c is p for p, _ in known.pieces(t0, t1))]
                    origin[k + 1 + i] = (f"footstep {k + 1 + i} is made by {' and '.join(made)}" if made else
                                         f"footstep {k + 1 + i} brings the feet side by side after the schedule's "
                                         f"end (t = {known.duration:g} s)")
            k += 1
        if acted < len(commands):
            c = commands[acted]
            last = max((t for t in touchdowns if t - self.stand_before < self.schedule.duration - TIME_TOLERANCE),
                       default=self.stand_before)
            raise ConfigError(f"{where}: {c.label(acted + 1)} comes after the last touchdown at which the commands "
                              f"still drive a footstep (t = {last - self.stand_before:g} s on the commands' clock, "
                              f"{last:g} s on the plan's; a change acts at the next touchdown): it could not act")
        end = touchdowns[-1]
        if end > last_touchdown + 1e-6:
            raise ConfigError(f"{where}: its footsteps land until t = {end:g} s, after the plan's last touchdown "
                              f"({last_touchdown:g} s; the replay runs on the plan's clock): shorten 'duration' "
                              f"by {end - last_touchdown:g} s or plan a longer walk")
        dicts = [{"step": i, "foot": fs.foot, "x": float(fs.x), "y": float(fs.y), "z": float(fs.z),
                  "yaw": float(fs.yaw), "touch_down_s": float(td)}
                 for i, (fs, td) in enumerate(zip(steps, touchdowns), start=1)]
        self._check(steps, origin)
        return dicts

    def _check(self, steps, origin) -> None:
        """The checks planning makes before solving, on the commanded walk: the footstep checks and
        the pendulum's timing check (the linear inverted pendulum from rest over the whole walk); a
        refused footstep named with the command that made it."""
        dae = make_dae(self.walk.copy_with(footsteps=tuple(steps)), self.robot)
        t = dae.gait.times()
        try:
            check_walk(dae, t)
            check_pendulum(dae, t, initial_guess(dae, t, standing_guess(dae)))
        except UnreachableStepError as exc:
            if not exc.step or exc.step not in origin:
                raise
            raise UnreachableStepError(f"commands in the loop: {exc}; {origin[exc.step]}", step=exc.step,
                                       excess=exc.excess) from None

    # ------------------------------------------------------------------ in the loop
    def change_at(self, t: float, meta: dict) -> tuple | None:
        """(the :class:`CommandChange`, its footsteps, how many commands arrived) at the touchdown at
        ``t`` [s] (plan clock) of the tracked plan (its ``plan.json`` record ``meta``), or None when no
        command arrived since the last change acted, or no footstep remains after this one."""
        tau = t - self.stand_before
        commands = self.schedule.commands
        arrived = [c for c in commands[self.acted:] if c.t <= tau + TIME_TOLERANCE]
        if not arrived:
            return None
        landed = [fs for fs in meta.get("footsteps", ()) if fs.get("step", 0) >= 1
                  and fs["touch_down_s"] <= t + TIME_TOLERANCE]
        if not landed:
            return None
        stance = landed[-1]
        before = _planned_remaining(meta, t)
        if not before:
            return None
        known = self.schedule.known_at(tau)
        steps = command_footsteps_from(known, self.walk, self.robot.foot_lateral, stance["foot"],
                                       (stance["x"], stance["y"], stance["yaw"]), tau)
        if _same_footsteps(steps, before):  # the commands ask for the footsteps planned: nothing changes
            self.acted += len(arrived)
            return None
        return CommandChange(t_s=float(t), command_time_s=float(tau), arrived=[c.to_dict() for c in arrived],
                             command=known.commands[-1].to_dict(),
                             stance={k: stance[k] for k in ("step", "foot", "x", "y", "yaw")},
                             footsteps_before=before,
                             footsteps_after=footstep_dicts(steps, stance["step"] + 1, t, stance["double_support"]),
                             replan=None), self._as_given(steps), len(arrived)

    def _as_given(self, steps: list) -> list:
        """The regenerated footsteps as the replan takes them: a planar robot's without the y and yaw
        it has none of (a [[footstep]] table of a planar robot refuses them; its stepper makes y = 0)."""
        if not self.robot.planar:
            return steps
        return [replace(fs, y=None, yaw=0.0) for fs in steps]

    def stepped_schedule(self, changes: list) -> CommandSchedule:
        """The schedule the loop walked: the plan's own (its ``[[command]]`` tables; for a plan of
        footsteps the teleoperator's first command) up to the first change, then each change's
        command from the touchdown at which its footsteps were regenerated (``changes``:
        :meth:`CommandedReplanning.command_changes`, those replanned)."""
        acted = [c for c in changes if c.get("outcome") == "replanned"]
        own = self.walk.commands.commands if self.walk.commands is not None else self.schedule.commands[:1]
        first = acted[0]["command_time_s"] if acted else float("inf")
        out = [c for c in own if c.t < first - TIME_TOLERANCE]
        for ch in acted:
            c = ch["command"]
            out.append(Command(ch["command_time_s"] if out else 0.0, c["vx"], c["vy"], c["wz"]))
        return CommandSchedule(tuple(out), self.schedule.duration)

    def path_metrics(self, sim, coordinate_names, changes: list) -> dict:
        """The walked path (MuJoCo's base less its standing offset, :func:`path_point`, from the
        start of walking to the end of the replay) against the commands as sent (``command_``)
        and as the loop stepped them (``stepped_``: :meth:`stepped_schedule`; the difference is
        each command's wait for the next touchdown), by :func:`base_path_errors`: as
        ``validation.json``'s metrics ``command_path_rms_m``, ``command_path_max_m``,
        ``command_end_position_m``, ``command_end_heading_rad`` and the same ``stepped_``."""
        names = list(coordinate_names)
        if "base_qx" not in names:  # a planar robot walks along x
            xy = np.column_stack([sim.q[:, names.index("base_x")], np.zeros(len(sim.t))])
            yaw = np.zeros(len(sim.t))
        else:
            xy = sim.q[:, [names.index("base_x"), names.index("base_y")]]
            yaw = base_yaw(sim.q[:, [names.index(f"base_q{c}") for c in "xyzw"]])
        n = len(sim.t) if sim.fall is None else int(np.searchsorted(sim.t, sim.fall.time))
        walking = (sim.t >= self.stand_before) & (np.arange(len(sim.t)) < n)
        if not np.any(walking):
            return {}
        point = path_point(xy, yaw, self.base_offset)[walking]
        out = {}
        for prefix, schedule in (("command", self.schedule), ("stepped", self.stepped_schedule(changes))):
            out.update({f"{prefix}_{k}": v for k, v in base_path_errors(schedule, point, yaw[walking]).items()})
        return out


def path_point(base_xy: np.ndarray, yaw: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """(T, 2) [m] the walked path's point: the base's position (T, 2) less its standing ``offset``
    (2,) from the feet's midpoint, turned with the base's heading ``yaw`` (T,) [rad] (the G1's
    pelvis stands 51 mm behind its ankles' midpoint)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return base_xy - np.column_stack([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]])


def base_yaw(quaternions: np.ndarray) -> np.ndarray:
    """(T,) [rad] the unwrapped heading (Z-Y-X yaw) of base quaternions (T, 4) (x, y, z, w)."""
    # lazy: scipy is loaded only by the code that needs it
    from scipy.spatial.transform import Rotation

    return np.unwrap(Rotation.from_quat(quaternions).as_euler("ZYX")[:, 0])


def _planned_remaining(meta: dict, t: float) -> list:
    """The tracked plan's footsteps still to land after ``t``: its own (without the step that only
    closes a receding horizon) and those beyond its horizon (``meta["replan"]``)."""
    own = remaining_footsteps(meta, t)
    record = meta.get("replan") or {}
    pending = record.get("footsteps_after_horizon") or []
    if record.get("closing_step") and pending and own:
        own = own[:-1]
    step = own[-1]["step"] if own else max((fs.get("step", 0) for fs in meta.get("footsteps", ())), default=0)
    return own + [{"step": step + i, "foot": fs["foot"], "x": fs["x"], "y": fs["y"], "z": fs.get("z", 0.0),
                   "yaw": fs.get("yaw", 0.0), "touch_down_s": None} for i, fs in enumerate(pending, start=1)]


def _same_footsteps(steps, planned: list) -> bool:
    return len(steps) == len(planned) and all(
        fs.foot == p["foot"] and max(abs(fs.x - p["x"]), abs(fs.y - p["y"]), abs(fs.yaw - p["yaw"])) < 1e-9
        for fs, p in zip(steps, planned))


class CommandedReplanning(ReplanningControl):
    """:class:`~walkgen.validation.replanning.ReplanningControl` whose touchdown replans take their
    footsteps from a :class:`CommandSource` after each command (module docstring)."""

    def __init__(self, table, nominal_model, commands: CommandSource, **kwargs):
        super().__init__(table, nominal_model, **kwargs)
        self.source = commands
        self.changes: list[CommandChange] = []
        self._due = None  # (change, footsteps, commands arrived) for the replan under way

    def _replan(self, k: int, t: float, reason: str, dc, dcdot, dxi) -> None:
        self._due = self.source.change_at(t, self._meta(self.current)) if reason == "touchdown" else None
        super()._replan(k, t, reason, dc, dcdot, dxi)
        if self._due is None:
            return
        change, _, arrived = self._due
        self._due = None
        change.replan = self.records[-1]
        self.changes.append(change)
        if change.replan.outcome == "replanned":
            self.source.acted += arrived

    def _footsteps_for(self, t: float, reason: str):
        return None if self._due is None else self._due[1]

    def command_changes(self) -> list[dict]:
        return [c.to_dict() for c in self.changes]


def base_path_errors(schedule: CommandSchedule, base_xy: np.ndarray, base_yaw: np.ndarray,
                     step: float = 0.01) -> dict:
    """How far a walked base path is from a commanded one: the distance [m] of each base position
    (N, 2) to the nearest point of the commanded path (sampled every ``step`` seconds: its RMS and
    largest, which ignore timing), and the end's position [m] and heading [rad] errors against the path's end."""
    samples = schedule.path(np.arange(0.0, schedule.duration + step, step))
    # lazy: scipy is loaded only by the code that needs it
    from scipy.spatial import cKDTree

    d = cKDTree(samples[:, :2]).query(base_xy)[0]
    last = samples[-1]
    return {"path_rms_m": float(np.sqrt(np.mean(d**2))), "path_max_m": float(np.max(d)),
            "end_position_m": float(np.linalg.norm(base_xy[-1] - last[:2])),
            "end_heading_rad": float(np.angle(np.exp(1j * (base_yaw[-1] - last[2]))))}
