"""Validate a plan: read it, replay it in MuJoCo, judge the replay.

Entry points: :func:`validate_plan_file` (a ``plan.csv``) and :func:`validate_plan_table`
(a :class:`~planner.plan.PlanTable` in memory, e.g. a plan a test has modified). Both raise
:class:`~walkgen.errors.PlanFileError` for a plan that cannot be replayed (missing file,
missing columns, non-uniform time, not a planar plan) and return a
:class:`~validate.result.ValidationResult` otherwise, whether the robot walked or fell.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import numpy as np

from models.mjcf import load_mujoco
from models.registry import load_robot
from planner.plan import PLANAR_REQUIRED, PlanTable, read_plan_csv
from validate.metrics import compute_metrics
from validate.options import ReplayOptions
from validate.reference import build_reference
from validate.replay import simulate
from validate.result import ValidationResult
from walkgen.errors import PlanFileError


def validate_plan_file(path: str | Path, options: ReplayOptions | None = None,
                       progress: Callable[[str], None] | None = None) -> ValidationResult:
    """Read ``path`` (every required column, uniform time; see :func:`planner.plan.read_plan_csv`) and validate it."""
    table = read_plan_csv(path, required=PLANAR_REQUIRED)
    return validate_plan_table(table, options, progress)


def validate_plan_table(table: PlanTable, options: ReplayOptions | None = None,
                        progress: Callable[[str], None] | None = None) -> ValidationResult:
    """Replay ``table`` in MuJoCo and judge it.

    ``table.columns`` needs ``t``, the nine planar coordinates and ``zmp_x``; ``t`` uniform with
    any period. ``table.path`` is only used as the default output folder of
    :meth:`ValidationResult.write`.
    """
    options = options or ReplayOptions()
    opts = options.resolved()
    progress = progress or (lambda msg: None)
    _check_table(table)
    robot = load_robot(opts.robot)
    if robot.description is None or not robot.planar:
        raise PlanFileError(f"robot {opts.robot!r} has no planar description; the MuJoCo check supports "
                            f"planar bipeds only")
    h = table.dt
    substeps = int(np.ceil(h / opts.timestep - 1e-9))
    start = time.perf_counter()
    model = load_mujoco(robot.description, opts.contact, timestep=h / substeps, armature=opts.armature)
    ref = build_reference(table, robot, model, opts.contact_height)
    progress(f"replaying {table.t.size} samples ({ref.t[-1] - ref.t[0]:.2f} s at {h * 1e3:g} ms) in MuJoCo, "
             f"step {h / substeps * 1e3:g} ms, {'PD + feed-forward' if opts.feedforward else 'PD alone'} "
             f"(kp {opts.kp:g}, kd {opts.kd:g}) ...")
    sim = simulate(ref, model, opts, progress)
    metrics = compute_metrics(ref, sim)
    metrics["total_time_s"] = time.perf_counter() - start
    fall = sim.fall
    return ValidationResult(
        walked=fall is None,
        fall_time=None if fall is None else float(fall.time),
        fall_reason=None if fall is None else fall.reason,
        fall_message=None if fall is None else fall.message,
        metrics=metrics, sim=sim, options=opts.to_dict(),
        plan={"path": str(table.path), "samples": int(table.t.size), "sample_period_s": h,
              "duration_s": float(table.t[-1] - table.t[0])})


def _check_table(table: PlanTable) -> None:
    missing = [c for c in PLANAR_REQUIRED if c not in table.columns]
    if missing:
        raise PlanFileError(f"plan {table.path!r} is missing column{'s' if len(missing) > 1 else ''} "
                            f"{', '.join(missing)} (the MuJoCo check replays planar plans)")
    t = np.asarray(table.t, dtype=float)
    if t.size < 3:
        raise PlanFileError(f"plan {table.path!r} has {t.size} samples; at least 3 are needed")
    dt = np.diff(t)
    if np.any(dt <= 0) or np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean() + 1e-9:
        raise PlanFileError(f"plan {table.path!r}: time is not uniformly sampled")
    for name in PLANAR_REQUIRED:
        if not np.all(np.isfinite(table.columns[name])):
            raise PlanFileError(f"plan {table.path!r} has non-finite values in column {name!r}")
