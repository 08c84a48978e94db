"""Walk description: the few numbers that define a walk, read from TOML and checked.

Defaults are the paper's walk (Section 5): step length 0.36 m, base height 0.843 m, zero base
and foot pitch; and the project's choices where the paper is silent: 4 steps, 0.6 s single
support, 0.2 s double support, 0.05 m foot lift, 1.0 s standing before and after.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass
from pathlib import Path

from walkgen.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]


@dataclass(frozen=True)
class WalkDescription:
    """A straight walk on flat ground. Units: metres, seconds, radians."""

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
        if not self.base_height > 0:
            raise ConfigError(f"walk key 'base_height' must be positive [m], got {self.base_height!r}")
        if self.first_foot not in ("left", "right"):
            raise ConfigError(f"walk key 'first_foot' must be 'left' or 'right', got {self.first_foot!r}")
        if not isinstance(self.robot, str):
            raise ConfigError(f"walk key 'robot' must be a string, got {self.robot!r}")
        for key in ("single_support", "double_support", "stand_before", "stand_after"):
            n = getattr(self, key) / self.sample_period
            if abs(n - round(n)) > 1e-6:
                raise ConfigError(f"walk key {key!r} = {getattr(self, key)} s is not a whole number of "
                                  f"sample periods ({self.sample_period} s)")

    @classmethod
    def keys(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def for_robot(cls, robot: str = "paper_biped", **overrides) -> "WalkDescription":
        """The registered robot's default walk (the paper's for its biped), with ``overrides``."""
        return cls.from_mapping({"robot": robot, **overrides})

    @classmethod
    def from_mapping(cls, data: dict, source: str = "walk description") -> "WalkDescription":
        """Keys not given take the robot's defaults (``Robot.walk_defaults``), then the class's."""
        data = dict(data)
        if "walk" in data and isinstance(data["walk"], dict):  # optional [walk] table
            nested = data.pop("walk")
            data.update(nested)
        unknown = sorted(set(data) - set(cls.keys()))
        if unknown:
            raise ConfigError(f"{source}: unknown key{'s' if len(unknown) > 1 else ''} "
                              f"{', '.join(repr(k) for k in unknown)}; valid keys: {', '.join(cls.keys())}")
        types = {f.name: f.type for f in dataclasses.fields(cls)}
        clean = {}
        for key, value in data.items():
            if types[key] == "float" and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if types[key] == "float" and not isinstance(value, float):
                raise ConfigError(f"{source}: key {key!r} must be a number, got {value!r}")
            if types[key] == "int" and (not isinstance(value, int) or isinstance(value, bool)):
                raise ConfigError(f"{source}: key {key!r} must be an integer, got {value!r}")
            if types[key] == "str" and not isinstance(value, str):
                raise ConfigError(f"{source}: key {key!r} must be a string, got {value!r}")
            clean[key] = value
        return cls(**clean)

    @classmethod
    def from_toml(cls, path: str | Path, **overrides) -> "WalkDescription":
        """Read a TOML walk description; ``overrides`` (not None) win over the file."""
        data = cls.read_toml(path)
        data.update({k: v for k, v in overrides.items() if v is not None})
        return cls.from_mapping(data, source=str(path))

    @staticmethod
    def read_toml(path: str | Path) -> dict:
        path = Path(path)
        try:
            return tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"walk description {str(path)!r} does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"cannot read walk description {str(path)!r}: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"walk description {str(path)!r} is not valid TOML: {exc}") from None

    def replace(self, **changes) -> "WalkDescription":
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _with_robot_defaults(init):
    """``WalkDescription.__init__`` taking the keys not given from the robot's walk defaults
    (``Robot.walk_defaults``, the robot file's ``[walk]`` table): the one place they apply, so
    ``WalkDescription(robot="talos")`` is Talos's walk."""
    names = [f.name for f in dataclasses.fields(WalkDescription)]

    def __init__(self, *args, **kwargs):
        kwargs.update(zip(names, args))
        robot = kwargs.get("robot", WalkDescription.robot)
        if isinstance(robot, str):
            from walkgen.models.registry import load_robot

            kwargs = {**load_robot(robot).walk_defaults, **kwargs}
        init(self, **kwargs)

    __init__.__doc__ = init.__doc__
    return __init__


WalkDescription.__init__ = _with_robot_defaults(WalkDescription.__init__)
