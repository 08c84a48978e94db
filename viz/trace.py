"""A validation run read back: ``validation.json`` and the simulated trace ``sim.csv``.

``sim.csv`` columns (written by :mod:`validate`): ``t``, the configuration in plan order (planar:
``base_x, base_z, base_pitch, l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle``; 3D: the base pose
``base_x, base_y, base_z, base_qx, base_qy, base_qz, base_qw`` then every joint by its URDF name),
the measured centre of pressure ``cop_x, cop_y`` (NaN without contact), the feet's normal forces
``fz_left, fz_right`` and the joint torques ``tau_<joint>``. SI units: m, rad, N, N m, s.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from walkgen.errors import PlanFileError
from walkgen.outputs import ESTIMATE_CSV, PLAN_CSV, SIM_CSV, TRACKED_CSV, VALIDATION_JSON, sha256_file
from walkgen.validation.perturbations import Perturbation

#: The columns every trace must have; the robot's coordinates are checked where plan and trace meet.
SIM_REQUIRED = ("t", "cop_x", "cop_y", "fz_left", "fz_right")


@dataclass(frozen=True)
class SimTrace:
    """The simulated run, column by column, at (a prefix of) the plan's sample times."""

    path: str
    columns: dict  #: name -> (T,) array

    @property
    def t(self) -> np.ndarray:
        return self.columns["t"]

    def get(self, name: str, default=None):
        return self.columns.get(name, default)

    def q(self, coordinate_names) -> np.ndarray:
        """(T, nq) configuration in ``coordinate_names`` order; a missing column raises PlanFileError."""
        missing = [n for n in coordinate_names if n not in self.columns]
        if missing:
            raise PlanFileError(f"simulated trace {self.path!r} is missing the plan's coordinate "
                                f"column{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
        return np.column_stack([self.columns[n] for n in coordinate_names])

    def torque_names(self) -> list[str]:
        return [c[len("tau_"):] for c in self.columns if c.startswith("tau_")]


@dataclass(frozen=True)
class Validation:
    """``validation.json`` (``summary``) and ``sim.csv`` (``trace``) of one folder."""

    folder: str
    summary: dict
    trace: SimTrace
    #: the plan a replanning replay tracked (``tracked.csv``: name -> (T,)), None when it tracked the plan given
    tracked: dict | None = None
    #: a stabilized replay's state estimate beside MuJoCo's state, tick by tick (``estimate.csv``:
    #: name -> (ticks,)), None without the stabilizer (or a folder written before it was recorded)
    estimate: dict | None = None

    @property
    def walked(self) -> bool:
        return bool(self.summary.get("walked", False))

    @property
    def outcome(self) -> str:
        """The verdict's first words: "walked", "walked, but off the plan", "walked, but saturated"
        or "fell" (a figure's title)."""
        if not self.walked:
            return "fell"
        if self.summary.get("followed_plan") is False:
            return "walked, but off the plan"
        return "walked, but saturated" if self.summary.get("saturation") else "walked"

    @property
    def verdict(self) -> str:
        """The verdict as `walkgen validate` printed it (``validation.json``'s ``verdict``; a file
        written before it was recorded: :attr:`outcome`, and when and why a robot fell)."""
        recorded = self.summary.get("verdict")
        if recorded:
            return recorded
        if self.walked:
            return self.outcome
        return f"fell at t = {self.fall_time} s ({self.fall_reason}: {self.fall_message})"

    def pushes(self) -> list:
        """The pushes of the replay (``validation.json``'s perturbations of kind ``push``, as
        :class:`~walkgen.validation.perturbations.Perturbation` s); a 0 N·s push pushes nothing and is
        left out (what the recording and the figures draw)."""
        return [Perturbation.from_dict(p) for p in (self.summary.get("options") or {}).get("perturbations") or ()
                if p.get("kind") == "push" and p.get("impulse", 0) > 0]

    def _fall(self) -> dict:
        """The fall, from ``"fall": {"time_s", "reason", "message"}`` or top-level ``fall_time``/``fall_reason``."""
        fall = self.summary.get("fall")
        if isinstance(fall, dict):
            return {"time": fall.get("time_s"), "reason": fall.get("reason"), "message": fall.get("message")}
        return {"time": self.summary.get("fall_time"), "reason": self.summary.get("fall_reason"),
                "message": self.summary.get("fall_message")}

    @property
    def fall_time(self) -> float | None:  # [s]
        value = self._fall()["time"]
        return None if value is None else float(value)

    @property
    def fall_reason(self) -> str | None:
        return self._fall()["reason"]

    @property
    def fall_message(self) -> str | None:
        return self._fall()["message"]


def read_sim_csv(path: str | Path) -> SimTrace:
    """Read ``sim.csv``; NaN is allowed (no contact), a missing column or a bad number is not."""
    path = Path(path)
    if not path.is_file():
        raise PlanFileError(f"simulated trace {str(path)!r} does not exist")
    columns = read_columns_csv(path, "simulated trace")
    missing = [c for c in SIM_REQUIRED if c not in columns]
    if missing:
        raise PlanFileError(f"simulated trace {str(path)!r} is missing columns {', '.join(missing)}; "
                            f"it has: {', '.join(columns)}")
    return SimTrace(str(path), columns)


def read_validation(folder: str | Path, plan_sha256: str | None = None) -> Validation:
    """Read a validation folder: ``validation.json`` and ``sim.csv``, checked to belong together.

    ``sim.csv`` must have the SHA-256 that ``validation.json`` recorded for it, and, when
    ``plan_sha256`` is given, ``validation.json`` must be of that plan: otherwise
    :class:`PlanFileError`, since the two runs would be drawn as one.
    """
    folder = Path(folder)
    if not folder.is_dir():
        what = "is a file, not a folder" if folder.exists() else "does not exist"
        raise PlanFileError(f"validation folder {str(folder)!r} {what}")
    summary_path = folder / VALIDATION_JSON
    if not summary_path.is_file():
        raise PlanFileError(f"validation folder {str(folder)!r} has no validation.json "
                            f"(write one with: walkgen validate PLAN.csv -o {folder})")
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError) as exc:
        raise PlanFileError(f"cannot read {str(summary_path)!r}: {exc}") from None
    recorded = (summary.get("plan") or {}).get("sha256")
    if plan_sha256 is not None and recorded != plan_sha256:
        why = "records no plan hash" if recorded is None else \
            f"is of another plan (sha256 {str(recorded)[:12]}…, this plan {plan_sha256[:12]}…)"
        other = (folder / PLAN_CSV).is_file() and sha256_file(folder / PLAN_CSV) != plan_sha256
        where = (f"into a folder of its own (that folder holds another plan's {PLAN_CSV}): "
                 f"walkgen validate PLAN.csv -o NEW_FOLDER" if other else
                 "(beside it: walkgen validate PLAN.csv)")
        raise PlanFileError(f"the validation in {str(folder)!r} {why}; validate this plan {where}, "
                            f"or draw it alone with --no-validation")
    sim_path = folder / SIM_CSV
    sim_digest = (summary.get("files") or {}).get("sim_csv_sha256")
    if sim_path.is_file() and sha256_file(sim_path) != sim_digest:
        raise PlanFileError(f"{str(sim_path)!r} is not the simulated run that {str(summary_path)!r} describes "
                            f"(its SHA-256 differs from the one recorded); validate the plan again")
    files = summary.get("files") or {}
    # the files only some replays write: a replanning one the plan it tracked, a stabilized one its estimate
    tracked = _recorded_csv(folder, files, "tracked_csv", TRACKED_CSV, "tracked plan")
    estimate = _recorded_csv(folder, files, "estimate_csv", ESTIMATE_CSV, "state estimate")
    return Validation(str(folder), summary, read_sim_csv(sim_path), tracked, estimate)


def _recorded_csv(folder: Path, files: dict, key: str, name: str, what: str) -> dict | None:
    """The columns of the CSV ``name`` that ``validation.json``'s ``files`` record under ``key`` (with its
    SHA-256 as ``<key>_sha256``), None when they record none; :class:`PlanFileError` when it is missing or
    is not the file recorded."""
    if not files.get(key):
        return None
    path = folder / name
    if not path.is_file() or sha256_file(path) != files.get(f"{key}_sha256"):
        raise PlanFileError(f"{str(path)!r} is missing or is not the {what} that {str(folder / VALIDATION_JSON)!r} "
                            f"describes (its SHA-256 differs); validate the plan again")
    return read_columns_csv(path, what)


def read_columns_csv(path: Path, what: str = "tracked plan") -> dict:
    """A CSV of named numeric columns (``sim.csv``, ``tracked.csv``; an empty cell is NaN): name ->
    (T,) array; :class:`PlanFileError` naming ``what`` for no samples, a non-number, a short row."""
    with Path(path).open(newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    if len(rows) < 2:
        raise PlanFileError(f"{what} {str(path)!r} has no samples")
    header = [h.strip() for h in rows[0]]
    try:
        data = np.array([[float(c) if c.strip() else math.nan for c in r] for r in rows[1:]])
    except ValueError as exc:
        raise PlanFileError(f"{what} {str(path)!r} has a non-numeric value: {exc}") from None
    if data.ndim != 2 or data.shape[1] != len(header):
        raise PlanFileError(f"{what} {str(path)!r}: rows do not all have {len(header)} values")
    return {name: data[:, i] for i, name in enumerate(header)}
