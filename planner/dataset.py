"""Datasets of reference motions: a grid of velocity commands planned into a folder of
reference-motion files, with an index (``walkgen dataset``; ``docs/dataset.md``).

A dataset file (TOML)::

    robot = "paper_biped"      # a registered robot or a robot file PATH.toml (relative to this file)
    rate = 50                  # [Hz] the output rate: it must divide the plans' sample rate
    horizon = 3                # optional: walks of more footsteps planned by receding horizons of 3

    [walk]                     # optional: walk keys for every plan (timing, heights, sample_period, ...)
    stand_after = 0.6

    [grid]                     # every combination: a list is an axis, a number a list of one
    vx = [0.1, 0.2, 0.3]       # [m/s] forward (default 0)
    vy = 0.0                   # [m/s] sideways, to the left (default 0)
    wz = [0.0, 0.2]            # [rad/s] turning, to the left (default 0)
    duration = [1.6, 3.2]      # [s] how long the command drives the walk (needed with [grid])

    [[schedule]]               # and/or explicit command schedules, as a walk file's [[command]] tables
    name = "walk, turn, stop"  # optional (default "schedule N")
    duration = 4.0
    command = [{t = 0, vx = 0.2}, {t = 1.6, vx = 0.2, wz = 0.2}]

Every entry (grid point or schedule) is a walk on velocity commands
(:mod:`walkgen.planner.commands`) planned by the whole-horizon Newton (exact multibody ZMP; by
receding horizons when the walk has more footsteps than ``horizon``) and written as a reference
motion (:mod:`walkgen.planner.reference_motion`) at ``rate``.

**Checked before any planning** (:meth:`DatasetDescription.check`): the keys, the robot, the
rate (it must divide the plans' sample rate: the message names the nearest rates that do), and
every entry's walk, as :func:`~walkgen.planner.plan_walk` checks it before solving: a command
beyond the robot's limits, a footstep the legs cannot reach or too long for its timing (the
inverted pendulum's estimate, for walks planned whole: receding horizons check each horizon's
when they plan it), a walk that would not fit in memory: a
:class:`~walkgen.errors.WalkgenError` (exit 2) naming the entry. A ``horizon`` that acts on no
entry is refused too (every walk has at most that many footsteps).

**Entries and ids.** An entry's id is the start of ``inputs_sha256``, the SHA-256 of what makes
its plan: every value of its walk (the robot's defaults included), the robot file's and its
URDF's SHA-256, the rate and the horizon (not the folder or the entry's name). Its file is
``plans/<id>.npz``.

**Running** (:func:`run_dataset`, on :func:`walkgen.batch.run_batch`): each entry not yet done
is planned in a worker process (``jobs`` at a time), which writes its file atomically, or as a
Ray task, whose file's bytes come back to this process to be written (the workers of a cluster
need no shared file system); then the entry's record is appended to ``entries.jsonl``: an
interrupted run resumes from there (an entry whose file is missing or of
another size is planned again). A plan that fails (Newton not converging, a joint beyond its
limit) is recorded as ``failed`` with its message and not retried (planning is deterministic)
unless ``retry_failed``. At the end ``index.json`` and ``index.csv`` list every entry of the
dataset: its commands, file, duration, robot, inputs' SHA-256, status and message.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from walkgen.atomic import atomic_files, atomic_path, json_text
from walkgen.atomic import remove_stale_temporaries as remove_atomic_temporaries
from walkgen.batch import connect_runner, crash_record, read_records, run_batch
from walkgen.errors import ConfigError, UnreachableStepError, WalkgenError
from walkgen.inputs import check_table, checked_number, read_toml, unknown_keys
from walkgen.models.registry import is_robot_file, load_robot
from walkgen.planner.api import check_memory, initial_guess, make_dae, plan_walk, standing_guess
from walkgen.planner.commands import CommandSchedule
from walkgen.planner.feasibility import check_pendulum, check_walk
from walkgen.planner.receding import check_horizon
from walkgen.planner.reference_motion import (
    FORMAT_VERSION,
    check_joints,
    header,
    npz_bytes,
    output_stride,
    reference_motion,
)
from walkgen.planner.walk import WalkDescription

DATASET_KEYS = ("robot", "rate", "horizon", "walk", "grid", "schedule")
GRID_KEYS = ("vx", "vy", "wz", "duration")
SCHEDULE_KEYS = ("name", "duration", "command")
#: walk keys a dataset's ``[walk]`` table cannot set: the robot is the dataset's, the commands make the steps
NOT_WALK_OPTIONS = ("robot", "steps", "step_length", "footstep", "command", "duration")
#: the keys a dataset's ``[walk]`` table takes
WALK_TABLE_KEYS = tuple(k for k in WalkDescription.keys() if k not in NOT_WALK_OPTIONS)
ENTRIES_FILE = "entries.jsonl"
INDEX_JSON = "index.json"
INDEX_CSV = "index.csv"
PLANS_FOLDER = "plans"
INDEX_FORMAT = "walkgen dataset index"
INDEX_VERSION = 1
INDEX_CSV_COLUMNS = ("id", "name", "status", "file", "file_sha256", "vx", "vy", "wz", "command_duration_s",
                     "commands", "duration_s", "samples", "robot", "horizon", "inputs_sha256", "message")


# ---------------------------------------------------------------------- the description
@dataclass(frozen=True)
class DatasetDescription:
    """A dataset file's content (module docstring), its values checked in type and range; what
    the robot can walk is checked by :meth:`check`. ``from_mapping(d.to_dict()) == d``."""

    rate: float  #: [Hz] output rate
    robot: str = "paper_biped"  #: a registered name or a robot file path
    horizon: int | None = None  #: receding horizons of this many footsteps for longer walks
    walk: dict = field(default_factory=dict)  #: walk keys for every plan
    grid: dict | None = None  #: {"vx": [...], "vy": [...], "wz": [...], "duration": [...]}, lists of floats
    schedules: tuple = ()  #: each {"name", "duration", "command": [{"t", "vx", "vy", "wz"}, ...]}
    source: str = field(default="dataset", compare=False)  #: names the description in messages

    # ------------------------------------------------------------------ reading
    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> DatasetDescription:
        """Read a dataset file; a relative robot file path is taken from the file's folder."""
        path = Path(path)
        return cls.from_mapping(read_toml(path, "dataset file"), source=f"dataset file {str(path)!r}",
                                base=path.parent)

    @classmethod
    def from_mapping(cls, data, source: str = "dataset", base: str | os.PathLike | None = None) -> DatasetDescription:
        """From a dataset file's keys (a mapping); ``base``: the folder a relative robot file path
        is taken from (None: as it is, from the working folder)."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: a dataset is a table of keys ({', '.join(DATASET_KEYS)}), got "
                              f"{type(data).__name__}")
        unknown = unknown_keys(data, DATASET_KEYS)
        if unknown:
            raise ConfigError(f"{source}: {unknown}; the keys are {', '.join(DATASET_KEYS)}")
        if "rate" not in data:
            raise ConfigError(f"{source}: missing key 'rate': the output rate [Hz], e.g. rate = 50 (it must divide "
                              f"the plans' sample rate, 200 Hz at the default sample period)")
        rate = checked_number(data["rate"], f"{source}: 'rate' [Hz]", positive=True)
        robot = data.get("robot", cls.robot)
        if not isinstance(robot, str) or not robot:
            raise ConfigError(f"{source}: 'robot' must be a registered robot's name or a robot file path, got "
                              f"{robot!r}")
        if base is not None and is_robot_file(robot) and not Path(robot).expanduser().is_absolute():
            robot = str(Path(base) / robot)
        horizon = data.get("horizon")
        if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1):
            raise ConfigError(f"{source}: 'horizon' must be a number of footsteps (an integer >= 1), got {horizon!r}")
        walk = data.get("walk", {})
        if not isinstance(walk, Mapping):
            raise ConfigError(f"{source}: [walk] must be a table of walk keys, got {walk!r}")
        unknown = unknown_keys(walk, WALK_TABLE_KEYS)
        if unknown and not any(k in NOT_WALK_OPTIONS for k in walk):  # the keys [walk] takes, not every walk's
            raise ConfigError(f"{source}: [walk] {unknown}; the keys of a dataset's [walk]: "
                              f"{', '.join(WALK_TABLE_KEYS)}")
        refused = [k for k in NOT_WALK_OPTIONS if k in walk]
        if refused:
            raise ConfigError(f"{source}: [walk] {', '.join(map(repr, refused))}: the robot is the dataset's "
                              f"'robot' and the commands ([grid], [[schedule]]) make the steps; remove "
                              f"{'it' if len(refused) == 1 else 'them'} from [walk]")
        grid = data.get("grid")
        if grid is not None:
            grid = _grid(grid, source)
        items = data.get("schedule", [])
        if isinstance(items, Mapping):
            items = [items]
        if not isinstance(items, (list, tuple)):
            raise ConfigError(f"{source}: 'schedule' must be a list of tables ([[schedule]]), got {items!r}")
        schedules = []
        for n, item in enumerate(items, start=1):
            where = f"{source}: schedule {n}"
            check_table(item, SCHEDULE_KEYS, where)
            name = item.get("name", f"schedule {n}")
            if not isinstance(name, str) or not name.strip():
                raise ConfigError(f"{where}: 'name' must be a non-empty string, got {name!r}")
            if any(other["name"] == name for other in schedules):  # the index names entries by it
                raise ConfigError(f"{where}: the name {name!r} is another schedule's; give each its own")
            if "command" not in item:
                raise ConfigError(f"{where} ({name!r}): missing key 'command' (a list of tables with keys t, vx, "
                                  f"vy, wz)")
            try:
                schedule = CommandSchedule.from_input(item["command"], item.get("duration"), f"{where} ({name!r})")
            except ConfigError as exc:  # (some of the schedule's own messages do not name where it is)
                message = str(exc)
                raise ConfigError(message if message.startswith(where) else f"{where} ({name!r}): {message}") from None
            schedules.append({"name": name, **schedule.to_dict()})
        if grid is None and not schedules:
            raise ConfigError(f"{source}: no command to plan: give a [grid] (vx, vy, wz, duration) or [[schedule]] "
                              f"tables")
        return cls(rate=rate, robot=robot, horizon=horizon, walk=dict(walk), grid=grid, schedules=tuple(schedules),
                   source=source)

    def to_dict(self) -> dict:
        """The dataset file's keys (read back by :meth:`from_mapping`)."""
        out = {"robot": self.robot, "rate": self.rate}
        if self.horizon is not None:
            out["horizon"] = self.horizon
        if self.walk:
            out["walk"] = dict(self.walk)
        if self.grid is not None:
            out["grid"] = {k: list(v) for k, v in self.grid.items()}
        if self.schedules:
            out["schedule"] = [dict(s) for s in self.schedules]
        return out

    # ------------------------------------------------------------------ the entries
    def commands(self) -> list[tuple[str, dict]]:
        """(name, schedule as ``CommandSchedule.to_dict``) of every entry: the grid's points in
        order (vx slowest, then vy, wz, duration), then the schedules."""
        out = []
        if self.grid is not None:
            for vx, vy, wz, d in itertools.product(*(self.grid[k] for k in GRID_KEYS)):
                out.append((f"vx={vx:g} vy={vy:g} wz={wz:g} duration={d:g}",
                            {"duration": d, "command": [{"t": 0.0, "vx": vx, "vy": vy, "wz": wz}]}))
        out.extend((s["name"], {"duration": s["duration"], "command": s["command"]}) for s in self.schedules)
        return out

    def check(self) -> Dataset:
        """Every entry checked as far as it can be before planning (module docstring): the
        :class:`Dataset` to run, or the first :class:`~walkgen.errors.WalkgenError`, naming its entry."""
        try:
            robot = load_robot(self.robot)
            check_joints(robot)
        except ConfigError as exc:
            raise ConfigError(f"{self.source}: robot {self.robot!r}: {exc}") from None
        identity = robot.identity()
        entries, seen, strides = [], {}, {}
        for name, schedule in self.commands():
            where = f"{self.source}: {name}"
            try:
                walk = WalkDescription.from_mapping({**self.walk, "robot": self.robot, **schedule}, source=where)
            except ConfigError as exc:
                message = str(exc)
                raise ConfigError(message if message.startswith(where) else f"{where}: {message}") from None
            h = walk.sample_period
            if h not in strides:
                try:
                    strides[h] = output_stride(self.rate, h, walk)
                except ConfigError as exc:
                    raise ConfigError(f"{self.source}: {exc}") from None
            dae = make_dae(walk, robot)
            t = dae.gait.times()
            horizon = None
            if self.horizon is not None and self.horizon < walk.n_steps:
                horizon = check_horizon(self.horizon, walk.n_steps)
            if horizon is None:  # first: the checks below go over every sample of a walk that may not fit
                try:
                    check_memory(dae, t)
                except WalkgenError as exc:
                    raise type(exc)(f"{where}: {exc}; a dataset's 'horizon' plans long walks in bounded "
                                    f"memory") from None
            try:
                check_walk(dae, t)  # the checks plan_walk makes before solving
                if horizon is None:  # (receding horizons check each horizon's pendulum themselves)
                    check_pendulum(dae, t, initial_guess(dae, t, standing_guess(dae)))
            except UnreachableStepError as exc:
                origin = walk.commands.origin(exc.step, walk.single_support + walk.double_support) if exc.step else ""
                raise UnreachableStepError(f"{where}: {exc}" + (f"; {origin}" if origin else ""), step=exc.step,
                                           excess=exc.excess) from None
            inputs = inputs_sha256(walk, identity, self.rate, horizon)
            entry = Entry(id=inputs[:16], name=name, walk=walk.to_dict(), schedule=schedule, horizon=horizon,
                          rate=self.rate, stride=strides[h], inputs_sha256=inputs,
                          file=f"{PLANS_FOLDER}/{inputs[:16]}.npz", duration_s=round(float(t[-1]), 9),
                          footsteps=walk.n_steps)
            if entry.id in seen:
                raise ConfigError(f"{where}: the same walk as {seen[entry.id]!r} (the same commands, duration and "
                                  f"options): a value listed twice in [grid], or a schedule given twice?")
            seen[entry.id] = name
            entries.append(entry)
        if self.horizon is not None and not any(e.horizon for e in entries):
            most = max(e.footsteps for e in entries)
            raise ConfigError(f"{self.source}: horizon = {self.horizon} would change nothing: the longest walk has "
                              f"{most} footsteps, and walks of at most {self.horizon} are planned whole; give a "
                              f"horizon below {most}, or none")
        return Dataset(self, tuple(entries), identity)


def _grid(grid, source: str) -> dict:
    if not isinstance(grid, Mapping):
        raise ConfigError(f"{source}: [grid] must be a table with keys {', '.join(GRID_KEYS)}, got {grid!r}")
    unknown = unknown_keys(grid, GRID_KEYS)
    if unknown:
        raise ConfigError(f"{source}: [grid] {unknown}; valid keys: {', '.join(GRID_KEYS)}")
    if "duration" not in grid:
        raise ConfigError(f"{source}: [grid] needs 'duration' [s]: how long each command drives the walk")
    out = {}
    for key in GRID_KEYS:
        values = grid.get(key, [0.0])
        values = list(values) if isinstance(values, (list, tuple)) else [values]
        if not values:
            raise ConfigError(f"{source}: [grid] {key} is an empty list")
        out[key] = [checked_number(v, f"{source}: [grid] {key} (value {i + 1})", positive=key == "duration")
                    for i, v in enumerate(values)]
    return out


def inputs_sha256(walk, robot_identity: dict, rate: float, horizon: int | None) -> str:
    """SHA-256 of what makes an entry's file: every value of the walk (the robot's defaults
    included; not the robot's path), the robot file's and its URDF's SHA-256, the rate and the
    horizon, and the reference-motion format's version."""
    record = {k: v for k, v in walk.record().items() if k not in ("robot", "given")}
    robot = {k: robot_identity.get(k) for k in ("name", "sha256", "urdf_sha256")}
    text = json.dumps({"walk": record, "robot": robot, "rate_hz": rate, "horizon": horizon,
                       "format_version": FORMAT_VERSION}, sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class Entry:
    """One walk of a dataset, checked: what a worker needs to plan it and write its file."""

    id: str
    name: str
    walk: dict  #: the walk description's keys (``WalkDescription.to_dict``)
    schedule: dict  #: its commands (``CommandSchedule.to_dict``)
    horizon: int | None  #: receding horizons of this many footsteps; None: planned whole
    rate: float  #: [Hz]
    stride: int  #: plan samples per output row
    inputs_sha256: str
    file: str  #: relative to the dataset's folder
    duration_s: float  #: [s] the whole walk (standing before and after included)
    footsteps: int


@dataclass(frozen=True)
class Dataset:
    """A checked dataset: its description, its entries in order, the robot's identity."""

    description: DatasetDescription
    entries: tuple
    robot: dict


def load_dataset(spec) -> Dataset:
    """A checked :class:`Dataset` from a dataset file path, a mapping of its keys or a
    :class:`DatasetDescription`."""
    if isinstance(spec, Dataset):
        return spec
    if isinstance(spec, DatasetDescription):
        return spec.check()
    if isinstance(spec, (str, os.PathLike)):
        return DatasetDescription.from_toml(spec).check()
    if isinstance(spec, Mapping):
        return DatasetDescription.from_mapping(spec).check()
    raise ConfigError(f"a dataset is a dataset file path, a mapping of its keys or a DatasetDescription, not "
                      f"{type(spec).__name__}")


# ---------------------------------------------------------------------- one entry
def run_entry(entry: Entry) -> dict:
    """Plan one entry (in a worker): ``{"record": ..., "npz": bytes}``, or ``{"record": ...}`` with
    status ``failed`` and the error's message when the plan failed (an error other than a
    :class:`~walkgen.errors.WalkgenError`, a bug, with ``"internal_error": true`` and its traceback:
    :func:`walkgen.batch.crash_record`)."""
    start = time.perf_counter()
    record = {"id": entry.id, "name": entry.name, "inputs_sha256": entry.inputs_sha256}
    try:
        walk = WalkDescription.from_mapping(entry.walk, source=entry.name)
        robot = load_robot(walk.robot)
        plan = plan_walk(walk, "bvp", robot=robot, horizon=entry.horizon)
        arrays = reference_motion(plan, robot, entry.stride, walk.commands)
    except WalkgenError as exc:
        return {"record": {**record, "status": "failed", "error": type(exc).__name__, "message": str(exc),
                           "wall_s": time.perf_counter() - start}}
    except Exception as exc:  # a bug: this entry's record says so, and the dataset goes on
        crash = crash_record(exc)
        return {"record": {**record, "status": "failed", "error": crash["error_type"], "message": crash["error"],
                           "internal_error": True, "traceback": crash["traceback"],
                           "wall_s": time.perf_counter() - start}}
    solver = plan.meta["solver"]
    summary = {"max_zmp_error_m": plan.max_zmp_error(), "max_constraint_residual": plan.max_constraint_residual(),
               "newton_iterations": solver.get("newton_iterations"),
               "horizons": len(plan.meta["receding_horizon"]["horizons"]) if plan.meta.get("receding_horizon") else 0}
    # (no timing in the file: the same inputs give the same bytes)
    head = header(arrays, robot.identity(), entry.rate, walk.sample_period, entry.stride,
                  {"name": entry.name, "inputs_sha256": entry.inputs_sha256, "commands": entry.schedule,
                   "walk": plan.meta["walk"], "footsteps": plan.meta["footsteps"], "plan": summary})
    data = npz_bytes(arrays, head)
    return {"record": {**record, "status": "ok", "file": entry.file, "samples": int(arrays["t"].size),
                       "duration_s": round(plan.duration, 9), **summary,
                       "planning_s": plan.meta["timings"]["total_s"], "wall_s": time.perf_counter() - start},
            "npz": data}


def _write_file(folder: Path, result: dict) -> dict:
    """The entry's record, its file written atomically first (when it has one) and its SHA-256 and
    size recorded."""
    rec = dict(result["record"])
    if "npz" in result:
        with atomic_path(folder / rec["file"]) as tmp:
            tmp.write_bytes(result["npz"])
        rec["file_sha256"] = hashlib.sha256(result["npz"]).hexdigest()
        rec["bytes"] = len(result["npz"])
    return rec


def plan_entry_into(job: tuple) -> dict:
    """Plan ``job = (entry, folder)`` in a local worker and write its file there: the record only
    goes back to the command. (A file's bytes sent back through the worker pool's pipe could be cut
    short by a worker ended mid-send on an interruption, leaving the pool's reader waiting for the
    rest of the message forever; a record is small.)"""
    entry, folder = job
    return _write_file(folder, run_entry(entry))


def _finish(folder: Path):
    """``finish`` of :func:`walkgen.batch.run_batch`: a Ray task's file (its bytes come back
    through Ray's object store) is written here, before its record is kept; a local worker's
    record is kept as it is (:func:`plan_entry_into` wrote the file)."""
    return lambda result: _write_file(folder, result) if "record" in result else result


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """The temporary files (``.NAME.PID.XXXX.tmp``) in ``folder`` of writes whose process is gone
    (a worker ended by an interruption before its rename): :func:`walkgen.atomic.remove_stale_temporaries`
    for each of their names."""
    names = {tmp.name[1:].rsplit(".", 3)[0] for tmp in folder.glob(".*.tmp") if tmp.name.count(".") >= 4}
    return [p for name in sorted(names) for p in remove_atomic_temporaries(folder / name)]


# ---------------------------------------------------------------------- the run
@dataclass(frozen=True)
class DatasetRun:
    """What :func:`run_dataset` did and where the dataset stands."""

    folder: Path
    entries: int  #: in the dataset
    planned: int  #: entries run now (ok or failed)
    skipped: int  #: entries already done before this run
    ok: int  #: entries with their file, in all
    failed: int  #: entries whose plan failed, in all (listed in the index with their message)
    pending: int  #: entries not run yet (``max_entries``)
    index: dict = field(repr=False, default_factory=dict)  #: index.json's content

    @property
    def complete(self) -> bool:
        """Every entry planned, none failed."""
        return self.ok == self.entries


def _latest(records: list[dict]) -> dict:
    """id -> the last record of each id (an entry planned again appends a newer record)."""
    return {r["id"]: r for r in records}


def _done(dataset: Dataset, folder: Path, retry_failed: bool) -> dict:
    """id -> record of the entries that need no new run: ok with their file there (of the size
    recorded), or failed (unless ``retry_failed``)."""
    ids = {e.id for e in dataset.entries}
    out = {}
    for i, rec in _latest(read_records(folder / ENTRIES_FILE)).items():
        if i not in ids:
            continue
        if rec.get("status") == "ok":
            path = folder / str(rec.get("file", ""))
            if path.is_file() and path.stat().st_size == rec.get("bytes"):
                out[i] = rec
        elif rec.get("status") == "failed" and not retry_failed:
            out[i] = rec
    return out


def pending_entries(dataset: Dataset, out_dir: str | os.PathLike, retry_failed: bool = False) -> list[Entry]:
    """The entries :func:`run_dataset` would plan in ``out_dir`` now."""
    done = _done(dataset, Path(out_dir), retry_failed)
    return [e for e in dataset.entries if e.id not in done]


def run_dataset(dataset, out_dir: str | os.PathLike, *, jobs: int | None = None, ray_address: str | None = None,
                max_entries: int | None = None, retry_failed: bool = False, show_progress: bool = True) -> DatasetRun:
    """Plan the entries of ``dataset`` (a :class:`Dataset`, or what :func:`load_dataset` takes)
    not yet done in ``out_dir`` (at most ``max_entries``), ``jobs`` processes at a time (default:
    every core) or as Ray tasks at ``ray_address`` (then ``jobs`` is refused: the cluster decides);
    then write the index (module docstring).
    SIGINT or SIGTERM raise :class:`walkgen.batch.BatchInterrupted`, the finished entries kept
    (the index is not rewritten then: run again to resume)."""
    dataset = load_dataset(dataset)
    if max_entries is not None and (isinstance(max_entries, bool) or not isinstance(max_entries, int)
                                    or max_entries < 0):
        raise ConfigError(f"max_entries must be a whole number >= 0, got {max_entries!r}")
    connect_runner(jobs, ray_address, "plans")  # before the folder is made: a bad address leaves nothing
    folder = Path(out_dir)
    (folder / PLANS_FOLDER).mkdir(parents=True, exist_ok=True)
    pending = pending_entries(dataset, folder, retry_failed)
    skipped = len(dataset.entries) - len(pending)
    if max_entries is not None:
        pending = pending[:max_entries]
    remove_stale_temporaries(folder / PLANS_FOLDER)
    failed = lambda records: f"{sum(r['status'] == 'failed' for r in records)} failed"
    task, items = (run_entry, pending) if ray_address else (plan_entry_into, [(e, folder) for e in pending])
    run_batch(task, items, folder / ENTRIES_FILE, jobs=jobs, ray_address=ray_address, finish=_finish(folder),
              show_progress=show_progress, desc="plans", unit="plan", postfix=failed)
    latest = _latest(read_records(folder / ENTRIES_FILE))
    index = write_index(dataset, folder, {i: latest[i] for i in _done(dataset, folder, False)})
    counts = {s: sum(e["status"] == s for e in index["entries"]) for s in ("ok", "failed", "pending")}
    return DatasetRun(folder, len(dataset.entries), len(pending), skipped, counts["ok"], counts["failed"],
                      counts["pending"], index)


# ---------------------------------------------------------------------- the index
def write_index(dataset: Dataset, folder: Path, records: dict) -> dict:
    """Write ``index.json`` and ``index.csv`` (atomically, together, index.json last) listing every
    entry of ``dataset`` with its record (``records``: id -> the entry's record; none: pending)."""
    rows = []
    for e in dataset.entries:
        rec = records.get(e.id, {})
        status = rec.get("status", "pending")
        rows.append({"id": e.id, "name": e.name, "status": status,
                     "file": e.file if status == "ok" else None, "file_sha256": rec.get("file_sha256"),
                     "bytes": rec.get("bytes"), "commands": e.schedule, "duration_s": e.duration_s,
                     "footsteps": e.footsteps, "samples": rec.get("samples"), "horizon": e.horizon,
                     "robot": dataset.robot["name"], "inputs_sha256": e.inputs_sha256,
                     "message": rec.get("message"), "error": rec.get("error"),
                     **{k: rec.get(k) for k in ("max_zmp_error_m", "newton_iterations", "planning_s", "wall_s")}})
    index = {"format": INDEX_FORMAT, "version": INDEX_VERSION, "dataset": dataset.description.source,
             "description": dataset.description.to_dict(), "robot": dataset.robot,
             "rate_hz": dataset.description.rate, "entries": rows}
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(INDEX_CSV_COLUMNS)
    for r in rows:
        commands = r["commands"]["command"]
        one = commands[0] if len(commands) == 1 else {}
        values = {**r, "vx": one.get("vx"), "vy": one.get("vy"), "wz": one.get("wz"),
                  "command_duration_s": r["commands"]["duration"],
                  "commands": "" if one else json.dumps(commands, sort_keys=True)}
        writer.writerow(["" if values.get(c) is None else values[c] for c in INDEX_CSV_COLUMNS])
    with atomic_files([folder / INDEX_CSV, folder / INDEX_JSON]) as (csv_tmp, json_tmp):
        csv_tmp.write_text(buf.getvalue())
        json_tmp.write_text(json_text(index))
    return index

