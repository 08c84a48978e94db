"""One evaluator for every method: the multibody ZMP of a plan, from the plan file alone.

Forward kinematics of the configuration columns (Pinocchio), central differences of every
body's position and orientation, and eq. (2) with the inertia term (:mod:`walkgen.planner.discrete`).
It knows nothing about how the plan was made, so plans of every method (and plans made
elsewhere) are judged by the same code.

On stairs the ZMP is taken on the horizontal plane whose height the plan gives in its
``zmp_ref_z`` column (the ground, z = 0, when there is none), as the planner does.

The ends are mirrored, as in :mod:`walkgen.planner.discrete`: a plan is taken to start and end at rest.
A plan whose last samples still move (preview control's centre of mass has not quite settled
1 s after the last step) shows that as a ZMP error at its final samples: the acceleration it
would take to stop there.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from walkgen.errors import PlanFileError
from walkgen.models.robot import Robot
from walkgen.planner.discrete import BodySet, discrete_zmp, sample_bodies
from walkgen.planner.plan import PlanTable


@dataclass(frozen=True)
class ZmpEvaluation:
    """Multibody ZMP of a plan against its desired ZMP, (T, 1) planar or (T, 2) [m]."""

    t: np.ndarray
    zmp: np.ndarray
    zmp_ref: np.ndarray

    @property
    def error(self) -> np.ndarray:
        return self.zmp - self.zmp_ref

    def max_error(self) -> float:
        return float(np.max(np.abs(self.error)))

    def rms_error(self) -> float:
        return float(np.sqrt(np.mean(self.error**2)))


def evaluate(table: PlanTable, robot: Robot) -> ZmpEvaluation:
    """Multibody ZMP of every sample of ``table`` for ``robot``."""
    if tuple(table.coordinate_names) != tuple(robot.coordinate_names):
        raise PlanFileError(f"plan {table.path!r} has coordinates {list(table.coordinate_names)}, robot "
                            f"{robot.name!r} expects {list(robot.coordinate_names)}")
    bodies = BodySet.of(robot.model)
    c, R = sample_bodies(robot.model, table.q(), bodies)
    zmp = discrete_zmp(bodies, c, R, table.dt, table.columns.get("zmp_ref_z"))
    if robot.planar:
        return ZmpEvaluation(table.t, zmp[:, :1], table.columns["zmp_ref_x"][:, None])
    ref = np.column_stack([table.columns["zmp_ref_x"], table.columns["zmp_ref_y"]])
    return ZmpEvaluation(table.t, zmp, ref)


def motion_zmp(table: PlanTable, robot: Robot) -> np.ndarray:
    """(T, 2) the multibody ZMP (x, y) [m] of ``table``'s motion, eq. (2): its columns by
    ``robot``'s coordinate names, base quaternions normalised, the ends taken at rest, on the plane
    ``zmp_ref_z`` where the plan gives one."""
    q = robot.root.normalized(np.column_stack([table.columns[n] for n in robot.coordinate_names]))
    bodies = BodySet.of(robot.model)
    p, R = sample_bodies(robot.model, q, bodies)
    return discrete_zmp(bodies, p, R, table.dt, table.columns.get("zmp_ref_z"))


def with_motion_zmp(table: PlanTable, robot: Robot) -> PlanTable:
    """``table``, or, when it has none of its robot's ZMP columns (a joint trajectory made by another
    tool), the same table with them: the planned ZMP (``zmp_x``, 3D ``zmp_y``) of its motion
    (:func:`motion_zmp`), and the desired ZMP (``zmp_ref_*``) the same.
    A table with some of them only is returned as it is (its reader names the missing one)."""
    axes = robot.root.horizontal
    if any(f"zmp_{a}" in table.columns or f"zmp_ref_{a}" in table.columns for a in axes):
        return table
    missing = [n for n in robot.coordinate_names if n not in table.columns]
    if missing:
        return table
    zmp = motion_zmp(table, robot)
    columns = dict(table.columns)
    for k, a in enumerate(axes):
        columns[f"zmp_{a}"] = zmp[:, k]
        columns[f"zmp_ref_{a}"] = zmp[:, k]
    return replace(table, columns=columns)
