"""The one registry of robots: name -> how to build it. The planar paper biped is the default.

Every built-in robot is a robot file (TOML, :mod:`walkgen.models.robot_file`) in ``models/robots/``,
found by its file name: adding a robot is adding its file. The paper's biped is one too, with a
planar root and a URDF generated from its Table 1 (:mod:`walkgen.models.planar_urdf`). A path to a
``.toml`` file is a robot too: :func:`load_robot` accepts a name or a path.

Plans record the robot they were made for (``plan.json``: name, file, SHA-256 of the file);
:func:`robot_of_plan` reads it back. Nothing infers a robot from a plan's columns.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

from walkgen.errors import ConfigError, PlanFileError, RobotFileError
from walkgen.models.robot import Robot
from walkgen.models.robot_file import read_robot_file
from walkgen.outputs import sha256_file

DEFAULT_ROBOT = "paper_biped"
#: folder of the built-in robot files
ROBOT_FILES = Path(__file__).resolve().parent / "robots"


def builtin_files() -> dict[str, Path]:
    """name -> robot file of every built-in robot described by a file."""
    return {p.stem: p for p in sorted(ROBOT_FILES.glob("*.toml"))}


def robot_names() -> list[str]:
    """Every registered robot name."""
    return sorted(builtin_files())


#: name -> a function that builds the robot: every registered robot (as found at import).
ROBOTS = {name: (lambda name=name: load_robot(name)) for name in robot_names()}


def is_robot_file(spec: str) -> bool:
    """A ``--robot`` value that names a file rather than a registered robot."""
    return spec.endswith(".toml") or "/" in spec or "\\" in spec


def load_robot(spec: str = DEFAULT_ROBOT) -> Robot:
    """A registered robot by name, or the robot a ``.toml`` file describes.

    Unknown names list the valid ones (:class:`~walkgen.errors.ConfigError`); a bad file raises
    :class:`~walkgen.errors.RobotFileError` naming what is wrong.
    """
    if not isinstance(spec, str):
        raise ConfigError(f"a robot is a name or a .toml file, got {spec!r}")
    if is_robot_file(spec):
        if "\x00" in spec:  # (resolve() raised ValueError: embedded null byte)
            raise RobotFileError(f"robot file {spec!r}: a path cannot hold a NUL character ('\\x00')")
        path = Path(spec).expanduser().resolve()
        if not path.is_file():
            raise RobotFileError(f"robot file {spec!r} does not exist")
        return _load_file(str(path), sha256_file(path))
    files = builtin_files()
    if spec not in files:
        raise ConfigError(f"unknown robot {spec!r}; valid robots: {', '.join(robot_names())}, "
                          f"or a robot file (PATH.toml)")
    return _load_file(str(files[spec]), sha256_file(files[spec]))


@cache
def _load_file(path: str, sha256: str) -> Robot:  # the hash in the key: an edited file is read again
    return read_robot_file(path)


def robot_of_plan(table, robot: str | None = None) -> Robot:
    """The robot of a plan: ``robot`` (a name or a file) if given, else the one its ``plan.json``
    records (``table.meta``).

    Raises :class:`~walkgen.errors.PlanFileError` when neither names one (a plan.csv alone), when
    the recorded robot file has changed since the plan was made, or when the plan lacks one of the
    robot's configuration columns.
    """
    if robot is None:
        meta = table.meta or {}
        recorded = meta.get("robot") if isinstance(meta.get("robot"), dict) else None
        if not recorded or not recorded.get("name"):
            raise PlanFileError(f"plan {table.path!r} does not say which robot it is for: there is no plan.json "
                                f"beside it naming one; pass --robot NAME or --robot FILE.toml "
                                f"(robots: {', '.join(robot_names())})")
        name, file, digest = recorded["name"], recorded.get("file"), recorded.get("sha256")
        builtin = builtin_files().get(name)
        hint = "re-plan, or pass --robot to replay it on the robot as it is now"
        if file is None and digest is None:
            robot = name  # a plan made when the paper biped was generated in code: its name is all there is
        elif builtin is not None and sha256_file(builtin) == digest:
            robot = name  # a built-in robot, unchanged (wherever the package is installed)
        elif file and Path(file).is_file():
            now = sha256_file(file)
            if now != digest:
                raise PlanFileError(f"plan {table.path!r} was made for robot {name!r} from {file!r}, which has "
                                    f"changed since (sha256 {str(digest)[:12]}…, now {now[:12]}…); {hint}")
            robot = file  # a user's robot file, read again from where it was
        elif builtin is not None:
            raise PlanFileError(f"plan {table.path!r} was made for robot {name!r} as it was then (sha256 "
                                f"{str(digest)[:12]}…); the built-in {name!r} has changed since; {hint}")
        else:
            raise PlanFileError(f"plan {table.path!r} was made for robot {name!r} from {file!r}, which no longer "
                                f"exists; pass --robot NAME or --robot FILE.toml")
    r = load_robot(robot)
    missing = [c for c in r.coordinate_names if c not in table.columns]
    if missing:
        recorded = (table.meta or {}).get("robot")
        other = recorded.get("name") if isinstance(recorded, dict) else None
        whose = (f": its plan.json says it is for robot {other!r}; leave --robot out, or give that robot"
                 if other and other != r.name else "")
        raise PlanFileError(f"plan {table.path!r} is missing column{'s' if len(missing) > 1 else ''} "
                            f"{', '.join(missing[:6])}{' …' if len(missing) > 6 else ''} of robot {r.name!r}{whose}")
    return r
