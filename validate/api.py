"""Validate a plan: read it, replay it in MuJoCo, judge the replay.

Entry points: :func:`validate_plan_file` (a ``plan.csv``) and :func:`validate_plan_table`
(a :class:`~walkgen.planner.plan.PlanTable` in memory, e.g. a plan a test has modified). Both raise
:class:`~walkgen.errors.PlanFileError` for a plan that cannot be replayed (missing file,
missing columns, non-uniform time, a plan of another robot than ``options.robot``) and return a
:class:`~walkgen.validation.result.ValidationResult` otherwise, whether the robot walked or fell.

The robot is ``options.robot`` (a name or a robot file), or, when None, the one the plan's
``plan.json`` names (``table.meta``; :func:`walkgen.validation.robots.replay_robot_for`). A table
that names none and is given none is refused: nothing is guessed from its columns.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.ndimage import uniform_filter1d

from walkgen.errors import ConfigError, JointLimitError, PlanFileError
from walkgen.inputs import describe
from walkgen.models.terrain import tread_boxes
from walkgen.planner.evaluate import motion_zmp, with_motion_zmp
from walkgen.planner.feasibility import check_joint_limits
from walkgen.planner.plan import PlanTable, check_unit_quaternions, read_plan_csv
from walkgen.planner.replan import check_replannable
from walkgen.planner.terrain import ground_height
from walkgen.validation.commanded import CommandedReplanning, CommandSource
from walkgen.validation.metrics import compute_metrics
from walkgen.validation.options import ReplayOptions
from walkgen.validation.perturbations import apply_to_model, checked_seed, ground_boxes
from walkgen.validation.reference import build_reference
from walkgen.validation.replanning import ReplanningControl, tracked_metrics
from walkgen.validation.replay import simulate
from walkgen.validation.result import ValidationResult, tracked_columns
from walkgen.validation.robots import SIDE_ORDER, replay_robot_for


def validate_plan_file(path: str | Path, options: ReplayOptions | None = None,
                       progress: Callable[[str], None] | None = None) -> ValidationResult:
    """Read ``path`` (every required column, uniform time; see
    :func:`walkgen.planner.plan.read_plan_csv`) and validate it."""
    return validate_plan_table(read_plan_csv(path), options, progress)


def validate_plan_table(table: PlanTable, options: ReplayOptions | None = None,
                        progress: Callable[[str], None] | None = None, perturbations=(),
                        seed: int = 0) -> ValidationResult:
    """Replay ``table`` in MuJoCo and judge it.

    ``table.columns`` needs ``t``, the robot's coordinates (planar: the nine of
    :data:`~walkgen.planner.plan.PLANAR_REQUIRED`; a robot read from a URDF: base pose and every joint by URDF name) and
    the planned ZMP (``zmp_x``; 3D also ``zmp_y``); ``t`` uniform with any period.
    ``table.path`` is only used as the default output folder of :meth:`ValidationResult.write`.
    ``perturbations``: :class:`~walkgen.validation.perturbations.Perturbation` s applied to the
    MuJoCo model after the reference (and its feed-forward) is built on the nominal one, and pushes
    during the replay; they are recorded in the result's options. ``seed`` seeds what is drawn at
    random (the ``sensor_noise`` perturbation's noise): the same seed, the same replay.
    """
    if progress is not None and not callable(progress):  # (an array: no truth value; a number: not callable)
        raise ConfigError(f"validate: progress is a function of one message (e.g. print), got {describe(progress)}")
    options = options or ReplayOptions()
    progress = progress or (lambda msg: None)
    seed = checked_seed(seed, "seed")
    _check_time(table)
    rr = replay_robot_for(table, options.robot)
    _check_finite(table, ("t", *rr.coordinate_names))
    given = table
    table = with_motion_zmp(table, rr.robot)
    if table is not given:
        progress("note: the plan has no ZMP columns: its ZMP is computed from its motion (eq. (2)), and the CoP is "
                 "judged against it")
    _check_finite(table, rr.zmp_columns)
    check_unit_quaternions(table, rr.root.quaternion_columns)
    if table.meta is None and table.t[0] > 0:  # a replan's plan.csv alone: its first velocity is in its plan.json
        progress(f"warning: the plan starts at t = {table.t[0]:.3f} s and has no plan.json beside it: if it is a "
                 f"replan of a walk under way, its first velocity is recorded there (replan.previous_node), and "
                 f"without it the replay starts the plan from rest")
    opts = options.resolved(rr.robot)
    if opts.replan:  # before any model is built: a plan without the walk it follows cannot be replanned
        check_replannable(table)
    commands = None
    if opts.commands is not None:  # checked before any model is built or replay run

        commands = CommandSource.of(opts.commands, table, rr.robot)
    h = table.dt
    substeps = int(np.ceil(h / opts.timestep - 1e-9))
    if opts.stabilizer is not None:  # the sensors the stabilizer reads, at this replay's step
        check_sensor_timing(rr.robot, h / substeps)
    start = time.perf_counter()
    terrain = plan_terrain(table)
    for p in perturbations:
        p.check_for(rr.planar, table.meta)
    unseen = ground_boxes(perturbations, table.meta)  # in the MuJoCo model only, not in the reference
    saturation = effort_limits_in_force(rr, opts.torque_limits)
    model = rr.load_model(opts.contact, timestep=h / substeps, armature=opts.armature, terrain=[*terrain, *unseen],
                          effort_limits=saturation)
    ref = build_reference(table, rr, model, opts.contact_height, terrain)
    beyond = plan_beyond_joint_limits(ref, rr)
    if beyond:
        progress(f"warning: {beyond}")
    sunk = plan_soles_in_ground(ref)
    if sunk:
        progress(f"warning: {sunk}")
    zmp_check = plan_zmp_check(table, rr)
    for warning in zmp_check.pop("warnings"):
        progress(f"warning: {warning}")
    over = feedforward_over_limits(ref, rr)
    if over:
        progress("warning: the plan's feed-forward torque exceeds the effort limit of "
                 + ", ".join(f"{j} ({r:.2f}x)" for j, r in over.items())
                 + ("; the drives saturate there" if saturation else ""))
    controller = None
    if opts.replan:  # the replanned references are built on the nominal model, as the first one is
        kwargs = {"budget": opts.replan_budget, "state_source": opts.replan_state}
        if commands is not None:
            controller = CommandedReplanning(table, copy.deepcopy(model), commands, **kwargs)
        else:
            controller = ReplanningControl(table, copy.deepcopy(model), **kwargs)
    apply_to_model(model, perturbations, rr)
    gains = f"kp {opts.kp:g}, kd {opts.kd:g}" if opts.kp is not None and opts.kd is not None \
        else "per-joint gains"
    progress(f"replaying {table.t.size} samples of {rr.name} ({ref.t[-1] - ref.t[0]:.2f} s at {h * 1e3:g} ms) "
             f"in MuJoCo, step {h / substeps * 1e3:g} ms, "
             f"{'PD + feed-forward' if opts.feedforward else 'PD alone'} ({gains})"
             f"{', with the stabilizer' if opts.stabilizer is not None else ''}"
             f"{', replanning' if opts.replan else ''} ...")
    sim = simulate(ref, model, opts, progress, perturbations=perturbations, meta=table.meta, seed=seed,
                   controller=controller)
    on_tracked = None if controller is None else compute_metrics(controller.ref, sim, saturation)
    # commands in the loop change the walk on purpose: it is judged against the plans it tracked
    metrics = on_tracked if opts.commands is not None else compute_metrics(ref, sim, saturation)
    if controller is not None:  # the walk replanned: its figures of merit against the plan it tracked too
        metrics["against_tracked_plan"] = tracked_metrics(controller, on_tracked)
    metrics["total_time_s"] = time.perf_counter() - start
    metrics["plan_beyond_joint_limits"] = beyond  # a plan made elsewhere can be: never a success then
    metrics["plan_soles_in_ground"] = sunk  # likewise
    metrics["plan_zmp_from_motion"] = table is not given  # it had no ZMP columns
    metrics.update(zmp_check)
    fall = sim.fall
    options_out = opts.to_dict(rr.robot)
    if perturbations:
        options_out["perturbations"] = [p.to_dict() for p in perturbations]
        options_out["seed"] = int(seed)
    if opts.commands is not None:  # the schedule in force (its duration resolved) and the walked path against it
        options_out["commands"] = {**opts.commands, **controller.source.schedule.to_dict()}
        metrics.update(controller.source.path_metrics(sim, rr.coordinate_names, controller.command_changes()))
    options_out["effort_limits_Nm"] = saturation  # the actuators that saturated at these [N m]
    options_out["gains"] = {j: {"kp": float(p), "kd": float(d)} for j, p, d in zip(sim.actuated, sim.kp, sim.kd)}
    return ValidationResult(
        walked=fall is None,
        fall_time=None if fall is None else float(fall.time),
        fall_reason=None if fall is None else fall.reason,
        fall_message=None if fall is None else fall.message,
        metrics=metrics, sim=sim, options=options_out,
        plan={"path": str(table.path), "in_memory": table.in_memory, "sha256": table.sha256, "robot": rr.name,
              "robot_file": rr.robot.file, "planar": rr.planar,
              "samples": int(table.t.size), "sample_period_s": h,
              "duration_s": float(table.t[-1] - table.t[0])},
        torque_groups=dict(rr.torque_groups),
        replans=None if controller is None else controller.replans(),
        command_changes=getattr(controller, "command_changes", lambda: None)(),
        tracked=None if controller is None or not controller.took_effect() else
        tracked_columns(controller.ref, rr.coordinate_names, rr.planar))


def check_sensor_timing(robot, step: float, where: str = "") -> None:
    """Refuse a robot whose ``[sensors]`` a replay at simulation step ``step`` [s] cannot simulate
    as given (:meth:`~walkgen.models.sensors.SensorModels.timing_problem`): a :class:`ConfigError`
    naming the robot, the sensor, its rate or latency, the step and the fix (``where``: a prefix)."""
    problem = robot.sensors.timing_problem(step)
    if problem is not None:
        raise ConfigError(f"{where}robot {robot.label}: {problem}")


def effort_limits_in_force(rr, torque_limits: bool | None) -> dict:
    """joint -> effort limit [N m] at which the replay saturates each actuator
    (:attr:`ReplayOptions.torque_limits`): the robot's finite limits (None), none (False), or
    every actuated joint's (True: :class:`~walkgen.errors.ConfigError` naming the joints that have
    none, since the option could not act on them)."""
    if torque_limits is False:
        return {}
    limits = rr.saturation()
    missing = [j for j in rr.actuated if j not in limits]
    if torque_limits is True and missing:
        raise ConfigError(f"torque_limits = true, but robot {rr.name!r} has no effort limit for "
                          f"{', '.join(missing[:6])}{' …' if len(missing) > 6 else ''} ({len(missing)} joints): "
                          f"give them an effort in the robot file's [[replay.gains]] or leave torque_limits unset")
    return limits


#: [m] a plan whose ZMP columns disagree by more than this, with the ZMP of its own motion or with each
#: other, is warned about (walkgen's plans: 1e-10 m)
ZMP_COLUMN_TOL = 0.005
#: [s] the ZMP recomputed from the motion is compared with the columns averaged over this window: the
#: rounding of a plan's numbers, differentiated twice, is noise (walkgen's plans written with 6 decimals:
#: 4.7-6.7 mm at a sample, 0.5-2.3 mm averaged over 50 ms; with 5 decimals Talos's is 18 mm, and such
#: a plan does not replay as planned)
ZMP_CHECK_WINDOW = 0.05


def plan_zmp_check(table: PlanTable, rr) -> dict:
    """The plan's ZMP columns against its motion: the largest distance [m] of ``zmp_x`` (3D: and
    ``zmp_y``), averaged over :data:`ZMP_CHECK_WINDOW`, from the multibody ZMP recomputed from the
    plan's configurations (:func:`~walkgen.planner.evaluate.motion_zmp`; the first and last two
    samples left out, where a plan that does
    not start or end at rest differs by its first velocity), and of the desired ZMP (``zmp_ref_*``)
    from the planned one; ``warnings`` for those past :data:`ZMP_COLUMN_TOL`. The replay compares
    the CoP with these columns: a plan whose columns are not its motion's ZMP is judged against them."""
    axes = rr.root.horizontal
    planned = np.column_stack([table.columns[f"zmp_{a}"] for a in axes])
    motion = motion_zmp(table, rr.robot)[:, :len(axes)]
    inner = slice(2, -2) if len(table.t) > 6 else slice(None)
    window = max(1, int(round(ZMP_CHECK_WINDOW / table.dt)))
    apart = uniform_filter1d(planned[inner] - motion[inner], window, axis=0, mode="nearest")
    off_motion = float(np.max(np.abs(apart)))
    out = {"plan_zmp_column_off_motion_m": off_motion, "warnings": []}
    if off_motion > ZMP_COLUMN_TOL:
        k = int(np.argmax(np.max(np.abs(apart), axis=1))) + (inner.start or 0)
        out["warnings"].append(f"the plan's ZMP columns are up to {off_motion * 1e3:.0f} mm from the ZMP of its own "
                               f"motion (at t = {table.t[k]:.3f} s): the CoP is judged against the columns")
    if all(f"zmp_ref_{a}" in table.columns for a in axes):
        desired = np.column_stack([table.columns[f"zmp_ref_{a}"] for a in axes])
        apart = float(np.max(np.abs(desired - planned)))
        out["plan_zmp_planned_off_desired_m"] = apart
        if apart > ZMP_COLUMN_TOL:
            out["warnings"].append(f"the plan's desired ZMP (zmp_ref_*) is up to {apart * 1e3:.0f} mm from its planned "
                                   f"ZMP (zmp_*): the plan does not follow its own desired ZMP")
    return out


#: [rad, rad/s] what a plan made elsewhere may pass a joint limit by unnoticed: the rounding of a joint
#: held at its limit (Talos's grippers are at theirs in half_sitting), not a motion the robot cannot make
PLAN_LIMIT_TOL = 1e-4


def plan_beyond_joint_limits(ref, rr) -> str | None:
    """What the plan itself asks beyond the robot's joint limits (position, or velocity by finite
    differences; the first joint furthest beyond, when and by how much), or None. walkgen's own plans
    never are (the planner refuses them); a plan made elsewhere can be, and is then not a success."""
    try:
        check_joint_limits(rr.robot, ref.t, ref.q, ref.v, margin=0.0)
    except JointLimitError as exc:
        if exc.excess < PLAN_LIMIT_TOL:  # a joint held at its limit, written with a few decimals
            return None
        return str(exc).split("; the robot cannot walk it")[0]
    return None


#: [m] how far a plan made elsewhere may put a sole below the ground under it unnoticed: MuJoCo's soft
#: contact gives about a millimetre; walkgen's own plans put a stance sole on its tread to 1e-15 m
SOLE_IN_GROUND_TOL = 0.002


def plan_soles_in_ground(ref) -> str | None:
    """Where the plan itself puts a sole below the ground under it (the floor, or the tread its
    ``plan.json`` records) by more than :data:`SOLE_IN_GROUND_TOL`: the sole deepest in, when and
    by how much, and for how long; or None. The replay cannot follow such a plan (the ground holds
    the foot up, the base rides higher than planned), so it is not a success; walkgen's own plans
    never are (their stance soles are on their treads, their swings above them)."""
    ground = np.column_stack([ground_height(ref.sole[:, i, :2], ref.terrain) for i in range(2)])
    depth = ground - ref.sole[:, :, 2]  # (T, 2) [m], > 0 below the ground
    k, i = np.unravel_index(int(np.argmax(depth)), depth.shape)
    if not depth[k, i] > SOLE_IN_GROUND_TOL:
        return None
    below = depth[:, i] > SOLE_IN_GROUND_TOL
    first = int(np.argmax(below))
    return (f"the plan puts the {SIDE_ORDER[i]} sole {depth[k, i] * 1e3:.1f} mm into the ground at "
            f"t = {ref.t[k]:.3f} s "
            f"(more than {SOLE_IN_GROUND_TOL * 1e3:g} mm from t = {ref.t[first]:.3f} s, for "
            f"{np.count_nonzero(below) * ref.dt:.2f} s of the plan): the ground holds the foot up, the robot cannot "
            f"walk it as planned")


def feedforward_over_limits(ref, rr) -> dict:
    """joint -> the feed-forward torque's peak magnitude over the effort limit, for the joints
    whose planned feed-forward exceeds its limit (the drives could not follow the plan even
    undisturbed)."""
    if rr.effort_limits is None:
        return {}
    ratio = np.max(np.abs(ref.tau_ff), axis=0) / rr.effort_limits
    return {j: float(r) for j, r in zip(rr.actuated, ratio) if r > 1.0}


def plan_terrain(table: PlanTable) -> list:
    """The tread boxes of the plan's terrain, from the ``plan.json`` beside it (``table.meta``).

    A plan on flat ground needs none. A plan off flat ground (a ``zmp_ref_z`` column that is not
    zero) without a ``plan.json`` recording its terrain cannot be replayed on the ground it was
    planned for: :class:`PlanFileError`.
    """
    meta = table.meta or {}
    boxes = (meta.get("terrain") or {}).get("boxes")
    plane = table.columns.get("zmp_ref_z")
    off_flat = plane is not None and bool(np.any(np.asarray(plane) != 0.0))
    if boxes is None:
        if off_flat:
            why = "there is no plan.json beside it" if table.meta is None else "its plan.json records no terrain"
            raise PlanFileError(f"plan {table.path!r} walks off flat ground (its zmp_ref_z column is not zero) "
                                f"but {why} to say where the treads are; replay it from the folder the planner "
                                f"wrote, with its plan.json")
        return []
    try:
        return tread_boxes(boxes)
    except (KeyError, TypeError, ValueError) as exc:
        raise PlanFileError(f"the terrain in the plan.json beside {table.path!r} is malformed: {exc}") from None


def _check_time(table: PlanTable) -> None:
    if "t" not in table.columns:
        raise PlanFileError(f"plan {table.path!r} is missing column t")
    t = np.asarray(table.t, dtype=float)
    if t.size < 3:
        raise PlanFileError(f"plan {table.path!r} has {t.size} samples; at least 3 are needed")
    dt = np.diff(t)
    if np.any(dt <= 0) or np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean() + 1e-9:
        raise PlanFileError(f"plan {table.path!r}: time is not uniformly sampled")


def _check_finite(table: PlanTable, names: tuple) -> None:
    for name in names:
        if not np.all(np.isfinite(table.columns[name])):
            raise PlanFileError(f"plan {table.path!r} has non-finite values in column {name!r}")
