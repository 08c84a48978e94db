"""A planned walk: sampled joint trajectories, the desired and the planned ZMP; CSV and JSON.

``plan.csv`` columns: ``t``, the configuration in the robot's coordinate order (planar:
``base_x, base_z, base_pitch, l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle``), then
``zmp_ref_x, zmp_x`` (3D: ``zmp_ref_x, zmp_ref_y, zmp_x, zmp_y``), then, when some footstep is
off the floor, ``zmp_ref_z``: the height of the horizontal plane both ZMPs are taken on; then extra
columns (centre of mass, contact flags). SI units: m, rad, s.
"""

from __future__ import annotations

import csv
import io
import json
import platform
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy
import numpy as np
import pinocchio
import scipy

from walkgen.atomic import atomic_files, json_text, write_text
from walkgen.errors import PlanFileError
from walkgen.inputs import finite_number
from walkgen.outputs import PLAN_CSV, PLAN_JSON, remove_stale, sha256_file, sha256_text


class PlanFiles(NamedTuple):
    """What :meth:`Plan.write` wrote, and the stale files of an older plan it removed."""

    csv: Path
    json: Path
    removed: tuple = ()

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
    constraint_residual: np.ndarray  #: ``max |Φ|`` per sample [m, rad]
    meta: dict = field(default_factory=dict)  #: walk, robot, solver report, timings
    zmp_plane: np.ndarray | None = None  #: (T,) height of the ZMP's plane [m]; None: the ground

    # ------------------------------------------------------------------ checks
    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def zmp_error(self) -> np.ndarray:
        """``|zmp - zmp_ref|`` per sample [m], x (planar) or the larger of x and y."""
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
        if self.zmp_plane is not None:
            zmp_cols = (*zmp_cols, "zmp_ref_z")
        extra = ["com_x", "com_z"] if self.planar else ["com_x", "com_y", "com_z"]
        return ["t", *self.coordinate_names, *zmp_cols, *extra, "left_contact", "right_contact"]

    def table(self) -> np.ndarray:
        if self.planar:
            zmp = np.column_stack([self.zmp_ref[:, 0], self.zmp[:, 0]])
            com = self.com[:, [0, 2]]
        else:
            zmp = np.column_stack([self.zmp_ref[:, :2], self.zmp[:, :2]])
            com = self.com
        if self.zmp_plane is not None:
            zmp = np.column_stack([zmp, self.zmp_plane])
        return np.column_stack([self.t, self.q, zmp, com, self.contact.astype(float)])

    def to_csv_text(self) -> str:
        return csv_text(self.columns(), self.table())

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

    def write(self, out_dir: str | Path) -> PlanFiles:
        """Write ``plan.csv`` and ``plan.json`` atomically into ``out_dir``.

        ``plan.json`` records the SHA-256 of the ``plan.csv`` it describes
        (``plan_csv_sha256``), so that a reader can tell whether the two belong together. When
        the folder held another plan, the files made from it (validation, simulated run,
        figures, recording: :data:`walkgen.outputs.DERIVED_FILES`) are removed; the same plan
        written again keeps them, and so does a validation of this plan written there before it.
        """
        out_dir = Path(out_dir)
        csv_path, json_path = out_dir / PLAN_CSV, out_dir / PLAN_JSON
        text = self.to_csv_text()
        digest = sha256_text(text)
        same_plan = csv_path.is_file() and sha256_file(csv_path) == digest
        with atomic_files([csv_path, json_path]) as (csv_tmp, json_tmp):  # both or neither, plan.json last
            csv_tmp.write_text(text)
            json_tmp.write_text(json_text({**self.to_json(), "plan_csv_sha256": digest}))
        removed = () if same_plan else tuple(remove_stale(out_dir, plan_sha256=digest))
        return PlanFiles(csv_path, json_path, removed)

    def to_table(self) -> PlanTable:
        """This plan as :func:`read_plan_csv` would read it back from :meth:`write`'s files."""
        text = self.to_csv_text()
        rows = list(csv.reader(io.StringIO(text)))
        header, data = rows[0], np.array(rows[1:], dtype=float)
        cols = {name: data[:, i] for i, name in enumerate(header)}
        digest = sha256_text(text)
        return PlanTable(f"<in-memory {self.method} plan>", cols, tuple(self.coordinate_names), sha256=digest,
                         meta={**self.to_json(), "plan_csv_sha256": digest}, in_memory=True)


def library_versions() -> dict:
    return {"python": platform.python_version(), "pinocchio": pinocchio.__version__,
            "numpy": numpy.__version__, "scipy": scipy.__version__}


@dataclass(frozen=True)
class PlanTable:
    """A ``plan.csv`` read back: every column by name, uniformly sampled."""

    path: str
    columns: dict  #: name -> (T,) array
    coordinate_names: tuple  #: the configuration columns present, in file order
    sha256: str | None = None  #: SHA-256 of the file read (None for a table made in memory)
    meta: dict | None = None  #: the ``plan.json`` written with this plan, None if there is none
    in_memory: bool = False  #: made by :meth:`Plan.to_table`, not read from a file

    @property
    def t(self) -> np.ndarray:
        return self.columns["t"]

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    def q(self) -> np.ndarray:
        return np.column_stack([self.columns[n] for n in self.coordinate_names])

    def get(self, name: str, default=None):
        return self.columns.get(name, default)


#: a base quaternion whose norm is this far from 1 is refused (a plan written with 6 decimals is 1e-6 off;
#: within the tolerance each is normalised, as a rotation has only unit quaternions)
QUATERNION_NORM_TOL = 0.01


def check_unit_quaternions(table: PlanTable, columns: tuple) -> None:
    """Refuse a plan whose base orientation (the quaternion ``columns``, x y z w) is not a rotation
    at some sample: a norm more than :data:`QUATERNION_NORM_TOL` from 1 (zero: no orientation at all),
    :class:`PlanFileError` naming the first such sample. Closer to 1, readers normalise it."""
    if not columns or not all(c in table.columns for c in columns):
        return
    norm = np.linalg.norm(np.column_stack([table.columns[c] for c in columns]), axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > QUATERNION_NORM_TOL)
    if bad.size:
        k = int(bad[0])
        raise PlanFileError(f"plan {table.path!r}, sample {k + 1} (t = {table.t[k]:.6g} s): the base quaternion "
                            f"({', '.join(columns)}) has norm {norm[k]:.6g}, not 1: it is no orientation "
                            f"({bad.size} sample{'s' if bad.size > 1 else ''} so); write unit quaternions")


def previous_node(table: PlanTable, robot) -> np.ndarray | None:
    """The configuration (nq,) one sample before a replanned plan's first, as its plan.json records it
    (``replan.previous_node``, by coordinate name), or None; a record that is not a number for every
    coordinate is a :class:`~walkgen.errors.PlanFileError`. ``robot``: anything with the plan's
    ``coordinate_names`` and ``root`` (a :class:`~walkgen.models.robot.Robot`, a replay robot)."""
    record = (table.meta or {}).get("replan")
    node = record.get("previous_node") if isinstance(record, Mapping) else None
    if node is None:
        return None
    values = [node.get(n) for n in robot.coordinate_names] if isinstance(node, Mapping) else [None]
    if not all(finite_number(x) for x in values):
        raise PlanFileError(f"{table.path}: plan.json's replan.previous_node is not a number for each of the "
                            f"plan's coordinates ({', '.join(robot.coordinate_names)})")
    return robot.root.normalized(np.array([values], dtype=float))[0]


def write_plan_table(table: PlanTable, path: str | Path) -> Path:
    """Write a (possibly edited) plan table back to a CSV file, atomically, at full precision."""
    names = list(table.columns)
    write_text(path, csv_text(names, np.column_stack([table.columns[n] for n in names])))
    return Path(path)


def csv_text(names: list, rows: np.ndarray) -> str:
    """A plan's CSV: the header ``names``, then each row of ``rows`` (T, len(names)) at full
    precision, every number the shortest text that reads back as the same double (``repr``): 15
    digits would add a round-off of up to 5e-16 X at X metres from the origin, which the ZMP's
    second differences turn into 6e-10 m 36 m from it (docs/long-walks.md). (A float's ``repr``
    holds no delimiter, quote or line break: the rows need no CSV quoting.)"""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(names)
    buf.writelines(",".join(map(repr, row)) + "\n" for row in np.asarray(rows, dtype=float).tolist())
    return buf.getvalue()


#: The columns a plan of the planar paper biped has, in order.
PLANAR_REQUIRED = ("t", "base_x", "base_z", "base_pitch", "l_hip", "l_knee", "l_ankle",
                   "r_hip", "r_knee", "r_ankle", "zmp_ref_x", "zmp_x")


def read_plan_csv(path: str | Path, required: tuple = ("t",)) -> PlanTable:
    """Read and check a plan file; every problem raises :class:`PlanFileError` naming it.

    The file's configuration columns (:attr:`PlanTable.coordinate_names`) are every column
    but ``t`` and the extras (``zmp_*``, ``com_*``, ``*_contact``), in file order. Which robot
    they belong to is not guessed from them: it is in ``meta`` (the ``plan.json`` beside the
    file), and checked against the robot's coordinates where the two meet
    (:func:`walkgen.models.registry.robot_of_plan`).
    """
    path = Path(path)
    if not path.is_file():
        raise PlanFileError(f"plan file {str(path)!r} does not exist")
    try:
        with path.open(newline="") as fh:
            text = fh.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanFileError(f"cannot read plan file {str(path)!r}: {exc}") from None
    text = text.removeprefix("\ufeff")  # a byte-order mark (a spreadsheet's "CSV UTF-8") is not part of the header
    lines = text.splitlines()
    if not lines:
        raise PlanFileError(f"plan file {str(path)!r} is empty")
    header = [h.strip() for h in next(csv.reader(lines[:1]), [])]
    _check_header(path, header, required)
    data, line_of = _fast_values(lines, len(header))
    if data is None:  # blank or quoted lines, a short row, a cell that is not a number: row by row, cell by cell
        body = [(i + 2, r) for i, r in enumerate(csv.reader(lines[1:])) if r and any(c.strip() for c in r)]
        if len(body) < 3:
            raise PlanFileError(f"plan file {str(path)!r} has {len(body)} samples; at least 3 are needed")
        data, line_of = _cells(path, header, body), [line for line, _ in body]
    if not np.all(np.isfinite(data)):
        k, j = (int(i) for i in np.argwhere(~np.isfinite(data))[0])
        raise PlanFileError(f"plan file {str(path)!r}, line {line_of[k]}, column {header[j]!r}: "
                            f"non-finite value {data[k, j]}")
    cols = {name: data[:, i] for i, name in enumerate(header)}
    t = cols["t"]
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise PlanFileError(f"plan file {str(path)!r}, line {line_of[k + 1]}: time does not increase "
                            f"(t = {t[k + 1]} s after {t[k]} s)")
    if np.max(np.abs(dt - dt.mean())) > 1e-6 * max(dt.mean(), 1e-9) + 1e-9:
        k = int(np.argmax(np.abs(dt - dt.mean())))
        raise PlanFileError(f"plan file {str(path)!r}, line {line_of[k + 1]}: time is not uniformly sampled "
                            f"(step {dt[k]:.6g} s, mean {dt.mean():.6g} s)")
    names = tuple(h for h in header if h != "t" and not _is_extra(h))
    digest = sha256_file(path)
    return PlanTable(str(path), cols, names, sha256=digest, meta=read_plan_meta(path, digest))


def _check_header(path: Path, header: list, required: tuple) -> None:
    """A plan file's header: the ``required`` columns, no name twice, none empty, else
    :class:`PlanFileError` saying what is wrong (and the likely cause)."""
    where = f"plan file {str(path)!r}"
    if header and header[0].startswith("#"):
        raise PlanFileError(f"{where}: its first line is a comment ({header[0][:60]!r}); the first line is the header "
                            f"(t, then the columns): remove the comment lines")
    if "" in header:
        k = header.index("")
        hint = " (a comma at the end of each line?)" if k == len(header) - 1 else ""
        raise PlanFileError(f"{where}: column {k + 1} of the header has no name{hint}")
    twice = sorted({h for h in header if header.count(h) > 1})
    if twice:
        at = [i + 1 for i, h in enumerate(header) if h == twice[0]]
        raise PlanFileError(f"{where}: column {twice[0]!r} appears {len(at)} times (columns "
                            f"{', '.join(map(str, at))}); each column once")
    missing = [c for c in required if c not in header]
    if missing:
        case = [h for h in header if h.lower() in {c.lower() for c in missing}]
        hint = f" (names are lower case: {case[0]!r} is not {case[0].lower()!r})" if case else ""
        raise PlanFileError(f"{where} is missing column{'s' if len(missing) > 1 else ''} "
                            f"{', '.join(missing)}{hint}; it has: {', '.join(header)}")


def _fast_values(lines: list, width: int) -> tuple[np.ndarray | None, list]:
    """(values (n, width), the file line of each row) of a plan file's ``lines`` after the header
    when every one is a row of ``width`` plain numbers and there are at least 3 (numpy's parser,
    in one call); (None, []) otherwise, for the row-by-row reading that names what is wrong."""
    body = lines[1:]
    if len(body) < 3 or not all(line.strip() and '"' not in line for line in body):
        return None, []
    try:
        data = np.loadtxt(body, delimiter=",", ndmin=2, dtype=float)
    except ValueError:
        return None, []
    if data.shape != (len(body), width):
        return None, []
    return data, list(range(2, len(lines) + 1))


def _cells(path: Path, header: list, body: list) -> np.ndarray:
    """The values of ``body`` ((line, row) pairs), cell by cell: :class:`PlanFileError` names the
    first row of the wrong length or cell that is not a number."""
    data = np.empty((len(body), len(header)))
    for k, (line, r) in enumerate(body):
        if len(r) != len(header):
            raise PlanFileError(f"plan file {str(path)!r}, line {line}: {len(r)} values for {len(header)} columns "
                                f"(a truncated or damaged row?)")
        for j, c in enumerate(r):
            try:
                data[k, j] = float(c)
            except ValueError:
                raise PlanFileError(f"plan file {str(path)!r}, line {line}, column {header[j]!r}: "
                                    f"{c!r} is not a number") from None
    return data

def read_plan_meta(csv_path: str | Path, digest: str) -> dict | None:
    """The ``plan.json`` beside ``csv_path`` if there is one, checked to belong to it.

    A plan made elsewhere has none (None is returned). A ``plan.json`` whose recorded
    ``plan_csv_sha256`` differs from ``digest`` (or that records none) describes another plan:
    :class:`PlanFileError`, since combining the two would silently mix two walks.
    """
    path = Path(csv_path).with_name(PLAN_JSON)
    if not path.is_file():
        return None
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise PlanFileError(f"cannot read {str(path)!r} beside the plan: {exc}") from None
    if not isinstance(meta, dict):
        raise PlanFileError(f"{str(path)!r} beside the plan is not a JSON object")
    recorded = meta.get("plan_csv_sha256")
    if recorded != digest:
        why = "records no plan_csv_sha256" if recorded is None else \
            f"was written for another plan.csv (sha256 {str(recorded)[:12]}…, this one {digest[:12]}…)"
        raise PlanFileError(f"{str(path)!r} does not belong to {str(csv_path)!r}: it {why}; re-plan, "
                            f"or move the plan.csv to a folder of its own")
    return meta


def _is_extra(name: str) -> bool:
    return name.startswith(("zmp_", "com_")) or name.endswith("_contact")
