"""Walk description: the few numbers that define a walk, read from TOML and checked.

A walk is a list of footsteps (:class:`Footstep`, TOML ``[[footstep]]`` tables): each moves one
foot to a sole pose (x, y, yaw) on a tread of height z, with its own swing and double-support
durations. Without footsteps, the straight-walk keys (``steps``, ``step_length``,
``first_foot``) generate the list (:meth:`WalkDescription.footstep_list`).

Defaults are the paper's walk (Section 5): step length 0.36 m, base height 0.843 m, zero base
and foot pitch; and the project's choices where the paper is silent: 4 steps, 0.6 s single
support, 0.2 s double support, 0.05 m foot lift, 1.0 s standing before and after.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from pathlib import Path

from walkgen.errors import ConfigError
from walkgen.inputs import check_table, finite_number, read_toml, refuse_unknown_keys, unknown_keys
from walkgen.models.registry import is_robot_file, load_robot
from walkgen.planner.commands import CommandSchedule, command_footsteps, pop_schedule

FOOTSTEP_KEYS = ("foot", "x", "y", "z", "yaw", "single_support", "double_support")
#: The keys that generate a straight walk's footsteps (meaningless beside explicit footsteps).
STRAIGHT_WALK_KEYS = ("steps", "step_length", "first_foot")
SPATIAL_FOOTSTEP_KEYS = ("y", "yaw")
#: [m] the least swing apex over the floor (``foot_lift``): Talos's two steps with 0.01 m walk (a swing
#: touching 40 ms early), with 0 they fall, the swinging sole dragged along the floor
MIN_FOOT_LIFT = 0.01
#: [m] the farthest a footstep's x, y or z may be from the walk's start (hours of walking): a value past
#: it is a typo or an overflow, and its numbers would overflow the gait's arithmetic
FOOTSTEP_RANGE = 1e4


def whole_periods(duration: float, period: float) -> bool:
    """Whether ``duration`` [s] is a whole number of ``period`` s (to 1e-6 of a period); a ratio
    too large to be a number (a period of 1e-311 s, an int duration beyond the floats) is not."""
    try:
        n = duration / period
    except OverflowError:
        return False
    return math.isfinite(n) and abs(n - round(n)) <= 1e-6


@dataclass(frozen=True)
class Footstep:
    """One foot moved to a new sole pose. Units: metres, radians, seconds.

    ``x``, ``y`` are the world position of the sole point (the sole frame under the ankle), ``z``
    the height of the tread the foot lands on, ``yaw`` the sole's heading about +z.
    ``single_support`` is this swing's duration, ``double_support`` the double support that
    follows it. As in a ``[[footstep]]`` table, what is left out takes the walk's own value: ``y``
    None is the foot's standing lateral offset (planar robots have none), ``yaw`` 0, the timings
    None the walk's. A footstep made by the planner has every value.
    """

    foot: str
    x: float
    y: float | None = None
    z: float = 0.0
    yaw: float = 0.0
    single_support: float | None = None
    double_support: float | None = None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def given(self) -> dict:
        """The keys of a ``[[footstep]]`` table that say the same: a None left out, and a yaw of 0 (a
        table's default, and a planar robot's only heading); a yaw that is no number is kept, for
        :func:`parse_footsteps` to refuse (``v == 0.0`` of an array has no truth value: ValueError)."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # (asdict deep-copies)
        return {k: v for k, v in values.items()
                if v is not None and not (k == "yaw" and isinstance(v, numbers.Real) and v == 0.0)}


def parse_footsteps(items, planar: bool, robot: str, source: str) -> tuple:
    """Footsteps from the TOML ``[[footstep]]`` tables; errors name the footstep (1-based) and key."""
    if not isinstance(items, list):
        raise ConfigError(f"{source}: 'footstep' must be a list of tables ([[footstep]]), got {items!r}")
    out = []
    for n, item in enumerate(items, start=1):
        where = f"{source}: footstep {n}"
        check_table(item, FOOTSTEP_KEYS, where, dict)
        for key in ("foot", "x"):
            if key not in item:
                raise ConfigError(f"{where}: missing key {key!r} (every footstep needs 'foot' and 'x')")
        if planar:
            given = [k for k in SPATIAL_FOOTSTEP_KEYS if k in item]
            if given:
                raise ConfigError(f"{where}: key {given[0]!r} is for 3D robots; robot {robot!r} is planar "
                                  f"(its footsteps take foot, x, z, single_support, double_support)")
        if not isinstance(item["foot"], str) or item["foot"] not in ("left", "right"):  # (an array: no truth value)
            raise ConfigError(f"{where}: 'foot' must be 'left' or 'right', got {item['foot']!r}")
        values = {"foot": item["foot"]}
        for key in FOOTSTEP_KEYS[1:]:
            if key not in item:
                continue
            value = item[key]
            if not finite_number(value, (numbers.Real,)):  # numpy's integers too: each is stored as a float
                raise ConfigError(f"{where}: key {key!r} must be a finite number, got {value!r}")
            if key in ("x", "y", "z") and abs(float(value)) > FOOTSTEP_RANGE:
                raise ConfigError(f"{where}: {key} = {float(value):g} m is more than {FOOTSTEP_RANGE:g} m from where "
                                  f"the walk starts: not a place a footstep can be")
            values[key] = float(value)
        if values.get("z", 0.0) < 0:
            raise ConfigError(f"{where}: 'z' = {values['z']} m is below the floor; treads are at z >= 0")
        for key in ("single_support", "double_support"):
            if key in values and not values[key] > 0:
                raise ConfigError(f"{where}: {key!r} must be positive [s], got {values[key]!r}")
        if out and {k: v for k, v in values.items() if k in ("foot", "x", "y", "z", "yaw")} == \
                {k: v for k, v in out[-1].items() if k in ("foot", "x", "y", "z", "yaw")}:
            raise ConfigError(f"{where} repeats footstep {n - 1}: the same foot to the same place, a swing that "
                              f"goes nowhere (a table given twice?); remove one of them")
        out.append(values)
    return tuple(out)


@dataclass(frozen=True)
class WalkDescription:
    """A walk: its footsteps (or the straight-walk keys that make them) and timing. Units: m, s, rad."""

    steps: int = 4  #: number of swing phases; the last brings the rear foot alongside
    step_length: float = 0.36  #: [m] distance between consecutive footprints
    base_height: float = 0.843  #: [m] the paper's y1
    base_pitch: float = 0.0  #: [rad] the paper's theta1
    foot_pitch: float = 0.0  #: [rad] the paper's theta4 = theta7
    single_support: float = 0.6  #: [s]
    double_support: float = 0.2  #: [s]
    foot_lift: float = 0.05  #: [m] swing-foot apex height
    stand_before: float = 1.0  #: [s]
    stand_after: float = 1.0  #: [s]
    first_foot: str = "left"  #: the foot that swings first
    sample_period: float = 0.005  #: [s] node spacing of the solver and of plan.csv
    robot: str = "paper_biped"
    #: explicit footsteps (TOML ``[[footstep]]``), each a dict of :data:`FOOTSTEP_KEYS`; when
    #: given, ``steps``, ``step_length`` and ``first_foot`` are not used
    footsteps: tuple = ()
    #: a velocity command schedule (TOML ``[[command]]`` tables and ``duration``,
    #: :mod:`walkgen.planner.commands`) that generates the footsteps; ``steps`` and ``step_length`` unused
    commands: CommandSchedule | None = None

    _POSITIVE = ("single_support", "double_support", "stand_before", "stand_after", "sample_period")
    _NONNEGATIVE = ("step_length", "foot_lift")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type in ("float",) and not (isinstance(value, (int, float)) and not isinstance(value, bool)):
                raise ConfigError(f"walk key {f.name!r} must be a number, got {value!r}")
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"walk key {f.name!r} must be finite, got {value!r}")
        if not isinstance(self.steps, int) or isinstance(self.steps, bool) or self.steps < 2:
            raise ConfigError(f"walk key 'steps' must be an integer >= 2 (the last step brings the rear "
                              f"foot alongside), got {self.steps!r}")
        for key in self._POSITIVE:
            if not getattr(self, key) > 0:
                raise ConfigError(f"walk key {key!r} must be positive [s], got {getattr(self, key)!r}")
        for key in self._NONNEGATIVE:
            if getattr(self, key) < 0:
                raise ConfigError(f"walk key {key!r} must not be negative [m], got {getattr(self, key)!r}")
        if self.foot_lift < MIN_FOOT_LIFT:
            raise ConfigError(f"walk key 'foot_lift' = {self.foot_lift:g} m: a swing foot must rise at least "
                              f"{MIN_FOOT_LIFT:g} m above the floor it leaves (a sole skimming it scuffs it: the "
                              f"tracking error of a swing foot is a few millimetres, and a plan with none falls)")
        if not self.base_height > 0:
            raise ConfigError(f"walk key 'base_height' must be positive [m], got {self.base_height!r}")
        if self.first_foot not in ("left", "right"):
            raise ConfigError(f"walk key 'first_foot' must be 'left' or 'right', got {self.first_foot!r}")
        if not isinstance(self.robot, str):
            raise ConfigError(f"walk key 'robot' must be a string, got {self.robot!r}")
        for key in ("single_support", "double_support", "stand_before", "stand_after"):
            if not whole_periods(getattr(self, key), self.sample_period):
                raise ConfigError(f"walk key {key!r} = {getattr(self, key)} s is not a whole number of "
                                  f"sample periods ({self.sample_period} s)")
        if not isinstance(self.footsteps, (tuple, list)):
            raise ConfigError(f"walk key 'footsteps' must be a list of footsteps (dicts of "
                              f"{', '.join(FOOTSTEP_KEYS)}), got {self.footsteps!r}")
        if self.footsteps:  # the same checks as a [[footstep]] table's, for a description built directly

            planar = load_robot(self.robot).planar
            items = [fs.given() if isinstance(fs, Footstep) else fs for fs in self.footsteps]
            object.__setattr__(self, "footsteps", parse_footsteps(items, planar, self.robot, "walk description"))
            generator = [k for k in STRAIGHT_WALK_KEYS if k in self.given]
            if generator:
                raise ConfigError(f"walk description: {', '.join(repr(k) for k in generator)} generate a straight "
                                  f"walk; a walk with footsteps has no use for them: remove them")
        for i, fs in enumerate(self.footsteps, start=1):
            for key in ("single_support", "double_support"):
                value = fs.get(key) if isinstance(fs, dict) else None
                if value is None:
                    continue
                if not whole_periods(value, self.sample_period):
                    raise ConfigError(f"footstep {i}: {key!r} = {value} s is not a whole number of sample "
                                      f"periods ({self.sample_period} s)")
        if self.commands is not None:
            if not isinstance(self.commands, CommandSchedule):
                raise ConfigError(f"walk key 'commands' must be a CommandSchedule, got {self.commands!r}")
            if self.footsteps:
                raise ConfigError("a walk has either footsteps or commands, not both")

            self.commands.check(self, load_robot(self.robot))

    # ------------------------------------------------------------------ footsteps
    def footstep_list(self, foot_lateral: dict | None = None) -> list[Footstep]:
        """The walk's footsteps, in order: the explicit ones, or the straight walk's.

        The feet start side by side at x = 0, each at its standing lateral offset
        ``foot_lateral[side]`` [m] (0 for a planar robot), soles at z = 0, yaw 0. The straight
        walk: step 1 puts the first foot one ``step_length`` ahead, steps 2..N-1 move the rear
        foot a stride (two step lengths), step N brings the rear foot alongside. A footstep's
        missing ``y`` is its foot's standing lateral offset; missing timings are the walk's.
        """
        lateral = foot_lateral or {"left": 0.0, "right": 0.0}
        ss, ds = self.single_support, self.double_support
        if self.commands is not None:
            return command_footsteps(self.commands, self, lateral)
        if self.footsteps:
            return [Footstep(fs["foot"], fs["x"], fs.get("y", lateral[fs["foot"]]), fs.get("z", 0.0),
                             fs.get("yaw", 0.0), fs.get("single_support", ss), fs.get("double_support", ds))
                    for fs in self.footsteps]
        other = {"left": "right", "right": "left"}
        out = []
        for k in range(1, self.steps + 1):
            side = self.first_foot if k % 2 == 1 else other[self.first_foot]
            x = self.step_length if k == 1 else (k * self.step_length if k < self.steps else (k - 1) * self.step_length)
            out.append(Footstep(side, x, lateral[side], 0.0, 0.0, ss, ds))
        return out

    @property
    def n_steps(self) -> int:
        """Number of footsteps (swing phases)."""
        if self.commands is not None:
            return self.commands.periods(self.single_support + self.double_support) + 1
        return len(self.footsteps) if self.footsteps else self.steps

    @classmethod
    def keys(cls) -> list[str]:
        """The valid top-level keys of a walk description (``footstep``: the ``[[footstep]]`` tables)."""
        names = {"footsteps": "footstep", "commands": "command"}
        return [names.get(f.name, f.name) for f in dataclasses.fields(cls)] + ["duration"]

    @classmethod
    def for_robot(cls, robot: str = "paper_biped", **overrides) -> WalkDescription:
        """The registered robot's default walk (the paper's for its biped), with ``overrides``."""
        return cls.from_mapping({"robot": robot, **overrides})

    @classmethod
    def from_mapping(cls, data: dict, source: str = "walk description") -> WalkDescription:
        """Keys not given take the robot's defaults (``Robot.walk_defaults``), then the class's. A
        plan.json's ``walk`` record (:meth:`record`: it lists the keys ``given``) is read as the walk
        it records."""
        data = dict(data)
        if isinstance(data.get("given"), list):  # plan.json's walk record: the walk it recorded
            given = data["given"]
            missing = [k for k in given if not isinstance(k, str) or k not in data]
            if missing:
                raise ConfigError(f"{source}: a walk record (plan.json's 'walk') whose 'given' keys {missing} it "
                                  f"does not hold")
            return cls.from_record(data, source)
        if "walk" in data and isinstance(data["walk"], dict):  # optional [walk] table: the top level wins
            data = {**data.pop("walk"), **data}
        if "footstep" in data:
            generator = [k for k in STRAIGHT_WALK_KEYS if k in data]
            if generator:
                one = len(generator) == 1
                raise ConfigError(f"{source}: {', '.join(repr(k) for k in generator)} generate{'s' if one else ''} "
                                  f"a straight walk; a walk with [[footstep]] tables has no use for "
                                  f"{'it' if one else 'them'}: remove {'it' if one else 'them'}")
        schedule = pop_schedule(data, source)
        robot = data.get("robot", cls.robot)
        planar = True
        if isinstance(robot, str):
            loaded = load_robot(robot)
            planar = loaded.planar
        footsteps = ()
        if "footstep" in data:
            footsteps = parse_footsteps(data.pop("footstep"), planar, robot, source)
            if not footsteps:
                raise ConfigError(f"{source}: 'footstep' lists no footsteps")
        if "footsteps" in data:
            raise ConfigError(f"{source}: key 'footsteps': a walk's footsteps are its 'footstep' list "
                              f"([[footstep]] tables)")
        unknown = unknown_keys(data, cls.keys())
        if unknown:
            raise ConfigError(f"{source}: {unknown}; valid keys: {', '.join(cls.keys())}")
        types = {f.name: f.type for f in dataclasses.fields(cls)}
        clean = {}
        for key, value in data.items():
            if types[key] == "float" and isinstance(value, int) and not isinstance(value, bool):
                if not finite_number(value):  # an int past the floats
                    raise ConfigError(f"{source}: key {key!r} must be a finite number, got {value!r}")
                value = float(value)
            if types[key] == "float" and not isinstance(value, float):
                raise ConfigError(f"{source}: key {key!r} must be a number, got {value!r}")
            if types[key] == "int" and (not isinstance(value, int) or isinstance(value, bool)):
                raise ConfigError(f"{source}: key {key!r} must be an integer, got {value!r}")
            if types[key] == "str" and not isinstance(value, str):
                raise ConfigError(f"{source}: key {key!r} must be a string, got {value!r}")
            clean[key] = value
        given = {**({"footsteps": footsteps} if footsteps else {}),
                 **({"commands": schedule} if schedule is not None else {})}
        return cls(**clean, **given)

    @classmethod
    def from_record(cls, record: dict, source: str = "plan.json") -> WalkDescription:
        """The walk that :meth:`record` recorded (plan.json's ``walk``): every value as it was, the
        keys given then marked as given again, whatever the robot's defaults are now."""
        data = dict(record)
        given = data.pop("given", None)
        footsteps = tuple(dict(fs) for fs in data.pop("footsteps", ()) or ())
        commands = data.pop("commands", None)
        if footsteps:  # the straight walk's keys are recorded, but a walk with footsteps takes none
            for key in STRAIGHT_WALK_KEYS:
                data.pop(key, None)
        if commands is not None:
            commands = CommandSchedule.from_input(commands.get("command"), commands.get("duration"), source)
        walk = cls(**data, **({"footsteps": footsteps} if footsteps else {}),
                   **({"commands": commands} if commands is not None else {}))
        if given is not None:
            object.__setattr__(walk, "_given", frozenset(given) & {f.name for f in dataclasses.fields(cls)})
        return walk

    @classmethod
    def from_toml(cls, path: str | Path, **overrides) -> WalkDescription:
        """Read a TOML walk description; ``overrides`` (not None) win over the file."""
        data = cls.read_toml(path)
        overrides = {k: v for k, v in overrides.items() if v is not None}
        if "commands" in overrides:  # the given commands replace the file's [[command]] tables
            data.pop("command", None)
        data.update(overrides)
        return cls.from_mapping(data, source=str(path))

    @staticmethod
    def read_toml(path: str | Path) -> dict:
        """The file's keys, its optional ``[walk]`` table merged into the top level (a key given in
        both places is refused: one of the two would be ignored), so that keys merged in after
        (command-line flags, API overrides) win over either; a relative robot file path
        (``robot = "x.toml"``) is made relative to the walk file's folder, as a sweep file's plans are."""
        data = read_toml(path, "walk description")
        nested = data.get("walk")
        if isinstance(nested, dict):
            both = sorted(set(nested) & set(data))
            if both:
                raise ConfigError(f"walk description {str(path)!r}: {', '.join(map(repr, both))} given both at the "
                                  f"top level and in [walk]; give {'it' if len(both) == 1 else 'each'} once")
            data = {**data.pop("walk"), **data}
        robot = data.get("robot")
        if isinstance(robot, str) and is_robot_file(robot) and not Path(robot).expanduser().is_absolute():
            data["robot"] = str(Path(path).parent / robot)
        return data

    @property
    def given(self) -> frozenset:
        """The fields given explicitly (the others are the robot's walk defaults, then the class's)."""
        return self.__dict__.get("_given", frozenset(f.name for f in dataclasses.fields(self)))

    def replace(self, **changes) -> WalkDescription:
        """A copy with ``changes`` (None values ignored) given: the fields not given take the
        (new) robot's defaults."""
        kept = {k: getattr(self, k) for k in self.given}
        return type(self)(**{**kept, **{k: v for k, v in changes.items() if v is not None}})

    def copy_with(self, **changes) -> WalkDescription:
        """A copy with ``changes``, every other value kept as it is (not re-derived from defaults),
        and the keys given kept as given. New ``footsteps`` (dicts or :class:`Footstep`) replace the
        straight walk's keys and any commands; a planar robot's footsteps drop their y and yaw."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        values.update(changes)
        given = set(self.given) | set(changes)
        if "footsteps" in changes:
            planar = load_robot(values["robot"]).planar
            steps = [fs.given() if isinstance(fs, Footstep) else dict(fs) for fs in changes["footsteps"]]
            values["footsteps"] = tuple({k: v for k, v in fs.items() if not (planar and k in SPATIAL_FOOTSTEP_KEYS)}
                                        for fs in steps)
            values["commands"] = None
            given.discard("commands")
        if values["footsteps"]:
            for key in STRAIGHT_WALK_KEYS:
                values.pop(key)
                given.discard(key)
        walk = type(self)(**values)
        object.__setattr__(walk, "_given", frozenset(given))
        return walk

    def to_dict(self) -> dict:
        """The keys given explicitly, as a walk file writes them (``footstep``: the footsteps):
        ``from_mapping(d.to_dict())`` is ``d`` again, and the keys not given still take the
        defaults of whatever robot is merged in."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
               if f.name in self.given and f.name not in ("footsteps", "commands")}
        if "footsteps" in self.given:
            out["footstep"] = [dict(fs) for fs in self.footsteps]
        if "commands" in self.given and self.commands is not None:
            out.update(self.commands.to_dict())  # [[command]] tables and duration
        return out

    def record(self) -> dict:
        """Every field's value (plan.json's ``walk``), ``footsteps`` as a list, and ``given``: the
        keys given explicitly (the others were defaults)."""
        out = dataclasses.asdict(self)
        out["footsteps"] = [dict(fs) for fs in self.footsteps]
        out["commands"] = None if self.commands is None else self.commands.to_dict()
        if self.commands is not None:  # the commands make the steps: the straight walk's keys mean nothing
            del out["steps"], out["step_length"]
        out["given"] = sorted(self.given)
        return out


def _with_robot_defaults(init):
    """``WalkDescription.__init__`` taking the keys not given from the robot's walk defaults
    (``Robot.walk_defaults``, the robot file's ``[walk]`` table): the one place they apply, so
    ``WalkDescription(robot="talos")`` is Talos's walk."""
    names = [f.name for f in dataclasses.fields(WalkDescription)]

    def __init__(self, *args, **kwargs):
        if len(args) > len(names):
            raise ConfigError(f"WalkDescription takes at most {len(names)} positional values, got {len(args)}")
        kwargs.update(zip(names, args))
        refuse_unknown_keys(kwargs, names, "walk description")
        object.__setattr__(self, "_given", frozenset(kwargs))  # before __post_init__, which reads it
        robot = kwargs.get("robot", WalkDescription.robot)
        if isinstance(robot, str):
            loaded = load_robot(robot)
            if loaded.walk_defaults:  # the robot file's [walk] values, checked alone: errors name the file
                try:
                    init(object.__new__(WalkDescription), **{**loaded.walk_defaults, "robot": robot})
                except ConfigError as exc:
                    raise ConfigError(f"robot file {loaded.file!r}: [walk]: {exc}") from None
            kwargs = {**loaded.walk_defaults, **kwargs}
        init(self, **kwargs)

    __init__.__doc__ = init.__doc__
    return __init__


WalkDescription.__init__ = _with_robot_defaults(WalkDescription.__init__)
