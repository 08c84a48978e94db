"""A robot described by a TOML file: any URDF humanoid becomes a :class:`~walkgen.models.robot.Robot`.

The file names the URDF (a path, or a package of example-robot-data), the standing posture (an
SRDF group state, explicit joint angles, and/or "bend the knees until the base is h high"), the
soles (frames of the URDF, or a link plus an offset) and their rectangle, the hip, knee and ankle
links (for the reach of a leg), which joints are planned (by default every joint between the base
and a sole), its walk defaults and its replay settings (PD gains per joint group, armature,
contact parameters). Every key is documented in ``docs/robots.md``; the built-in robots are such
files, in ``models/robots/``.

Numbers about the body (masses, inertias, kinematics, effort limits) are never in the file: they
are read from the URDF at load time, and so are the robot's conventions
(:mod:`walkgen.models.conventions`: which way it faces, which way its knees flex). URDF defects
are named, or repaired where the file asks (:mod:`walkgen.models.urdf_repair`). Every problem
with a file raises :class:`~walkgen.errors.RobotFileError` naming the file and the missing key,
frame, joint or file.

:func:`read_robot_file` reads the tables in order, one function each: the TOML (:func:`_parse`),
``[urdf]`` and the model (:func:`_urdf_source`, :func:`_load_model`), ``[legs]`` (:func:`_legs`,
:func:`_planned_joints`), ``[posture]`` (:func:`_posture`: SRDF, angles, robot axes, knee bend,
soles on the ground), the reach (:func:`_leg_reach`), ``[walk]`` (:func:`_walk_defaults`, a plain
mapping of :data:`WALK_KEYS`) and ``[replay]`` (:func:`_replay_settings`).
"""

from __future__ import annotations

import dataclasses
import fnmatch
import hashlib
import importlib.metadata
import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from walkgen.errors import ConfigError, RobotFileError
from walkgen.inputs import finite_number, unknown_keys
from walkgen.models.conventions import RobotAxes, knee_flexion, robot_axes
from walkgen.models.description import SIDES
from walkgen.models.robot import Robot
from walkgen.models.root import FREE_FLYER, ROOTS, Root
from walkgen.models.sensors import read_sensor_table
from walkgen.models.urdf_mujoco import ContactParams
from walkgen.models.urdf_repair import (
    REPAIRS,
    absolute_meshes,
    bad_inertias,
    drop_empty_textures,
    moving_links,
    repair_inertias,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]

#: [m] default height of the MuJoCo sole box (its bottom face is the sole).
DEFAULT_SOLE_THICKNESS = 0.02

TOP_KEYS = ("name", "description", "root", "urdf", "base_link", "base_forward", "base_up", "posture", "legs", "walk",
            "replay", "sensors")


def example_robot_data_root() -> Path:
    """``<prefix>/share`` of example-robot-data (it ships data only, no Python loader); its robots
    are in ``example-robot-data/robots/<package>/`` below it and its meshes' ``package://`` URIs
    resolve in it."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise RobotFileError("example-robot-data is not installed (pip install example-robot-data)") from None
    return Path(dist.locate_file("cmeel.prefix")) / "share"


# ---------------------------------------------------------------------- settings
@dataclass(frozen=True)
class GainGroup:
    """PD gains of a group of joints in the MuJoCo replay; also a column of the peak-torque report.

    ``kp`` is given, or follows from the effort limit: ``kp = effort / saturation_error`` (the
    joint error at which the servo alone reaches the limit). ``kd`` is given, or
    ``kd = derivative_time * kp``.
    """

    name: str
    joints: tuple  #: joint names or shell patterns (``leg_*_4_joint``)
    kp: float | None = None  #: [N m/rad]
    kd: float | None = None  #: [N m s/rad]
    saturation_error: float | None = None  #: [rad]
    derivative_time: float | None = None  #: [s]
    effort: float | None = None  #: [N m] effort limit of every joint of the group (default: the URDF's)

    def matches(self, joint: str) -> bool:
        return any(fnmatch.fnmatchcase(joint, p) for p in self.joints)


@dataclass(frozen=True)
class ReplaySettings:
    """How the MuJoCo replay drives a robot: gains per joint group, armature, contact."""

    groups: tuple  #: :class:`GainGroup`, first match wins
    armature: float = 0.0  #: [kg m^2] at each planned joint
    contact: dict = field(default_factory=dict)  #: :class:`~walkgen.models.urdf_mujoco.ContactParams` keys
    sole_thickness: float = DEFAULT_SOLE_THICKNESS  #: [m] height of the MuJoCo sole boxes
    collisions: str = "urdf"  #: "urdf": the URDF's collision geometry, soles replaced; "soles": sole boxes only
    balance_inertia: bool = False  #: let MuJoCo fix inertias that violate the triangle inequality
    #: the walking stabilizer's gains for this robot (``[replay.stabilizer]``; names and meaning:
    #: :class:`walkgen.validation.stabilizer.StabilizerGains`); the rest keep their defaults
    stabilizer: dict = field(default_factory=dict)

    def group_of(self, joint: str) -> GainGroup | None:
        return next((g for g in self.groups if g.matches(joint)), None)

    def assign(self, joints) -> dict:
        """joint -> its group; :class:`RobotFileError` names a joint no group matches."""
        out, missing = {}, []
        for j in joints:
            g = self.group_of(j)
            (missing.append(j) if g is None else out.__setitem__(j, g))
        if missing:
            raise RobotFileError(f"no [[replay.gains]] group matches joint{'s' if len(missing) > 1 else ''} "
                                 f"{', '.join(missing)}; add a group (joints = [\"*\"] matches every joint)")
        return out

    def effort_limits(self, model, joints) -> np.ndarray:
        """[N m] per joint: the group's ``effort`` or the URDF's limit (inf where there is none)."""
        groups = self.assign(joints)
        out = []
        for j in joints:
            e = groups[j].effort
            if e is None:
                e = float(model.effortLimit[model.joints[model.getJointId(j)].idx_v])
                e = e if e > 0 else math.inf
            out.append(float(e))
        return np.array(out)

    def gains(self, model, joints) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) per joint [N m/rad, N m s/rad] from the groups and the effort limits."""
        groups = self.assign(joints)
        effort = self.effort_limits(model, joints)
        kp, kd = np.zeros(len(joints)), np.zeros(len(joints))
        for i, j in enumerate(joints):
            g = groups[j]
            if g.kp is not None:
                kp[i] = g.kp
            else:
                if not math.isfinite(effort[i]):
                    raise RobotFileError(f"gain group {g.name!r}: joint {j!r} has no effort limit in the URDF, so "
                                         f"kp = effort / saturation_error is undefined; give kp or effort")
                kp[i] = effort[i] / g.saturation_error
            kd[i] = g.kd if g.kd is not None else g.derivative_time * kp[i]
        return kp, kd

    def torque_groups(self, joints) -> dict:
        """group name -> its joints among ``joints`` (groups without any are left out)."""
        groups = self.assign(joints)
        out = {}
        for g in self.groups:
            members = tuple(j for j in joints if groups[j] is g)
            if members:
                out[g.name] = members
        return out


# ---------------------------------------------------------------------- reading
class _Table:
    """A TOML table with the file and the key path, for messages."""

    def __init__(self, data: dict, where: str, file: Path):
        self.data, self.where, self.file = data, where, file

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def error(self, message: str) -> RobotFileError:
        return RobotFileError(f"robot file {str(self.file)!r}: {message}")

    def known(self, keys) -> None:
        unknown = unknown_keys(self.data, keys, name=lambda k: repr(self._name(k)))
        if unknown:
            raise self.error(f"{unknown}; valid keys{' of [' + self.where + ']' if self.where else ''}: "
                             f"{', '.join(keys)}")

    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, kind, default=None, required: bool = False):
        if key not in self.data:
            if required:
                raise self.error(f"missing key {self._name(key)!r}")
            return default
        value = self.data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        ok = isinstance(value, kind) and not (kind in (int, float) and isinstance(value, bool))
        if not ok:
            names = {str: "a string", float: "a number", int: "an integer", list: "a list", dict: "a table",
                     bool: "true or false"}
            raise self.error(f"key {self._name(key)!r} must be {names.get(kind, kind.__name__)}, got {value!r}")
        if kind is float and not math.isfinite(value):
            raise self.error(f"key {self._name(key)!r} must be finite, got {value!r}")
        return value

    def positive(self, key: str, default=None, required: bool = False):
        value = self.get(key, float, default, required)
        if value is not None and not value > 0:
            raise self.error(f"key {self._name(key)!r} must be positive, got {value!r}")
        return value

    def table(self, key: str, required: bool = False) -> _Table:
        return _Table(self.get(key, dict, {}, required), self._name(key), self.file)

    def strings(self, key: str, default=()) -> tuple:
        value = self.get(key, list, None)
        if value is None:
            return tuple(default)
        if not all(isinstance(v, str) for v in value):
            raise self.error(f"key {self._name(key)!r} must be a list of strings, got {value!r}")
        return tuple(value)

    def vector(self, key: str, n: int, default=None):
        value = self.get(key, list, None)
        if value is None:
            return default
        if len(value) != n or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise self.error(f"key {self._name(key)!r} must be a list of {n} numbers, got {value!r}")
        return np.array(value, dtype=float)


def _resolve_file(t: _Table, what: str, extra: tuple = ()) -> Path:
    """A file given by ``path`` (relative to the robot file) or by example-robot-data ``package`` + ``file``."""
    t.known(("path", "package", "file", *extra))
    if t.has("path") == t.has("package"):
        raise t.error(f"[{t.where}] needs either 'path' (a file, relative to the robot file) or 'package' and "
                      f"'file' (a package of example-robot-data)")
    if t.has("path"):
        path = Path(t.get("path", str)).expanduser()
        path = path if path.is_absolute() else (t.file.parent / path)
    else:
        package = t.get("package", str)
        file = t.get("file", str, required=True)
        path = example_robot_data_root() / "example-robot-data" / "robots" / package / file
    if not path.is_file():
        raise t.error(f"{what} {str(path)!r} does not exist")
    return path.resolve()


@dataclass(frozen=True)
class UrdfSource:
    """Where a robot's URDF is, the folders its ``package://`` URIs resolve in, and the repair of its
    inertias the robot file asks for (``[urdf] repair_inertia``)."""

    urdf: Path
    package_dirs: tuple  #: ``package://<name>/...`` is ``<dir>/<name>/...`` for the first dir that has it
    repair_inertia: str | None = None  #: :data:`~walkgen.models.urdf_repair.REPAIRS`, or None
    repaired: str | None = field(default=None, repr=False)  #: the URDF's text with its inertias repaired

    def resolve_uri(self, uri: str) -> Path:
        """A mesh ``filename`` of the URDF as a path: ``package://`` in :attr:`package_dirs`,
        ``file://`` as is, a relative path relative to the URDF's folder."""
        if uri.startswith("package://"):
            rest = uri[len("package://"):]
            for d in self.package_dirs:
                if (Path(d) / rest).exists():
                    return Path(d) / rest
            return Path(self.package_dirs[0]) / rest if self.package_dirs else Path(rest)
        if uri.startswith("file://"):
            return Path(uri[len("file://"):])
        p = Path(uri)
        return p if p.is_absolute() else self.urdf.parent / p

    def tree(self) -> ET.Element:
        """The URDF's XML root, with the inertias repaired when the reader repaired them."""
        return ET.fromstring(self.repaired) if self.repaired is not None else ET.parse(self.urdf).getroot()

    def text(self) -> str:
        """The URDF as walkgen's tools read it (Pinocchio, MuJoCo, Rerun): inertias repaired as asked,
        empty ``<texture />`` dropped, every mesh path absolute (so the text can be read anywhere)."""
        root = self.tree()
        drop_empty_textures(root)
        absolute_meshes(root, self.resolve_uri)
        return ET.tostring(root, encoding="unicode")


#: The keys of a robot file's ``[walk]`` table and the TOML type of each: a walk description's
#: keys (``walkgen.planner.WalkDescription``) but ``robot`` and ``footstep``. Only their names and types are checked
#: here; their values are checked by the planner when it builds a walk from them.
WALK_KEYS = {"steps": int, "step_length": float, "base_height": float, "base_pitch": float, "foot_pitch": float,
             "single_support": float, "double_support": float, "foot_lift": float, "stand_before": float,
             "stand_after": float, "first_foot": str, "sample_period": float}
#: ``[walk]`` bounds on velocity commands per step period (:mod:`walkgen.planner.commands`): [m], [m],
#: [rad], [m]; positive numbers, checked against the planner's own margins where they are used.
COMMAND_LIMIT_KEYS = ("max_step_forward", "max_step_sideways", "max_step_turn", "min_foot_gap")


@dataclass(frozen=True)
class Legs:
    """What ``[legs]`` names: the sole frames and rectangle, and the hip, knee and ankle links."""

    sole_length: float  #: [m]
    sole_width: float  #: [m]
    soles: dict  #: side -> sole frame (added to the model for ``sole_link`` + ``sole_offset``)
    hips: dict
    knees: dict
    ankles: dict


@dataclass(frozen=True)
class Posture:
    """The standing posture and how it was made."""

    q: np.ndarray  #: soles on the ground, the robot's axes on the world's
    how: tuple  #: one phrase per step ("SRDF talos.srdf (half_sitting)", ...)
    axes: RobotAxes
    notes: tuple = ()  #: warnings (SRDF joints the URDF lacks)


def read_robot_file(path: str | Path) -> Robot:
    """Build the :class:`Robot` a TOML robot file describes; :class:`RobotFileError` for a bad file."""
    path = Path(path).expanduser()
    raw, top = _parse(path)
    name = top.get("name", str, required=True)
    root = _root(top)
    source = _urdf_source(top.table("urdf", required=True))
    model, notes, repaired = _load_model(top, source, root)
    source = dataclasses.replace(source, repaired=repaired)
    joints = tuple(model.names[1 + root.n_joints:])
    base = _frame(top, model, "base_link")
    legs_t = top.table("legs", required=True)
    legs = _legs(legs_t, model, root)
    planned = _planned_joints(legs_t, model, legs, base, root)
    posture = _posture(top, model, base, legs, planned, root)
    base_frame = _base_frame(top, model, base, posture.axes)
    reach, lateral = _leg_reach(model, posture.q, legs)
    knees = {s: knee_flexion(model, posture.q, model.frames[model.getFrameId(legs.knees[s])].parentJoint,
                             legs.hips[s], legs.ankles[s]) for s in SIDES}
    walk_defaults, command_limits = _walk_defaults(top.table("walk"))
    replay = _replay_settings(top.table("replay", required=True), joints)
    try:
        replay.gains(model, joints)  # every joint has a group, and each group's gains are defined
    except RobotFileError as exc:
        raise top.error(str(exc)) from None
    return Robot(
        name=name,
        model=model,
        root=root,
        base_frame=base_frame,
        sole_frames=legs.soles,
        hip_frames=legs.hips,
        ankle_frames=legs.ankles,
        leg_reach=reach,
        sole_length=legs.sole_length,
        sole_width=legs.sole_width,
        coordinate_names=(*root.coordinates, *joints),
        q_neutral=posture.q,
        foot_lateral=lateral,
        posture_joints=tuple(j for j in joints if j not in planned),
        walk_defaults=walk_defaults,
        command_limits=command_limits,
        source=top.get("description", str, "") or f"{source.urdf.name}; posture: {', '.join(posture.how)}",
        knee_frames=legs.knees,
        planned_joints=planned,
        urdf=source,
        replay=replay,
        sensors=read_sensor_table(top.get("sensors", dict, {}), str(path)),
        file=str(path.resolve()),
        file_sha256=hashlib.sha256(raw).hexdigest(),
        knees=knees,
        axes=posture.axes,
        notes=(*notes, *posture.notes),
    )


def _parse(path: Path) -> tuple[bytes, _Table]:
    """The file's bytes (for its hash) and its top table, whose keys are checked."""
    if not path.is_file():
        raise RobotFileError(f"robot file {str(path)!r} does not exist")
    raw = path.read_bytes()
    try:
        data = tomllib.loads(raw.decode())
    except UnicodeDecodeError as exc:
        raise RobotFileError(f"cannot read robot file {str(path)!r}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"robot file {str(path)!r} is not valid TOML: {exc}") from None
    top = _Table(data, "", path)
    top.known(TOP_KEYS)
    return raw, top


def _root(top: _Table) -> Root:
    """``root``: how the base moves, ``"free_flyer"`` (the default) or ``"planar"`` (x-z-pitch;
    :mod:`walkgen.models.root`)."""
    name = top.get("root", str, FREE_FLYER.name)
    if name not in ROOTS:
        raise top.error(f"root must be one of {', '.join(repr(r) for r in ROOTS)}, got {name!r}")
    return ROOTS[name]


def _urdf_source(t: _Table) -> UrdfSource:
    """``[urdf]``: the file, its package folders (relative to the robot file) and the inertia repair."""
    urdf = _resolve_file(t, "URDF", ("package_dirs", "repair_inertia"))
    if t.has("package_dirs"):
        dirs = tuple((t.file.parent / Path(d).expanduser()).resolve() for d in t.strings("package_dirs"))
    elif t.has("package"):
        dirs = (example_robot_data_root(),)
    else:  # a ROS package layout, <dir>/<package>/urdf/robot.urdf, or a package in the URDF's own folder
        dirs = (urdf.parent.parent.parent, urdf.parent.parent, urdf.parent)
    repair = t.get("repair_inertia", str)
    if repair is not None and repair not in REPAIRS:
        raise t.error(f"urdf.repair_inertia must be one of {', '.join(repr(r) for r in REPAIRS)}, got {repair!r}")
    return UrdfSource(urdf, dirs, repair)


def _load_model(top: _Table, source: UrdfSource, root: Root) -> tuple[pin.Model, tuple, str | None]:
    """The Pinocchio model (with its ``root``) of the URDF, its bodies' inertias checked (and repaired
    if the file asks: :mod:`~walkgen.models.urdf_repair`); returns it with one note per repair and
    the repaired URDF text (None: nothing repaired)."""
    try:
        tree = ET.parse(source.urdf).getroot()
    except ET.ParseError as exc:
        raise top.error(f"the URDF {str(source.urdf)!r} is not valid XML: {exc}") from None
    _check_tree(top, source, tree)
    model = _build_model(top, source, None, root)
    _check_masses(top, source, tree, model, root)
    suspects = moving_links(tree, model)
    if not suspects:
        if source.repair_inertia:
            raise top.error(f"urdf.repair_inertia = {source.repair_inertia!r}: every body of the URDF has a valid "
                            f"inertia, there is nothing to repair; remove the key")
        return model, (), None
    notes, bad = (), bad_inertias(tree, suspects)
    if source.repair_inertia:
        data = model.createData()
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        placements = {f.name: data.oMf[i] for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY}
        done, bad = repair_inertias(tree, source.repair_inertia, source.resolve_uri, suspects, placements)
        notes = tuple(done)
    if bad:
        how = ("; repair_inertia = \"twin\" found no mirror twin with a valid tensor for "
               + ", ".join(repr(b.link) for b in bad)) if source.repair_inertia == "twin" else ""
        has_geometry = any(True for _ in tree.iter("collision"))
        fix = (f"Fix the URDF, or set [urdf] repair_inertia = \"geometry\" (from the link's collision geometry) or "
               f"\"twin\" (from its mirror twin){how}" if has_geometry else
               f"Fix the URDF, or set [urdf] repair_inertia = \"twin\" (from its mirror twin; the URDF has no "
               f"collision geometry for \"geometry\" to repair from){how}")
        if source.repair_inertia == "geometry":  # (each link says why its geometry could not give it one)
            fix = "Fix them in a copy of the URDF, or try repair_inertia = \"twin\" (from the mirror twin)"
        elif source.repair_inertia == "twin":  # the twins repaired what they could: the rest is the user's
            fix = (f"Fix them in a copy of the URDF{how}" + (", or try repair_inertia = \"geometry\" (from the "
                   "links' collision geometry: boxes, cylinders, spheres, STL or OBJ meshes)" if has_geometry else ""))
        raise top.error(f"the URDF {str(source.urdf)!r} has a body with mass and an inertia tensor that is not "
                        f"positive definite, which MuJoCo refuses: {'; '.join(b.describe() for b in bad)}. {fix}")
    text = ET.tostring(tree, encoding="unicode")
    return _build_model(top, source, text, root), notes, text


def _check_tree(top: _Table, source: UrdfSource, tree: ET.Element) -> None:
    """Refuse a URDF whose links do not form a tree: a link that is the child of two joints closes a
    kinematic loop (Cassie's Achilles rods), which Pinocchio refused as "Model does not have any body
    named ..."."""
    parents: dict = {}
    for joint in tree.findall("joint"):
        child = joint.find("child")
        if child is not None:
            parents.setdefault(child.get("link"), []).append(joint.get("name"))
    loops = {link: joints for link, joints in parents.items() if len(joints) > 1}
    if loops:
        link, joints = next(iter(loops.items()))
        raise top.error(f"the URDF {str(source.urdf)!r} is not a tree: link {link!r} is the child of the joints "
                        f"{', '.join(map(repr, joints))}, which closes a kinematic loop"
                        + (f" ({len(loops) - 1} more such links)" if len(loops) > 1 else "")
                        + "; walkgen models open chains only: cut each loop in a copy of the URDF (keep one joint, "
                          "hold or drop the other link)")


#: [kg] MuJoCo's smallest mass of a moving body (mjMINVAL): below it, it refuses the model naming none
MUJOCO_MIN_MASS = 1e-15


def _check_masses(top: _Table, source: UrdfSource, tree: ET.Element, model: pin.Model, root: Root) -> None:
    """Refuse, naming the links, a URDF link of negative mass (the standing state's Newton then diverged:
    "residual 1.19e+16"), and a body that moves on a joint of its own with no mass, its fixed children's
    included: MuJoCo refuses it ("mass and inertia of moving bodies must be larger than mjMINVAL", naming
    none), while the planner would plan it (a virtual link of a 2- or 3-axis joint, as in
    example-robot-data's human)."""
    negative = [(link.get("name"), float(m.get("value", 0.0))) for link in tree.findall("link")
                for m in [link.find("inertial/mass")] if m is not None and float(m.get("value", 0.0)) < 0.0]
    if negative:
        raise top.error(f"the URDF {str(source.urdf)!r} gives a negative mass to "
                        + ", ".join(f"link {name!r} ({mass:g} kg)" for name, mass in negative)
                        + ": a mass is >= 0; fix it in a copy of the URDF")
    child = {j.get("name"): j.find("child").get("link") for j in tree.findall("joint")}
    base = next(link.get("name") for link in tree.findall("link") if link.get("name") not in child.values())
    # from the root's last joint, which carries the base link (a free flyer's, a planar root's pitch), on
    massless = [(model.names[j], base if j == root.n_joints else child.get(model.names[j], model.names[j]))
                for j in range(root.n_joints, model.njoints) if model.inertias[j].mass < MUJOCO_MIN_MASS]
    if massless:
        raise top.error(f"the URDF {str(source.urdf)!r} has bodies that move on a joint of their own with no mass "
                        f"(with their fixed children's), which MuJoCo refuses: "
                        + ", ".join(f"link {link!r} (joint {joint!r})" for joint, link in massless[:8])
                        + (f" and {len(massless) - 8} more" if len(massless) > 8 else "")
                        + "; give each a small mass and inertia in a copy of the URDF (a virtual link of a "
                          "multi-axis joint: 1 g, 1e-9 kg m^2 on the diagonal)")


def _build_model(top: _Table, source: UrdfSource, text: str | None, root: Root) -> pin.Model:
    """Pinocchio's model of the URDF file (or of its repaired ``text``) with its ``root``, 1-DoF joints only."""
    try:
        model = root.build_model(source.urdf.read_text() if text is None else text)
    except (RuntimeError, ValueError) as exc:
        raise top.error(f"Pinocchio cannot read the URDF {str(source.urdf)!r}: "
                        f"{str(exc).strip().splitlines()[0] if str(exc).strip() else exc}") from None
    model.name = top.get("name", str)
    for j in model.names[1 + root.n_joints:]:
        joint = model.joints[model.getJointId(j)]
        if joint.nq != 1:
            if joint.shortname().startswith("JointModelRUB"):  # a URDF "continuous" joint: 1 DoF, (cos, sin)
                raise top.error(f"joint {j!r} is continuous (a revolute joint without limits): walkgen plans, holds "
                                f"and replays revolute joints with limits and prismatic ones; make it type "
                                f"\"revolute\" with a <limit> (e.g. lower=\"-3.14\" upper=\"3.14\") in a copy of the "
                                f"URDF")
            raise top.error(f"joint {j!r} is not a 1-DoF joint (revolute or prismatic); only those are supported")
    return model


def _frame(t: _Table, model, key: str, required: bool = True) -> str | None:
    """The value of ``key``: a link or frame of the model."""
    value = t.get(key, str, required=required)
    if value is not None and not model.existFrame(value):
        raise t.error(f"{t._name(key)} = {value!r}: the URDF has no link or frame {value!r}")
    return value


def _joint_names(t: _Table, model, key: str, root: Root) -> tuple:
    """The value of ``key``: a list of joints of the model (not of its root)."""
    names = t.strings(key)
    bad = [n for n in names if n not in model.names[1 + root.n_joints:]]
    if bad:
        raise t.error(f"{t._name(key)}: the URDF has no joint{'s' if len(bad) > 1 else ''} "
                      f"{', '.join(repr(b) for b in bad)}")
    return names


def _legs(legs: _Table, model, root: Root) -> Legs:
    """``[legs]``: the sole rectangle and, per side, the sole frame (added to the model when given
    as a link and an offset) and the hip, knee and ankle links."""
    legs.known(("sole_length", "sole_width", "planned", *SIDES))
    sole_length = legs.positive("sole_length", required=True)
    sole_width = legs.positive("sole_width", required=True)
    soles, hips, knees, ankles = {}, {}, {}, {}
    for side in SIDES:
        leg = legs.table(side, required=True)
        leg.known(("sole", "sole_link", "sole_offset", "sole_rpy", "hip", "knee", "ankle"))
        soles[side] = _sole(leg, model, side)
        hips[side], knees[side], ankles[side] = (_frame(leg, model, k) for k in ("hip", "knee", "ankle"))
    # one foot named for both legs: named so, before the axes are read off two soles that are one
    # ("cannot tell which way the robot faces", "the left sole is -0.000 m to the right")
    foot = {s: model.frames[model.getFrameId(soles[s])].parentJoint for s in SIDES}
    if foot["left"] == foot["right"]:
        shared = [model.names[j] for j in model.supports[foot["left"]] if j > root.n_joints]
        raise legs.error(f"the left and right soles hang from the same joints ({', '.join(shared[:3])}"
                         f"{' …' if len(shared) > 3 else ''}): legs.left and legs.right place their soles "
                         f"({soles['left']!r}, {soles['right']!r}) on the same body; walking needs two legs, each "
                         f"its own chain of joints from the base to its sole (is this a robot with two legs?)")
    for side in SIDES:  # the hip, knee and ankle are on the chain from the base to the sole, in that order
        chain = list(model.supports[foot[side]])
        at = {}
        for key, frames in (("hip", hips), ("knee", knees), ("ankle", ankles)):
            joint = model.frames[model.getFrameId(frames[side])].parentJoint
            if joint not in chain:
                raise legs.error(f"legs.{side}.{key} = {frames[side]!r} is not on the chain of joints from the base to "
                                 f"the {side} sole {soles[side]!r} ({', '.join(model.names[j] for j in chain[1:])}): "
                                 f"the sole frame is on another limb, or the {key} on another leg")
            at[key] = chain.index(joint)
        if not at["hip"] <= at["knee"] <= at["ankle"]:
            raise legs.error(f"legs.{side}: the hip {hips[side]!r}, knee {knees[side]!r} and ankle {ankles[side]!r} "
                             f"are not in that order from the base to the sole {soles[side]!r}")
    return Legs(sole_length, sole_width, soles, hips, knees, ankles)


def _sole(leg: _Table, model, side: str) -> str:
    """The sole frame of ``[legs.<side>]``: ``sole``, or a frame ``<side>_sole`` added at ``sole_link``
    + ``sole_offset`` (turned by ``sole_rpy``)."""
    if leg.has("sole") == leg.has("sole_link"):
        raise leg.error(f"[legs.{side}] needs either 'sole' (a frame of the URDF at the sole's centre) or "
                        f"'sole_link' and 'sole_offset' (a link and the sole centre in its frame [m])")
    if leg.has("sole"):
        if leg.has("sole_offset") or leg.has("sole_rpy"):
            raise leg.error(f"legs.{side}: 'sole_offset' and 'sole_rpy' go with 'sole_link', not with 'sole'")
        return _frame(leg, model, "sole")
    link = _frame(leg, model, "sole_link")
    offset = leg.vector("sole_offset", 3)
    if offset is None:
        raise leg.error(f"missing key 'legs.{side}.sole_offset' (the sole centre in {link!r}'s frame [m])")
    rpy = leg.vector("sole_rpy", 3, np.zeros(3))
    parent = model.frames[model.getFrameId(link)]
    sole = f"{side}_sole"
    if model.existFrame(sole):
        raise leg.error(f"the URDF already has a frame {sole!r}: name it with 'sole' instead")
    placement = parent.placement * pin.SE3(pin.rpy.rpyToMatrix(*rpy), offset)
    model.addFrame(pin.Frame(sole, parent.parentJoint, model.getFrameId(link), placement, pin.FrameType.OP_FRAME))
    return sole


def _chain(model, joint: int, root: Root) -> set:
    """The joints from ``joint`` up to the root (not the root's)."""
    out = set()
    while joint > root.n_joints:
        out.add(joint)
        joint = model.parents[joint]
    return out


def _planned_joints(legs_t: _Table, model, legs: Legs, base: str, root: Root) -> tuple:
    """``legs.planned``, or every joint between the base (the root link) and a sole."""
    if model.frames[model.getFrameId(base)].parentJoint != root.n_joints:
        raise legs_t.error(f"base_link = {base!r} is not the URDF's root link (it must move with the "
                           f"{root.name} root alone)")
    chains = {s: _chain(model, model.frames[model.getFrameId(legs.soles[s])].parentJoint, root) for s in SIDES}
    if legs_t.has("planned"):
        planned = _joint_names(legs_t, model, "planned", root)
    else:
        planned = tuple(j for j in model.names[1 + root.n_joints:]
                        if any(model.getJointId(j) in chains[s] for s in SIDES))
    for side in SIDES:
        if not any(model.getJointId(j) in chains[side] for j in planned):
            raise legs_t.error(f"no planned joint moves the {side} sole {legs.soles[side]!r}")
    return planned


# ---------------------------------------------------------------------- posture
def _posture(top: _Table, model, base: str, legs: Legs, planned: tuple, root: Root) -> Posture:
    """``[posture]``: the SRDF state and/or joint angles, the robot's axes turned onto the world's,
    the knees bent to ``base_height``, then the soles put on the ground."""
    post = top.table("posture", required=True)
    post.known(("srdf", "state", "angles", "base_height", "knees"))
    q, how, notes = _srdf_state(post, model)
    angles = post.table("angles")
    for j in angles.data:
        if j not in model.names[1 + root.n_joints:]:
            raise angles.error(f"posture.angles: the URDF has no joint {j!r}")
        q[model.joints[model.getJointId(j)].idx_q] = angles.get(j, float)
    if angles.data:
        how.append(f"{len(angles.data)} joint angles")
    axes = _robot_axes(top, model, q, legs, root)
    q = root.set_orientation(q, axes.rotation.T)  # the robot's axes on the world's
    height = post.positive("base_height")
    if height is not None:
        knees = _joint_names(post, model, "knees", root)
        if not knees:
            raise post.error("posture.base_height needs posture.knees (the knee joints to bend)")
        q = _bend_knees(model, q, base, legs, planned, knees, height, post, root)
        how.append(f"knees bent to base height {height:g} m")
    elif post.has("knees"):
        raise post.error("posture.knees needs posture.base_height (the base height to bend them to)")
    if not how:
        raise post.error("[posture] needs 'srdf' and 'state', 'angles', or 'base_height' and 'knees'")
    return Posture(_on_the_ground(model, q, legs.soles, root), tuple(how), axes, tuple(notes))


def _srdf_state(post: _Table, model) -> tuple[np.ndarray, list, list]:
    """The SRDF group state ``posture.state`` (or the neutral configuration without an SRDF), how it
    was made, and a note naming the state's joints the URDF lacks (Pinocchio ignores them)."""
    q = pin.neutral(model)
    if not post.has("srdf"):
        if post.has("state"):
            raise post.error("posture.state needs posture.srdf (the SRDF file that defines it)")
        return q, [], []
    srdf = _resolve_file(post.table("srdf"), "SRDF")
    state = post.get("state", str, required=True)
    try:
        pin.loadReferenceConfigurations(model, str(srdf), False)
    except (RuntimeError, ValueError) as exc:
        raise post.error(f"Pinocchio cannot read the SRDF {str(srdf)!r}: {exc}") from None
    if state not in model.referenceConfigurations:
        # the names from the file itself (Pinocchio's map of them has no keys() in Python)
        try:
            names = sorted({g.get("name") for g in ET.parse(srdf).getroot().iter("group_state") if g.get("name")})
        except ET.ParseError:
            names = []
        raise post.error(f"posture.state = {state!r}: the SRDF has no group state {state!r}; it has: "
                         f"{', '.join(names) or 'none'}")
    q = np.array(model.referenceConfigurations[state]).copy()
    notes = []
    try:
        element = next(g for g in ET.parse(srdf).getroot().iter("group_state") if g.get("name") == state)
        unknown = [j.get("name") for j in element.iter("joint") if j.get("name") not in model.names]
    except (ET.ParseError, StopIteration):
        unknown = []
    if unknown:
        notes.append(f"warning: the SRDF state {state!r} sets joint{'s' if len(unknown) > 1 else ''} the URDF "
                     f"does not have, ignored: {', '.join(unknown)}")
    return q, [f"SRDF {srdf.name} ({state})"], notes


def _robot_axes(top: _Table, model, q: np.ndarray, legs: Legs, root: Root) -> RobotAxes:
    """The robot's axes in the base link's frame (:func:`~walkgen.models.conventions.robot_axes`):
    ``base_forward`` / ``base_up``, else from the soles; the left sole must lie on the robot's left.
    A planar root's motion fixes them: x forward, z up, y the pitch axis (both legs may lie in the
    plane y = 0)."""
    if root.planar:
        if top.has("base_forward") or top.has("base_up"):
            raise top.error(f"root = {root.name!r} moves along the base link's x and pitches about its y: "
                            f"remove base_forward and base_up")
        return RobotAxes(np.eye(3), f"the axes of the {root.name} root", 0.0)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    oMb = data.oMi[root.n_joints]
    soles = {s: oMb.inverse() * data.oMf[model.getFrameId(legs.soles[s])] for s in SIDES}
    try:
        axes = robot_axes(soles, top.vector("base_forward", 3), top.vector("base_up", 3))
    except ValueError as exc:
        raise top.error(f"cannot tell which way the robot faces: {exc}") from None
    left = float(axes.rotation[:, 1] @ (soles["left"].translation - soles["right"].translation))
    if left <= 0:
        raise top.error(f"with the robot facing {axes.describe()}, the left sole {legs.soles['left']!r} is "
                        f"{-left:.3f} m to the right of the right sole: the sole frames face backwards (turn them "
                        f"with sole_link and sole_rpy), or legs.left and legs.right are swapped")
    return axes


def _base_frame(top: _Table, model, base: str, axes: RobotAxes) -> str:
    """The frame whose height, yaw and pitch the planner prescribes: the base link, or a frame
    ``<base>_forward`` on it with the robot's axes when the base link's are not."""
    if axes.is_identity:
        return base
    name = f"{base}_forward"
    if model.existFrame(name):
        raise top.error(f"the URDF already has a frame {name!r}, the name walkgen gives the base's forward frame")
    link = model.frames[model.getFrameId(base)]
    model.addFrame(pin.Frame(name, link.parentJoint, model.getFrameId(base),
                             link.placement * pin.SE3(axes.rotation, np.zeros(3)), pin.FrameType.OP_FRAME))
    return name


def _on_the_ground(model, q: np.ndarray, soles: dict, root: Root) -> np.ndarray:
    """``q`` with the base over the world origin and the soles' mean height at z = 0."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    q = root.on_the_ground(q, float(np.mean([data.oMf[model.getFrameId(soles[s])].translation[2] for s in SIDES])))
    return q


def _leg_reach(model, q: np.ndarray, legs: Legs) -> tuple[float, dict]:
    """The shorter leg's length hip-knee + knee-ankle [m] and each sole's lateral position [m] at ``q``."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)

    def pos(f: str) -> np.ndarray:
        return data.oMf[model.getFrameId(f)].translation.copy()

    reach = min(float(np.linalg.norm(pos(legs.hips[s]) - pos(legs.knees[s])) +
                      np.linalg.norm(pos(legs.knees[s]) - pos(legs.ankles[s]))) for s in SIDES)
    return reach, {s: float(pos(legs.soles[s])[1]) for s in SIDES}


def _walk_defaults(walk: _Table) -> tuple[dict, dict]:
    """``[walk]``: the robot's default walk, a mapping of :data:`WALK_KEYS` (names and types checked;
    the planner checks the values when it builds a walk), and its bounds on velocity commands, a
    mapping of :data:`COMMAND_LIMIT_KEYS` to positive numbers."""
    if "robot" in walk.data:
        raise walk.error("[walk] cannot set 'robot'")
    walk.known((*WALK_KEYS, *COMMAND_LIMIT_KEYS))
    for key, kind in WALK_KEYS.items():
        walk.get(key, kind)
    limits = {}
    for key in COMMAND_LIMIT_KEYS:
        value = walk.data.get(key)
        if value is None:
            continue
        if not finite_number(value) or value <= 0:
            raise walk.error(f"[walk] {key!r} must be a positive number, got {value!r}")
        limits[key] = float(value)
    return {k: v for k, v in walk.data.items() if k not in COMMAND_LIMIT_KEYS}, limits


def _bend_knees(model, q0, base, legs: Legs, planned, knees, height, t: _Table, root: Root) -> np.ndarray:
    """The posture with the knees bent so that, soles flat on the ground under their straight-leg
    (x, y) and yaw, the base is ``height`` above them: Newton on the planned joints from a small bend
    (a posture whose soles were tilted comes out with them flat)."""
    sole_frames = legs.soles
    q = q0.copy()
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    target = {s: data.oMf[model.getFrameId(f)].copy() for s, f in sole_frames.items()}
    base_z = data.oMf[model.getFrameId(base)].translation[2]
    drop = base_z - np.mean([target[s].translation[2] for s in target]) - height
    if drop < 0:
        standing = base_z - np.mean([target[s].translation[2] for s in target])
        why = (": the soles are above the base, so a sole frame is on the wrong link or upside down (legs.*.sole, "
               "sole_link, sole_rpy)" if standing <= 0 else
               "; if that is far below the robot's height, a sole frame is on the wrong link (legs.*.sole or "
               "sole_link: on the foot, below the ankle)")
        raise t.error(f"posture.base_height = {height:g} m is higher than the straight-leg standing height "
                      f"{standing:.3f} m{why}")
    for s in target:
        target[s].translation[2] += drop  # soles rise relative to a fixed base: the base is lower over them
        target[s].rotation = pin.rpy.rpyToMatrix(0.0, 0.0, pin.rpy.matrixToRpy(target[s].rotation)[2])  # flat
    for k in knees:  # a small bend towards the way each knee flexes
        q[model.joints[model.getJointId(k)].idx_q] += 0.3 * _flexion_direction(model, q0, legs, k, root)
    cols = [model.joints[model.getJointId(n)].idx_v for n in planned]
    ids = {s: model.getFrameId(f) for s, f in sole_frames.items()}
    for _ in range(50):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        err = np.concatenate([pin.log6(target[s].inverse() * data.oMf[ids[s]]).vector for s in ids])
        if np.max(np.abs(err)) < 1e-12:
            return q
        J = np.vstack([pin.getFrameJacobian(model, data, ids[s], pin.LOCAL)[:, cols] for s in ids])
        dv = np.zeros(model.nv)
        dv[cols] = -np.linalg.lstsq(J, err, rcond=None)[0]
        q = pin.integrate(model, q, dv)
    raise t.error(f"cannot bend the knees {', '.join(knees)} to base height {height:g} m with the soles flat "
                  f"(residual {np.max(np.abs(err)):.2e}); is the height within the legs' reach?")


def _flexion_direction(model, q: np.ndarray, legs: Legs, knee: str, root: Root) -> int:
    """+1 or -1: the way joint ``knee`` flexes (:func:`~walkgen.models.conventions.knee_flexion`, on
    the leg whose chain holds it; else towards the wider side of its range)."""
    jid = model.getJointId(knee)
    for side in SIDES:
        if jid in _chain(model, model.frames[model.getFrameId(legs.soles[side])].parentJoint, root):
            return knee_flexion(model, q, jid, legs.hips[side], legs.ankles[side]).direction
    iq = model.joints[jid].idx_q
    return 1 if model.upperPositionLimit[iq] - q[iq] >= q[iq] - model.lowerPositionLimit[iq] else -1


def _replay_settings(t: _Table, joints: tuple) -> ReplaySettings:
    """``[replay]``: the MuJoCo replay's settings, each checked."""
    t.known(("armature", "sole_thickness", "collisions", "balance_inertia", "contact", "gains", "stabilizer"))
    collisions = t.get("collisions", str, "urdf")
    if collisions not in ("urdf", "soles"):
        raise t.error(f"replay.collisions must be \"urdf\" or \"soles\", got {collisions!r}")
    armature = t.get("armature", float, 0.0)
    if armature < 0:
        raise t.error(f"replay.armature must not be negative [kg m^2], got {armature!r}")
    stabilizer = t.table("stabilizer")
    for key, value in stabilizer.data.items():
        if not finite_number(value) or value < 0:
            raise stabilizer.error(f"replay.stabilizer.{key} must be a non-negative number, got {value!r}")
    groups = t.get("gains", list, None)
    if not groups:
        raise t.error("missing [[replay.gains]]: at least one group of joints with its PD gains")
    return ReplaySettings(groups=tuple(_gain_group(t, i, g, joints) for i, g in enumerate(groups)), armature=armature,
                          contact=_contact(t.table("contact")),
                          sole_thickness=t.positive("sole_thickness", DEFAULT_SOLE_THICKNESS), collisions=collisions,
                          balance_inertia=t.get("balance_inertia", bool, False),
                          stabilizer={k: float(v) for k, v in stabilizer.data.items()})


def _contact(contact: _Table) -> dict:
    """``[replay.contact]``: keys of :class:`~walkgen.models.urdf_mujoco.ContactParams`, checked by it."""
    contact.known(tuple(ContactParams.__dataclass_fields__))
    cdata = {k: (tuple(v) if isinstance(v, list) else v) for k, v in contact.data.items()}
    try:
        ContactParams(**cdata)
    except (TypeError, ValueError, ConfigError) as exc:
        raise contact.error(f"[replay.contact]: {exc}") from None
    return cdata


def _gain_group(t: _Table, i: int, g, joints: tuple) -> GainGroup:
    """``[[replay.gains]]`` table number ``i``: its joint patterns match joints, and it gives one of
    kp / saturation_error and one of kd / derivative_time."""
    if not isinstance(g, dict):
        raise t.error(f"replay.gains[{i}] must be a table")
    gt = _Table(g, f"replay.gains[{i}]", t.file)
    gt.known(("name", "joints", "kp", "kd", "saturation_error", "derivative_time", "effort"))
    name = gt.get("name", str, required=True)
    pats = gt.strings("joints")
    if not pats:
        raise gt.error(f"missing key 'replay.gains[{i}].joints' (joint names or patterns like \"leg_*\")")
    for p in pats:
        if not any(fnmatch.fnmatchcase(j, p) for j in joints):
            raise gt.error(f"replay.gains[{i}] ({name!r}): no joint of the URDF matches {p!r}")
    kp, sat = gt.positive("kp"), gt.positive("saturation_error")
    if (kp is None) == (sat is None):
        raise gt.error(f"replay.gains[{i}] ({name!r}) needs either 'kp' [N m/rad] or 'saturation_error' [rad]")
    kd, td = gt.get("kd", float), gt.get("derivative_time", float)
    if (kd is None) == (td is None):
        raise gt.error(f"replay.gains[{i}] ({name!r}) needs either 'kd' [N m s/rad] or 'derivative_time' [s]")
    if (kd is not None and kd < 0) or (td is not None and td < 0):
        raise gt.error(f"replay.gains[{i}] ({name!r}): damping must not be negative")
    return GainGroup(name, pats, kp, kd, sat, td, gt.positive("effort"))
