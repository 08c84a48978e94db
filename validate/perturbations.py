"""Perturbations of a replay: what the plan did not expect, applied to the simulation only.

A perturbation is one instance of a kind's class (below), with its checked parameters (the sweep
file's ``[[kind]]`` entries, :mod:`walkgen.validation.sweep`; :meth:`Perturbation.make` by kind
name). The plan, its reference and its feed-forward stay nominal: a model error changes the
MuJoCo model *after* the reference's inverse dynamics were computed on the nominal one
(:func:`walkgen.validation.api.validate_plan_table`). Without perturbations the replay runs
exactly its nominal code path.

Each kind is one subclass of :class:`Perturbation`, and knows how to

* check its parameters (its ``parameters`` table: checker and default of each, unit and range),
  and what a robot or plan cannot take (:meth:`Perturbation.check_for`);
* add unseen ground to the MuJoCo model (:meth:`Perturbation.unseen_ground`);
* change the MuJoCo model (:meth:`Perturbation.change_model`);
* act in the replay loop (:meth:`Perturbation.join`, through the
  :class:`~walkgen.validation.replay.ReplayLoop`'s external forces, command delay and sensor
  filters).

Defining a subclass registers its kind (:data:`KINDS`, in the order of definition): a new kind is
one class.
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from walkgen.errors import ConfigError
from walkgen.geometry import quaternion_product, xyzw_to_wxyz
from walkgen.inputs import finite_number
from walkgen.planner.terrain import Box
from walkgen.planner.walk import whole_periods

DIRECTIONS = {"forward": (1.0, 0.0), "backward": (-1.0, 0.0), "left": (0.0, 1.0), "right": (0.0, -1.0)}
#: sideways directions named from the stance foot of the push's footstep (its single support's
#: ``stance`` in plan.json): outward, to the stance foot's side (left when standing on the left foot),
#: inward, to the swing foot's
STANCE_DIRECTIONS = {"outward": 1.0, "inward": -1.0}
PHASES = ("mid_single_support", "start_double_support", "mid_double_support")
GROUPS = ("trunk", "legs")

#: [s] how long a push lasts by default
PUSH_DURATION = 0.1


def _number(lo=None, hi=None, lo_open=False, integer=False):
    def check(kind, key, value):
        if not finite_number(value, (numbers.Real,)):  # numpy's numbers too: each is stored as a Python one
            raise ConfigError(f"perturbation {kind!r}: {key} must be a number, got {value!r}")
        if integer and int(value) != value:
            raise ConfigError(f"perturbation {kind!r}: {key} must be a whole number, got {value!r}")
        if lo is not None and (value <= lo if lo_open else value < lo):
            raise ConfigError(f"perturbation {kind!r}: {key} must be {'>' if lo_open else '>='} {lo:g}, "
                              f"got {value!r}")
        if hi is not None and value > hi:
            raise ConfigError(f"perturbation {kind!r}: {key} must be <= {hi:g}, got {value!r}")
        return int(value) if integer else float(value)
    return check


def _choice(options):
    def check(kind, key, value):
        if value not in options:
            raise ConfigError(f"perturbation {kind!r}: {key} must be one of {', '.join(options)}, got {value!r}")
        return value
    return check


#: kind name -> its :class:`Perturbation` subclass, in the order the classes are defined
KINDS: dict[str, type[Perturbation]] = {}


class Perturbation:
    """One perturbation: its ``kind`` (the class's) and its checked ``params``.

    Subclasses set ``kind`` and ``parameters`` (parameter -> (checker, default or None when
    required)) and override the hooks they need; every hook does nothing by default.
    """

    kind: ClassVar[str]
    parameters: ClassVar[dict]
    #: acts through the sensors, which only the stabilizer reads (an open-loop replay reads none)
    reads_sensors: ClassVar[bool] = False
    #: draws at random, from the replay's ``seed``
    draws_at_random: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if cls.kind in KINDS:
            raise TypeError(f"perturbation kind {cls.kind!r} is defined twice ({KINDS[cls.kind].__name__}, "
                            f"{cls.__name__})")
        KINDS[cls.kind] = cls

    def __init__(self, **params) -> None:
        """Check ``params`` (unknown keys, missing ones, ranges): :class:`ConfigError`."""
        kind, spec = self.kind, self.parameters
        unknown = sorted(set(params) - set(spec))
        if unknown:
            raise ConfigError(f"perturbation {kind!r} has no parameter {', '.join(map(repr, unknown))}; "
                              f"its parameters are {', '.join(spec)}")
        out = {}
        for key, (check, default) in spec.items():
            if key not in params and default is None:
                raise ConfigError(f"perturbation {kind!r} needs {key!r}")
            out[key] = check(kind, key, params.get(key, default))
        self.params = out

    @staticmethod
    def make(kind: str, **params) -> Perturbation:
        """The perturbation of kind ``kind`` (a key of :data:`KINDS`) with ``params``, checked."""
        if kind not in KINDS:
            raise ConfigError(f"unknown perturbation {kind!r}; the perturbations are {', '.join(KINDS)}")
        return KINDS[kind](**params)

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and other.params == self.params

    def __repr__(self) -> str:
        return f"Perturbation.make({self.kind!r}, " + ", ".join(f"{k}={v!r}" for k, v in self.params.items()) + ")"

    def to_dict(self) -> dict:
        return {"kind": self.kind, **self.params}

    @staticmethod
    def from_dict(data, where: str = "perturbation") -> Perturbation:
        """The perturbation of a mapping with its ``kind`` and parameters (what :meth:`to_dict` gives),
        checked; ``where`` names it in the error."""
        if not isinstance(data, Mapping) or not isinstance(data.get("kind"), str):
            raise ConfigError(f"{where} is a mapping with its 'kind' (a name) and parameters, not {data!r}")
        params = {k: v for k, v in data.items() if k != "kind"}
        if not all(isinstance(k, str) for k in params):
            raise ConfigError(f"{where}: its parameters' keys are names (text), got {data!r}")
        return Perturbation.make(data["kind"], **params)

    def draws(self) -> bool:
        """Whether this perturbation, as given, draws anything at random (from the replay's seed): a
        kind that draws at random (``draws_at_random``), unless its parameters make it draw nothing."""
        return self.draws_at_random

    def label(self) -> str:
        return self.kind + "(" + ", ".join(f"{k}={v}" for k, v in self.params.items()) + ")"

    def key(self) -> str:
        """A canonical JSON text of the perturbation (stable trial ids)."""
        return json.dumps(self.to_dict(), sort_keys=True)

    # ------------------------------------------------------------------ hooks
    def check_for(self, planar: bool, meta: dict | None) -> None:
        """Refuse what this robot (``planar``: a robot that walks in the x-z plane) or plan (its
        ``plan.json``, ``meta``) cannot take: :class:`ConfigError`."""

    def check_among(self, perturbations) -> None:
        """Refuse what cannot be combined with the other ``perturbations`` of the same replay."""

    def unseen_ground(self, meta: dict | None, index: int) -> list:
        """Ground boxes (:class:`walkgen.models.terrain.Box`) the MuJoCo model gets and the plan does
        not know of; ``index`` numbers their names (the how-manyth perturbation adding ground)."""
        return []

    def change_model(self, m, rr) -> None:
        """Change the MuJoCo model ``m`` in place (``rr``: the
        :class:`~walkgen.validation.robots.ReplayRobot`)."""

    def join(self, loop, meta: dict | None) -> None:
        """Act in the replay: add to ``loop`` (a :class:`~walkgen.validation.replay.ReplayLoop`,
        before it runs) an external force, a command delay or a sensor filter."""


def checked_seed(seed, where: str) -> int:
    """``seed`` as an int if it is a non-negative whole number (an int or a numpy integer, never a
    bool: what numpy's generators take); else a :class:`ConfigError` ``"WHERE must be a non-negative
    whole number, got ..."``: the rule of every door (the sweep file's ``seed``, ``walkgen validate
    --seed``, ``walkgen.validate(seed=...)``)."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ConfigError(f"{where} must be a non-negative whole number, got {seed!r}")
    return int(seed)


def check_one_replay(perturbations, stabilized: bool, seed_given: bool, flags: bool = False) -> None:
    """Refuse what one replay's ``perturbations`` would not do: one that acts through the sensors on
    a replay without the stabilizer (nothing reads them), a ``seed`` given with nothing that draws at
    random. ``flags``: name the command line's flags rather than the API's keywords."""
    stabilizer, seed = ("--stabilizer", "--seed") if flags else ("stabilizer=True", "seed")
    for p in perturbations:
        if p.reads_sensors and not stabilized:
            raise ConfigError(f"perturbation {p.label()} acts on the sensors, which only the stabilizer reads (an "
                              f"open-loop replay reads none, and would be the same without it): add {stabilizer}")
    if seed_given and not any(p.draws() for p in perturbations):
        random = ", ".join(kind for kind, cls in KINDS.items() if cls.draws_at_random)
        idle = [p.label() for p in perturbations if p.draws_at_random]
        why = f" ({', '.join(idle)} draws nothing)" if idle else ""
        raise ConfigError(f"{seed} seeds what a perturbation draws at random ({random}), and none of this replay's "
                          f"does{why}: add one, or leave {seed} out")


def base_body(m) -> int:
    """The MuJoCo body of the robot's root joint (the trunk)."""
    return int(m.jnt_bodyid[0])


# ---------------------------------------------------------------------- in the loop
class PushForce:
    """A push as the simulation loop applies it: ``force`` [N] (world x, y, z) on ``body`` (MuJoCo
    id) in [t0, t1) [s], through ``xfrc_applied`` at the body's centre of mass."""

    def __init__(self, body: int, t0: float, t1: float, force: np.ndarray):
        self.body, self.t0, self.t1, self.force = body, t0, t1, force

    def apply(self, d, t: float) -> None:
        """Add the force to ``d.xfrc_applied`` if the simulation step that starts at ``t`` is in the
        window (:class:`~walkgen.validation.replay.ExternalForces` clears it before each step)."""
        if self.t0 - 1e-9 <= t < self.t1 - 1e-9:
            d.xfrc_applied[self.body, :3] += self.force


class Push(Perturbation):
    """A constant force ``impulse / duration`` on the base body (the trunk) for ``duration``
    (0.1 s), through MuJoCo's ``xfrc_applied`` at the body's centre of mass; a duration must be a
    whole number of simulation steps. ``direction`` forward (+x), backward, left (+y), right, or
    outward (to the side of the foot footstep ``step`` stands on in its single support: left
    while standing on the left foot) and inward (the other side); the sideways ones on 3D robots
    only. ``phase``: ``mid_single_support`` (the force is centred on the
    middle of the single support of footstep ``step``), ``start_double_support`` (it starts at
    the touchdown that ends the single support of footstep ``step``) or ``mid_double_support``
    (centred on the middle of the double support after that touchdown); the times come from the
    plan's phases (``plan.json``'s ``phases``). A push of I N·s changes the robot's momentum by I,
    its centre-of-mass velocity by I / total mass."""

    kind = "push"
    parameters = {"impulse": (_number(0.0, 1e4), None),
                  "direction": (_choice((*DIRECTIONS, *STANCE_DIRECTIONS)), None),
                  "phase": (_choice(PHASES), "mid_single_support"), "step": (_number(1, integer=True), 1),
                  "duration": (_number(0.0, 2.0, lo_open=True), PUSH_DURATION)}

    def check_for(self, planar, meta):
        if planar and self.params["direction"] not in ("forward", "backward"):
            raise ConfigError(f"push {self.params['direction']!r} on a planar robot: it walks in the x-z plane; "
                              f"use forward or backward")
        self.window(meta)

    def window(self, meta: dict | None) -> tuple[float, float]:
        """[t0, t1) [s] of the push in a plan whose ``plan.json`` is ``meta``."""
        phases = (meta or {}).get("phases") or []
        single = self._single(meta)
        dur = self.params["duration"]
        if self.params["phase"] == "mid_single_support":
            mid = 0.5 * (single["t0"] + single["t1"])
            return mid - dur / 2, mid + dur / 2
        if self.params["phase"] == "mid_double_support":
            double = next((ph for ph in phases if ph["kind"] == "double" and abs(ph["t0"] - single["t1"]) < 1e-9),
                          None)
            if double is None:
                raise ConfigError(f"push in mid double support after footstep {self.params['step']}: the plan's "
                                  f"phases have no double support starting at its touchdown (t = {single['t1']:.3f} s)")
            mid = 0.5 * (double["t0"] + double["t1"])
            return mid - dur / 2, mid + dur / 2
        return single["t1"], single["t1"] + dur

    def _single(self, meta: dict | None) -> dict:
        """The single support of footstep ``step`` among the plan's phases (``meta``), or a
        :class:`ConfigError` naming the footsteps the plan has."""
        phases = (meta or {}).get("phases") or []
        step = self.params["step"]
        single = next((ph for ph in phases if ph["kind"] == "single" and ph.get("step") == step), None)
        if single is None:
            steps = sorted(ph.get("step") for ph in phases if ph["kind"] == "single")
            raise ConfigError(f"push at footstep {step}: the plan's footsteps are "
                              f"{', '.join(map(str, steps)) or 'none (no phases in its plan.json)'}")
        return single

    def unit(self, meta: dict | None) -> tuple[float, float]:
        """The push's direction (x, y) in world axes: ``direction``'s, or for ``outward`` / ``inward``
        the side of the stance foot of footstep ``step``'s single support in the plan (``meta``)."""
        direction = self.params["direction"]
        if direction in DIRECTIONS:
            return DIRECTIONS[direction]
        side = 1.0 if (self._single(meta).get("stance") or ["left"])[0] == "left" else -1.0
        return 0.0, STANCE_DIRECTIONS[direction] * side

    def force_in(self, m, meta: dict | None) -> PushForce:
        """The push on MuJoCo model ``m`` with its times in the plan (``meta``): the force the loop
        applies. A duration that is not a whole number of ``m``'s steps is refused."""
        check_push_steps(self, float(m.opt.timestep))
        t0, t1 = self.window(meta)
        ux, uy = self.unit(meta)
        f = self.params["impulse"] / (t1 - t0)
        return PushForce(base_body(m), t0, t1, np.array([ux * f, uy * f, 0.0]))

    def join(self, loop, meta):
        loop.forces.add(self.force_in(loop.m, meta))


def check_push_steps(p: Perturbation, step: float) -> None:
    """Refuse a push whose ``duration`` is not a whole number of simulation steps ``step`` [s]:
    the force acts on whole steps, so it would deliver another impulse than asked (the sweep file's
    check and the replay's)."""
    if not whole_periods(p.params["duration"], step) or round(p.params["duration"] / step) < 1:
        raise ConfigError(f"push duration {p.params['duration']:g} s is not a whole number of simulation steps "
                          f"({step * 1e3:g} ms): the force acts on whole steps and would deliver another impulse "
                          f"than the {p.params['impulse']:g} N s asked; use a multiple of {step * 1e3:g} ms")


# ---------------------------------------------------------------------- model errors
class Mass(Perturbation):
    """Every link of ``group`` (``trunk``: the base body; ``legs``: every other body) has its mass
    and rotational inertia multiplied by ``scale`` (> 0)."""

    kind = "mass"
    parameters = {"group": (_choice(GROUPS), None), "scale": (_number(0.0, 10.0, lo_open=True), None)}

    def change_model(self, m, rr):
        trunk = base_body(m)
        bodies = [trunk] if self.params["group"] == "trunk" else [b for b in range(1, m.nbody) if b != trunk]
        for b in bodies:
            m.body_mass[b] *= self.params["scale"]
            m.body_inertia[b] *= self.params["scale"]


class ComOffset(Perturbation):
    """The trunk's centre of mass moved by (``x``, ``y``, ``z``) [m] in its body frame."""

    kind = "com_offset"
    parameters = {"x": (_number(-0.2, 0.2), 0.0), "y": (_number(-0.2, 0.2), 0.0), "z": (_number(-0.2, 0.2), 0.0)}

    def change_model(self, m, rr):
        a = self.params
        m.body_ipos[base_body(m)] += np.array([a["x"], a["y"], a["z"]])


class Friction(Perturbation):
    """The sliding friction coefficient ``mu`` of every geom (floor, treads, feet; MuJoCo takes the
    larger of a pair's)."""

    kind = "friction"
    parameters = {"mu": (_number(0.0, 5.0, lo_open=True), None)}

    def change_model(self, m, rr):
        m.geom_friction[:, 0] = self.params["mu"]


class JointFriction(Perturbation):
    """A dry friction loss ``torque`` [N m] at every actuated joint."""

    kind = "joint_friction"
    parameters = {"torque": (_number(0.0, 1e3), None)}

    def change_model(self, m, rr):
        m.dof_frictionloss[rr.actuated_dofs(m)] = self.params["torque"]


# ---------------------------------------------------------------------- unseen ground
def _footstep(kind: str, step: int, meta: dict | None) -> dict:
    """Footstep ``step`` (>= 1) of the plan's ``plan.json`` (``meta``)."""
    steps = [f for f in (meta or {}).get("footsteps") or [] if f.get("step", 0) >= 1]
    foot = [f for f in steps if f["step"] == step]
    if not foot:
        raise ConfigError(f"{kind} under footstep {step}: the plan's footsteps are "
                          f"{', '.join(str(f['step']) for f in steps) or 'none (no footsteps in its plan.json)'}")
    return foot[0]


class Bump(Perturbation):
    """Unseen ground, a box ``height`` [m] high, ``length`` x ``width`` [m], centred under footstep
    ``step`` (the planned footprint, turned with it) and added to the MuJoCo model only: the foot
    lands early on it."""

    kind = "bump"
    parameters = {"height": (_number(0.0, 0.1, lo_open=True), None), "step": (_number(1, integer=True), 1),
                  "length": (_number(0.0, 1.0, lo_open=True), 0.2), "width": (_number(0.0, 1.0, lo_open=True), 0.2)}

    def check_for(self, planar, meta):
        self.unseen_ground(meta, 0)

    def unseen_ground(self, meta, index):
        a = self.params
        f = _footstep(self.kind, a["step"], meta)
        return [Box(center=(f["x"], f["y"], f["z"] + a["height"] / 2),
                    half_size=(a["length"] / 2, a["width"] / 2, a["height"] / 2), yaw=f.get("yaw", 0.0),
                    name=f"bump{index}", steps=(a["step"],))]


#: [m] half extent of the boxes that frame a dip
DIP_EXTENT = 20.0


class Dip(Perturbation):
    """Unseen ground below the floor, a hole ``depth`` [m] deep, ``length`` x ``width`` [m],
    centred under footstep ``step`` (turned with it): the floor plane is lowered by ``depth`` and
    four boxes with their tops at z = 0 frame the hole, so the ground is where it was everywhere
    else and the foot lands late. Plans on flat ground only; one dip per replay."""

    kind = "dip"
    parameters = {"depth": (_number(0.0, 0.1, lo_open=True), None), "step": (_number(1, integer=True), 1),
                  "length": (_number(0.0, 1.0, lo_open=True), 0.3), "width": (_number(0.0, 1.0, lo_open=True), 0.2)}

    def check_for(self, planar, meta):
        self.unseen_ground(meta, 0)

    def check_among(self, perturbations):
        dips = [p for p in perturbations if isinstance(p, Dip)]
        if len(dips) > 1:
            raise ConfigError(f"{len(dips)} dips in one replay: the floor is lowered once; give one dip per replay")

    def unseen_ground(self, meta, index):
        a = self.params
        f = _footstep(self.kind, a["step"], meta)
        raised = [b for b in ((meta or {}).get("terrain") or {}).get("boxes") or [] if b.get("name") != "floor"]
        if raised or f["z"] != 0.0:
            raise ConfigError(f"dip under footstep {a['step']}: the plan walks on raised treads; a dip lowers "
                              f"the floor and needs a plan on flat ground")
        yaw = f.get("yaw", 0.0)
        L, W, E, depth = a["length"] / 2, a["width"] / 2, DIP_EXTENT, a["depth"]
        c, s = math.cos(yaw), math.sin(yaw)
        out = []
        # four boxes around the hole, in the footstep's frame: (centre x, centre y, half x, half y)
        for name, (x, y, hx, hy) in {"front": ((L + E) / 2, 0.0, (E - L) / 2, E),
                                     "back": (-(L + E) / 2, 0.0, (E - L) / 2, E),
                                     "left": (0.0, (W + E) / 2, L, (E - W) / 2),
                                     "right": (0.0, -(W + E) / 2, L, (E - W) / 2)}.items():
            out.append(Box(center=(f["x"] + c * x - s * y, f["y"] + s * x + c * y, -depth / 2),
                           half_size=(hx, hy, depth / 2), yaw=yaw, name=f"dip{index}_{name}", steps=()))
        return out

    def change_model(self, m, rr):
        floor = m.geom(rr.floor_geom).id
        m.geom_pos[floor, 2] = -self.params["depth"]
        m.geom_sameframe[floor] = 0  # else MuJoCo keeps the world frame and ignores geom_pos


# ---------------------------------------------------------------------- the controller's signals
class Delay(Perturbation):
    """The walking controller's commands (the plan's references and feed-forward, and the
    stabilizer's offsets) reach the joints ``time`` [s] late (the loop's
    :class:`~walkgen.validation.replay.CommandQueue`; several delays add up); the joint servo's own
    PD on the encoders runs in the drives and is not delayed."""

    kind = "delay"
    parameters = {"time": (_number(0.0, 0.05), None)}

    def join(self, loop, meta):
        loop.command_delay += self.params["time"]


class SensorNoise(Perturbation):
    """The robot's own sensors (its ``[sensors]`` models, :mod:`walkgen.models.sensors`) with every
    noise, bias and resolution times ``scale`` (1: the robot's default sensors; 0: perfect
    readings, as without the perturbation), which the state estimator and so the stabilizer read
    (:mod:`walkgen.validation.sensors`, :mod:`walkgen.validation.estimator`); the noise is drawn
    from a generator seeded by the replay's ``seed`` (the sweep file's): the same seed, the same
    noise; at scale 0 nothing is drawn. Several in one replay: the largest scale. An open-loop
    replay reads no sensor: one replay refuses it without the stabilizer
    (:func:`check_one_replay`), a sweep without stabilized trials refuses it, and a sweep with
    both runs it on its stabilized trials only (:mod:`walkgen.validation.sweep`)."""

    kind = "sensor_noise"
    parameters = {"scale": (_number(0.0, 100.0), 1.0)}
    reads_sensors = True
    draws_at_random = True

    def draws(self) -> bool:
        return self.params["scale"] > 0  # scale 0: perfect sensors, no draw

    def join(self, loop, meta):
        loop.sensor_noise = max(loop.sensor_noise, self.params["scale"])


# ---------------------------------------------------------------------- the ground and the drives
class FloorTilt(Perturbation):
    """The floor plane turned about the world origin (where the walk starts) by ``pitch`` degrees
    (> 0: uphill in +x) and ``roll`` degrees (> 0: rising towards +y; 3D robots only); the plan
    still expects level ground, and the treads of a plan on stairs are not tilted."""

    kind = "floor_tilt"
    parameters = {"pitch": (_number(-10.0, 10.0), 0.0), "roll": (_number(-10.0, 10.0), 0.0)}

    def check_for(self, planar, meta):
        if planar and self.params["roll"] != 0.0:
            raise ConfigError("floor_tilt roll on a planar robot: it walks in the x-z plane; tilt its pitch")

    def change_model(self, m, rr):
        floor = m.geom(rr.floor_geom).id
        m.geom_quat[floor] = floor_quaternion(self.params["pitch"], self.params["roll"])
        m.geom_sameframe[floor] = 0  # else MuJoCo keeps the world frame and ignores geom_quat


class TorqueLimit(Perturbation):
    """The actuators saturate at ``scale`` times the URDF effort limits (robots whose URDF has
    them)."""

    kind = "torque_limit"
    parameters = {"scale": (_number(0.0, 10.0, lo_open=True), 1.0)}

    def change_model(self, m, rr):
        limits = rr.effort_limits
        if limits is None or not np.all(np.isfinite(limits)):
            raise ConfigError(f"torque_limit: robot {rr.name!r} has no effort limit for every actuated joint")
        act = rr.actuator_ids(m)
        m.actuator_forcelimited[act] = 1
        m.actuator_forcerange[act] = np.column_stack([-limits, limits]) * self.params["scale"]


# ---------------------------------------------------------------------- all of a replay's perturbations
def ground_boxes(perturbations, meta: dict | None) -> list:
    """The unseen ground boxes of ``perturbations`` under the footsteps of the plan's ``plan.json``
    (``meta``), after checking that they can be combined."""
    for p in perturbations:
        p.check_among(perturbations)
    out, index = [], 0
    for p in perturbations:
        boxes = p.unseen_ground(meta, index)
        index += bool(boxes)
        out.extend(boxes)
    return out


def apply_to_model(m, perturbations, rr) -> None:
    """Change ``m`` in place for every perturbation (:meth:`Perturbation.change_model`).

    ``rr``: the :class:`~walkgen.validation.robots.ReplayRobot` (actuated joints, effort limits).
    """
    for p in perturbations:
        p.change_model(m, rr)


def floor_quaternion(pitch_deg: float, roll_deg: float) -> np.ndarray:
    """(w, x, y, z) of the floor: a turn about world x by ``roll``, then about y by ``-pitch``
    (so that a positive pitch rises along +x)."""
    p, r = math.radians(-pitch_deg) / 2, math.radians(roll_deg) / 2
    qy = np.array([0.0, math.sin(p), 0.0, math.cos(p)])  # (x, y, z, w)
    qx = np.array([math.sin(r), 0.0, 0.0, math.cos(r)])
    return xyzw_to_wxyz(quaternion_product(qy, qx))
