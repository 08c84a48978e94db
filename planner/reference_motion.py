"""A plan as reference motion for learning: named arrays at a chosen rate, in a ``.npz`` file
that numpy alone loads (``docs/dataset.md``).

:func:`reference_motion` takes every ``stride``-th sample of a :class:`~walkgen.planner.Plan`
(:func:`output_stride`: the output period must be a whole number of the plan's sample periods)
and gives the arrays of :data:`ARRAYS`: time, the configuration and velocity in Pinocchio's
convention and by joint name, the base pose and twist in the world frame, each foot's contact and
its contact phase, the desired and planned ZMP, the centre of mass and the velocity command in
force. Every row is a row of the plan: no value is interpolated, so the multibody ZMP is exact at
every output time as at every plan sample.

**Why no interpolation.** A rate whose period is not a whole number of plan samples is refused
(:class:`~walkgen.errors.ConfigError` naming the nearest rates that are, and a sample period
that would give the rate asked for). Interpolated configurations (on the manifold,
``pin.interpolate``) would be motions the planner never made: their ZMP is not the planned one
and their velocities would have to be made up as well. Planning at a sample period that divides
the output period costs nothing more.

**Base pose and twist** come from Pinocchio for any root (:mod:`walkgen.models.root`): the
placement of the root's last joint (``data.oMi``; the free flyer, or the planar chain's pitch
joint, whose origin is at (x, 0, z)) and its velocity in ``LOCAL_WORLD_ALIGNED`` axes: the
linear velocity of that origin and the angular velocity, both in world axes. Quaternions are
(x, y, z, w), Pinocchio's order, made continuous in sign along the motion.

**Contact phase** (per foot, from the plan's footstep records, ``plan.meta["footsteps"]``): the
fraction of the foot's current interval elapsed, 0 at its start, 1 at its end, where a foot's
intervals alternate between contact (from the start, or a touchdown, to the next lift-off, or the
end) and swing (from lift-off to touchdown). With ``contact`` it says where in the gait the
foot is. A lift-off or touchdown instant is in contact (the planner's convention,
:meth:`~walkgen.planner.gait.GaitReference.in_contact`).

**The file** (:func:`npz_bytes`): an uncompressed-format ``.npz`` (a zip of ``.npy`` arrays,
deflated), every entry dated 1980-01-01, so that the same arrays give the same bytes and a
file's SHA-256 names its content. ``header`` is a JSON text: the format and its version, the
robot, the rate, and each array's shape, units and meaning.
"""

from __future__ import annotations

import io
import json
import math
import zipfile

import numpy as np
import pinocchio as pin

from walkgen.errors import ConfigError
from walkgen.geometry import continuous_quaternions, matrix_quaternion
from walkgen.inputs import finite_number
from walkgen.planner.walk import whole_periods

FORMAT = "walkgen reference motion"
FORMAT_VERSION = 1
FEET = ("left", "right")
#: the arrays of a reference motion file: name -> (shape, units, meaning); T output times, nq / nv
#: the configuration's / velocity's size, nj the joints after the root
ARRAYS = {
    "t": ("(T,)", "s", "time of each row, from the plan's start (standing) at t = 0"),
    "q": ("(T, nq)", "m, rad, -", "Pinocchio configuration, in the order of coordinate_names (a free flyer's "
          "quaternion x, y, z, w)"),
    "v": ("(T, nv)", "m/s, rad/s", "Pinocchio velocity (a free flyer's linear and angular velocity in the base "
          "frame, then the joints): central differences of q on the configuration manifold, as the plan's"),
    "coordinate_names": ("(nq,)", "-", "names of the configuration's coordinates (plan.csv's columns)"),
    "joint_names": ("(nj,)", "-", "the joints after the root, in q order"),
    "joint_positions": ("(T, nj)", "rad (m for a prismatic joint)", "joint positions, joint_names' order"),
    "joint_velocities": ("(T, nj)", "rad/s (m/s)", "joint velocities, joint_names' order"),
    "base_position": ("(T, 3)", "m", "base (root joint) origin in the world: x forward, y left, z up"),
    "base_quaternion": ("(T, 4)", "-", "base orientation in the world, (x, y, z, w), continuous in sign"),
    "base_linear_velocity": ("(T, 3)", "m/s", "velocity of the base origin, world axes"),
    "base_angular_velocity": ("(T, 3)", "rad/s", "angular velocity of the base, world axes"),
    "feet": ("(2,)", "-", "the feet of the contact columns: left, right"),
    "contact": ("(T, 2)", "bool", "the foot is planned on the ground (not swinging)"),
    "contact_phase": ("(T, 2)", "-", "fraction [0, 1] of the foot's current contact or swing interval elapsed"),
    "zmp_ref": ("(T, 2)", "m", "desired ZMP x, y (y = 0 for a planar robot)"),
    "zmp": ("(T, 2)", "m", "the plan's multibody ZMP x, y (equal to zmp_ref to the planner's tolerance)"),
    "com": ("(T, 3)", "m", "centre of mass x, y, z"),
    "command": ("(T, 3)", "m/s, m/s, rad/s", "the velocity command in force (vx, vy, wz); zero before the "
                "commands start (stand_before) and after they end"),
}


# ---------------------------------------------------------------------- the rate
def output_stride(rate, sample_period: float, walk=None) -> int:
    """How many plan samples one output period spans, for an output ``rate`` [Hz] and the plan's
    ``sample_period`` [s]; :class:`~walkgen.errors.ConfigError` when ``1 / rate`` is not a whole
    number of sample periods, naming the nearest rates that are and (given the ``walk``, whose
    phase durations a sample period must divide) a sample period that keeps ``rate``."""
    if not finite_number(rate) or rate <= 0:
        raise ConfigError(f"rate must be a positive number [Hz], got {rate!r}")
    plan_rate = 1.0 / sample_period
    ratio = plan_rate / rate
    stride = round(ratio)
    if stride >= 1 and abs(ratio - stride) <= 1e-9 * ratio:
        return int(stride)
    near = sorted({k for k in (math.floor(ratio), math.ceil(ratio)) if k >= 1})
    options = " and ".join(f"{plan_rate / k:.6g} Hz (every {_nth(k)})" for k in near)
    why = (f"above the plans' sample rate ({plan_rate:.6g} Hz)" if ratio < 1 else
           f"its period, {1e3 / rate:.6g} ms, is {ratio:.4g} of the plans' {sample_period * 1e3:g} ms samples")
    text = (f"rate = {rate:g} Hz: {why}; each output row is a plan sample (nothing is interpolated), so the "
            f"rate must divide {plan_rate:.6g} Hz: the nearest {'is' if len(near) == 1 else 'are'} {options}")
    period = _sample_period_for(rate, sample_period, walk) if walk is not None else None
    if period is not None:
        text += f", or plan at [walk] sample_period = {period!r} s ({1 / period:.6g} Hz) to keep {rate:g} Hz"
    raise ConfigError(text)


def _nth(k: int) -> str:
    """``sample``, ``2nd sample``, ..."""
    return "sample" if k == 1 else f"{ {2: '2nd', 3: '3rd'}.get(k, f'{k}th')} sample"


def _sample_period_for(rate: float, current: float, walk) -> float | None:
    """The sample period closest to ``current`` that divides both ``1 / rate`` (into at most 40)
    and the walk's phase durations (single and double support, the stands); None if none does."""
    durations = [walk.single_support, walk.double_support, walk.stand_before, walk.stand_after]
    for k in sorted(range(1, 41), key=lambda k: abs(1 / (rate * k) - current)):
        h = 1.0 / (rate * k)
        if all(whole_periods(d, h) for d in durations):
            return float(f"{h:.12g}")
    return None


# ---------------------------------------------------------------------- the arrays
def check_joints(robot) -> None:
    """Refuse a robot whose joints after the root have more position coordinates than velocities
    (a continuous joint's cos, sin): ``joint_positions`` would not be one value per joint."""
    model, root = robot.model, robot.root
    odd = [model.names[j] for j in range(1 + root.n_joints, model.njoints) if model.nqs[j] != model.nvs[j]]
    if odd:
        raise ConfigError(f"robot {robot.name!r}: joint{'s' if len(odd) > 1 else ''} {', '.join(odd)} "
                          f"{'have' if len(odd) > 1 else 'has'} more position coordinates than velocities "
                          f"(continuous joints): a reference motion gives one position per joint")


def reference_motion(plan, robot, stride: int, schedule=None) -> dict:
    """The arrays of :data:`ARRAYS` at every ``stride``-th sample of ``plan`` (a
    :class:`~walkgen.planner.Plan` of ``robot``), from t = 0; ``schedule``: the walk's
    :class:`~walkgen.planner.commands.CommandSchedule` (None: no command)."""
    check_joints(robot)
    index = np.arange(0, plan.t.size, stride)
    t, q, v = plan.t[index], plan.q[index], plan.v[index]
    root = robot.root
    model, data = robot.model, robot.model.createData()
    base = root.n_joints  # the root's last joint: its placement is the base pose
    position, linear, angular = np.empty((t.size, 3)), np.empty((t.size, 3)), np.empty((t.size, 3))
    rotation = np.empty((t.size, 3, 3))
    for k in range(t.size):
        pin.forwardKinematics(model, data, q[k], v[k])
        M = data.oMi[base]
        position[k], rotation[k] = M.translation, M.rotation
        twist = pin.getVelocity(model, data, base, pin.LOCAL_WORLD_ALIGNED)
        linear[k], angular[k] = twist.linear, twist.angular
    walk = plan.meta["walk"]
    return {
        "t": t, "q": q, "v": v,
        "coordinate_names": np.array(plan.coordinate_names),
        "joint_names": np.array(plan.coordinate_names[root.nq:]),
        "joint_positions": q[:, root.nq:], "joint_velocities": v[:, root.nv:],
        "base_position": position, "base_quaternion": continuous_quaternions(matrix_quaternion(rotation)),
        "base_linear_velocity": linear, "base_angular_velocity": angular,
        "feet": np.array(FEET),
        "contact": plan.contact[index].astype(bool),
        "contact_phase": contact_phase(plan.meta["footsteps"], t, float(plan.t[-1])),
        "zmp_ref": plan.zmp_ref[index, :2], "zmp": plan.zmp[index, :2], "com": plan.com[index],
        "command": command_in_force(schedule, t - walk["stand_before"]),
    }


def contact_phase(footsteps: list, t: np.ndarray, end: float) -> np.ndarray:
    """(T, 2) each foot's contact phase (module docstring) from plan.json's footstep records
    (``lift_off_s``, ``touch_down_s`` of each footstep after the standing ones) on [0, ``end``]."""
    out = np.empty((t.size, len(FEET)))
    for i, foot in enumerate(FEET):
        swings = sorted((f["lift_off_s"], f["touch_down_s"]) for f in footsteps if f["step"] > 0 and f["foot"] == foot)
        # interval k: contact for even k ([0, lift 1], [touch 1, lift 2], ...), swing for odd k
        bounds = np.array([0.0, *(x for s in swings for x in s), end])
        k = np.clip(np.searchsorted(bounds, t + 1e-9, side="right") - 1, 0, bounds.size - 2)
        lift_off = (k % 2 == 1) & (np.abs(t - bounds[k]) <= 1e-9)  # in contact still: its interval's end
        k = np.where(lift_off, k - 1, k)
        lo, hi = bounds[k], bounds[k + 1]
        out[:, i] = np.clip((t - lo) / np.maximum(hi - lo, 1e-12), 0.0, 1.0)
    return out


def command_in_force(schedule, t: np.ndarray) -> np.ndarray:
    """(T, 3) the command (vx, vy, wz) in force at command times ``t`` [s] (the walk's clock less
    ``stand_before``): zero before 0, at and after the schedule's ``duration``, and without one."""
    out = np.zeros((t.size, 3))
    if schedule is None:
        return out
    starts = np.array([c.t for c in schedule.commands])
    values = np.array([[c.vx, c.vy, c.wz] for c in schedule.commands])
    k = np.searchsorted(starts, t + 1e-9, side="right") - 1
    live = (t >= -1e-9) & (t < schedule.duration - 1e-9)
    out[live] = values[k[live]]
    return out


# ---------------------------------------------------------------------- the file
def header(arrays: dict, robot: dict, rate: float, sample_period: float, stride: int,
           extra: dict | None = None) -> dict:
    """The ``header`` JSON of a file of ``arrays``: format, version, robot, rates, every array's
    shape (as stored), units and meaning."""
    return {"format": FORMAT, "version": FORMAT_VERSION, "robot": robot, "rate_hz": rate,
            "plan_sample_period_s": sample_period, "stride": stride, "quaternion_order": "x, y, z, w",
            **(extra or {}),
            "arrays": {name: {"shape": list(np.shape(arrays[name])), "dtype": str(np.asarray(arrays[name]).dtype),
                              "units": ARRAYS[name][1], "meaning": ARRAYS[name][2]} for name in arrays}}


def npz_bytes(arrays: dict, head: dict) -> bytes:
    """The ``.npz`` file of ``arrays`` and ``header`` (a JSON text), byte for byte the same for the
    same arrays (module docstring); ``np.load(path)`` reads it, no pickle needed."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, value in {"header": np.array(json.dumps(head, sort_keys=True)), **arrays}.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()
