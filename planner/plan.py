"""A planned walk: sampled joint trajectories, the desired and the planned ZMP; CSV and JSON.

``plan.csv`` columns: ``t``, the configuration in the robot's coordinate order (planar:
``base_x, base_z, base_pitch, l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle``), then
``zmp_ref_x, zmp_x`` (3D: ``zmp_ref_x, zmp_ref_y, zmp_x, zmp_y``), then extra columns
(centre of mass, contact flags). SI units: m, rad, s.
"""

from __future__ import annotations

import csv
import io
import platform
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from walkgen.atomic import write_json, write_text

PLANAR_ZMP_COLUMNS = ("zmp_ref_x", "zmp_x")
SPATIAL_ZMP_COLUMNS = ("zmp_ref_x", "zmp_ref_y", "zmp_x", "zmp_y")


@dataclass
class Plan:
    """Trajectories on a uniform grid. Arrays are (T, ·)."""

    t: np.ndarray  #: [s]
    q: np.ndarray  #: configuration
    v: np.ndarray  #: q̇
    a: np.ndarray  #: q̈
    zmp_ref: np.ndarray  #: desired ZMP (x, y) [m]
    zmp: np.ndarray  #: the planner's multibody ZMP of (q, q̇, q̈) (x, y) [m]
    com: np.ndarray  #: centre of mass (x, y, z) [m]
    contact: np.ndarray  #: (T, 2) bool: left, right sole on the ground
    coordinate_names: tuple
    planar: bool
    method: str
    constraint_residual: np.ndarray  #: max |Φ| per sample [m, rad]
    meta: dict = field(default_factory=dict)  #: walk, robot, solver report, timings

    # ------------------------------------------------------------------ checks
    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def zmp_error(self) -> np.ndarray:
        """|zmp - zmp_ref| per sample [m], x (planar) or the larger of x and y."""
        n = 1 if self.planar else 2
        return np.max(np.abs(self.zmp[:, :n] - self.zmp_ref[:, :n]), axis=1)

    def max_zmp_error(self) -> float:
        return float(np.max(self.zmp_error()))

    def max_constraint_residual(self) -> float:
        return float(np.max(self.constraint_residual))

    def is_consistent(self, zmp_tol: float = 1e-6, constraint_tol: float = 1e-9) -> bool:
        """The ZMP follows its reference and the constraints hold, at every sample."""
        return self.max_zmp_error() <= zmp_tol and self.max_constraint_residual() <= constraint_tol

    # ------------------------------------------------------------------ output
    def columns(self) -> list[str]:
        zmp_cols = PLANAR_ZMP_COLUMNS if self.planar else SPATIAL_ZMP_COLUMNS
        extra = ["com_x", "com_z"] if self.planar else ["com_x", "com_y", "com_z"]
        return ["t", *self.coordinate_names, *zmp_cols, *extra, "left_contact", "right_contact"]

    def table(self) -> np.ndarray:
        if self.planar:
            zmp = np.column_stack([self.zmp_ref[:, 0], self.zmp[:, 0]])
            com = self.com[:, [0, 2]]
        else:
            zmp = np.column_stack([self.zmp_ref[:, :2], self.zmp[:, :2]])
            com = self.com
        return np.column_stack([self.t, self.q, zmp, com, self.contact.astype(float)])

    def to_csv_text(self) -> str:
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.columns())
        for row in self.table():
            writer.writerow([f"{x:.15g}" for x in row])
        return buf.getvalue()

    def summary(self) -> dict:
        return {
            "method": self.method,
            "samples": int(len(self.t)),
            "sample_period_s": float(self.t[1] - self.t[0]),
            "duration_s": self.duration,
            "max_zmp_error_m": self.max_zmp_error(),
            "max_constraint_residual": self.max_constraint_residual(),
            "base_velocity_start_m_s": float(np.linalg.norm(self.v[0, :3])),
            "base_velocity_end_m_s": float(np.linalg.norm(self.v[-1, :3])),
        }

    def to_json(self) -> dict:
        return {**self.meta, "method": self.method, "summary": self.summary(), "versions": library_versions(),
                "columns": self.columns()}

    def write(self, out_dir: str | Path) -> tuple[Path, Path]:
        """Write ``plan.csv`` and ``plan.json`` atomically into ``out_dir``."""
        out_dir = Path(out_dir)
        csv_path, json_path = out_dir / "plan.csv", out_dir / "plan.json"
        write_text(csv_path, self.to_csv_text())
        write_json(json_path, self.to_json())
        return csv_path, json_path


def library_versions() -> dict:
    import numpy
    import pinocchio
    import scipy

    return {"python": platform.python_version(), "pinocchio": pinocchio.__version__,
            "numpy": numpy.__version__, "scipy": scipy.__version__}
