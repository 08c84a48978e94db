"""Robustness sweeps: replay plans over a grid of perturbations, trial by trial, resumably.

A sweep file (TOML)::

    seed = 0                                  # of the sensor noise drawn (default 0), recorded with every trial
    plans = ["bvp/plan.csv", "preview/plan.csv"]   # relative to the sweep file
    stabilizer = [false, true]                # open loop, with the stabilizer, or both (default false)
    replan = [false, true]                    # the stabilized trials also with replanning (default false)
    replan_budget = [0.1, 0.35]               # [s] replanned trials at each compute budget (default: the replay's)
    sensor_noise_scales = [0, 1]              # stabilized trials on perfect and on the robot's own sensors (0-100)

    [stabilizer_gains]                        # optional: gains other than the defaults
    dcm = 2.5

    [[push]]                                  # one table per grid; a list is an axis of the grid
    impulse = [0, 2, 4, 6, 8]                 # [N s]
    direction = ["forward", "backward"]
    phase = ["mid_single_support", "start_double_support"]
    step = 1

    [[mass]]
    group = ["trunk", "legs"]
    scale = [0.9, 1.1]

    [[friction]]
    mu = [0.3, 0.6]

The tables are the perturbation kinds of :mod:`walkgen.validation.perturbations`; every plan also
gets one nominal trial (no perturbation). With ``stabilizer = [false, true]`` every trial runs
twice, open loop and with the stabilizer (:mod:`walkgen.validation.stabilizer`); the results
name the second ``"<plan> + stabilizer"``. With ``replan = [false, true]`` every stabilized trial
also runs with the walk replanned in the loop (:mod:`walkgen.validation.replanning`), named
``"<plan> + stabilizer + replanning"``; replanning needs the stabilizer, so ``replan = true``
without ``stabilizer = true`` is refused, and open-loop trials are not replanned.
``replan_budget`` (a number or a list, [s]; needs ``replan = true``) runs every replanned trial
once per compute budget (:data:`~walkgen.validation.replanning.DEFAULT_REPLAN_BUDGET` without it),
named ``"<plan> + stabilizer + replanning, budget B s"``. With
``sensor_noise_scales = [0, 1]`` (scales of the robot's
sensor noise, :mod:`walkgen.models.sensors`; default ``[0]``) every stabilized trial runs once per
scale, on the robot's sensors with every noise times it (the ``sensor_noise`` perturbation, drawn
from the seed); the results name them ``"<plan> + stabilizer, sensors x1"`` (an open-loop replay
reads no sensor, so a scale needs ``stabilizer = true``). A ``[[sensor_noise]]`` table likewise acts
only on stabilized trials: without ``stabilizer = true`` it is refused, and with
``stabilizer = [false, true]`` its trials run with the stabilizer only (an open-loop one would
repeat the nominal trial; the open-loop rows have no ``sensor_noise`` class). ``seed`` seeds the
noise the stabilized trials draw (``sensor_noise_scales`` or a ``[[sensor_noise]]`` scale above
0; a grid of scales [0, 1] draws at 1); a ``seed`` given when no trial draws anything is refused,
as ``walkgen validate --seed`` is. Everything is checked before any trial runs
(:func:`load_sweep`): an unknown key or kind, a value out of range, a plan that does not exist,
a sideways push on a planar robot, a push at a footstep the plan does not have, a push whose
``duration`` is not a whole number of simulation steps (it would deliver another impulse than
asked), ``[stabilizer_gains]`` without ``stabilizer = [true]``, a gain of a control law the
robot's gains turn off (either would change nothing): :class:`ConfigError`.

Each trial has a stable id (a hash of the plan's SHA-256, the perturbation and the seed). The
runner (:func:`run_sweep`) replays the trials not yet in ``DIR/trials.jsonl`` in separate
processes (or as tasks on a Ray cluster) and appends each result as one JSON line as it
finishes; an interrupted sweep resumes from that file. SIGINT (Ctrl-C) or SIGTERM cancels the
trials not finished, ends the worker processes (or cancels the Ray tasks) and exits 130 within a
fraction of a second, the finished trials' records kept; a second signal ends it at once. A
replay is deterministic (MuJoCo on one thread; what is drawn at random, the ``sensor_noise``
perturbation's noise, comes from a generator seeded with the sweep's ``seed``), so a trial
gives the same record every time, except its ``wall_s`` and each replan's ``compute_s`` (wall times,
recorded, not simulated: the walk is the same), and another seed draws other noise.
A trial whose replay cannot be made (a :class:`~walkgen.errors.WalkgenError`) is recorded with
``"verdict": "error"`` and its message; one that fails on anything else, a walkgen bug, is
recorded so too, with ``"internal_error": true`` and its traceback, and the sweep goes on (one
trial's bug does not lose the others); the next run of the same sweep runs such trials again.

:func:`robustness` then finds, per plan, direction and phase, the largest push survived: the
largest impulse of the grid *below the first fall* (falls are not monotonic in the impulse, so a
bisection bound can overstate it), for every combination of the other push parameters (a
duration other than 0.1 s is named in the case: ``"mid_single_support, step 2, 0.05 s"``), and
the pass rate (did not fall) per perturbation class. A push whose trial ended in an error has no
result: the largest push survived stops below it too, the case lists it (``errors_Ns``), and
it is not "no fall on the grid".
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

from walkgen.atomic import write_json
from walkgen.batch import BatchInterrupted, connect_runner, crash_record, drop_records, read_records, run_batch
from walkgen.errors import ConfigError, WalkgenError
from walkgen.inputs import read_toml
from walkgen.planner.plan import read_plan_csv
from walkgen.planner.replan import check_replannable
from walkgen.validation.api import check_sensor_timing, validate_plan_table
from walkgen.validation.options import DEFAULT_SETTLE, ReplayOptions, simulation_step, stabilizer_gains
from walkgen.validation.perturbations import KINDS, PUSH_DURATION, Perturbation, check_push_steps, checked_seed
from walkgen.validation.replanning import DEFAULT_REPLAN_BUDGET
from walkgen.validation.robots import replay_robot_for
from walkgen.validation.stabilizer import StabilizerGains

TRIALS_FILE = "trials.jsonl"
ROBUSTNESS_FILE = "robustness.json"
FIGURE_FILE = "robustness.png"
TOP_KEYS = ("seed", "plans", "stabilizer", "stabilizer_gains", "replan", "replan_budget", "sensor_noise_scales",
            *KINDS)
STABILIZED = " + stabilizer"
REPLANNED = " + replanning"  #: after STABILIZED in the label of a trial that replans
#: replays' real-time factors on one core of the 2-core development machine (README: the paper
#: biped's 10-step walk 20x, Talos's 6-step walk 8x), for :func:`estimated_seconds`
REAL_TIME_FACTOR = {True: 20.0, False: 8.0}
#: [s] setting a trial up: reading the plan, building the MuJoCo model and the reference
TRIAL_OVERHEAD = 1.0


@dataclass(frozen=True)
class Trial:
    """One replay of the sweep: a plan and a perturbation (None: nominal)."""

    id: str
    plan: str  #: path of the plan.csv
    plan_label: str  #: as the sweep file names it
    plan_sha256: str
    perturbation: Perturbation | None
    seed: int
    stabilizer: StabilizerGains | None = None  #: None: open loop
    replan: bool = False  #: the walk replanned in the loop (with the stabilizer)
    sensor_noise: float = 0.0  #: the robot's sensor noise times this (stabilized trials; 0: perfect sensors)
    replan_budget: float | None = None  #: [s] the replanner's compute budget (None: the replay's default)

    @property
    def label(self) -> str:
        """The plan's label, with `` + stabilizer`` when the stabilizer runs, `` + replanning`` when
        the loop replans and ``, sensors xK`` when its sensors are noisy."""
        noise = f", sensors x{self.sensor_noise:g}" if self.sensor_noise else ""
        budget = f", budget {self.replan_budget:g} s" if self.replan_budget is not None else ""
        return (self.plan_label + ("" if self.stabilizer is None else STABILIZED)
                + (REPLANNED + budget if self.replan else "") + ("" if self.stabilizer is None else noise))

    @property
    def kind(self) -> str:
        return "nominal" if self.perturbation is None else self.perturbation.kind

    @property
    def budget_in_force(self) -> float | None:
        """[s] the compute budget a replanned trial's replans take (the default when the file gives
        none); None for a trial that does not replan."""
        if not self.replan:
            return None
        return DEFAULT_REPLAN_BUDGET if self.replan_budget is None else self.replan_budget


@dataclass(frozen=True)
class Sweep:
    """A checked sweep file: its plans and its trials, in the file's order."""

    path: Path
    seed: int
    plans: dict  #: label -> (path, sha256)
    trials: tuple
    stabilizer: tuple = (False,)  #: the settings each trial runs with, open loop and/or stabilized
    costs: dict = dataclasses.field(default_factory=dict)  #: label -> [s] a rough wall time of one of its trials


def trial_id(plan_sha256: str, perturbation: Perturbation | None, seed: int,
             stabilizer: StabilizerGains | None = None, sensor_noise: float = 0.0, replan: bool = False,
             replan_budget: float | None = None) -> str:
    key = [plan_sha256, None if perturbation is None else perturbation.to_dict(), seed]
    if stabilizer is not None:
        key.append(stabilizer.to_dict())
    if sensor_noise:
        key.append({"sensor_noise": float(sensor_noise)})
    if replan:  # only then: the ids of trials that do not replan stay as they were
        key.append("replan")
    if replan_budget is not None:  # only then, likewise
        key.append({"replan_budget": float(replan_budget)})
    text = json.dumps(key, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def grid(kind: str, table: dict) -> list[Perturbation]:
    """Every perturbation of one grid table: the Cartesian product of its list values."""
    if not isinstance(table, dict):
        raise ConfigError(f"[[{kind}]] must be a table of parameters")
    keys = list(table)
    axes = [v if isinstance(v, list) else [v] for v in table.values()]
    for key, axis in zip(keys, axes):
        if not axis:
            raise ConfigError(f"[[{kind}]] {key} is an empty list")
    return [Perturbation.make(kind, **dict(zip(keys, combo))) for combo in itertools.product(*axes)]


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read and check a sweep file (module docstring); nothing is replayed."""
    path = Path(path)
    data = read_toml(path, "sweep file")
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        keys = ", ".join(k for k in TOP_KEYS if k not in KINDS)
        raise ConfigError(f"sweep file {str(path)!r}: unknown key {', '.join(map(repr, unknown))}; the keys are "
                          f"{keys} and the perturbations {', '.join(KINDS)}")
    seed = checked_seed(data.get("seed", 0), f"sweep file {str(path)!r}: seed")
    plans = data.get("plans")
    if plans is None:
        raise ConfigError(f"sweep file {str(path)!r}: missing key 'plans' (the plan.csv paths to replay, e.g. "
                          f"plans = [\"out/plan.csv\"])")
    if isinstance(plans, str):
        plans = [plans]
    if plans == []:
        raise ConfigError(f"sweep file {str(path)!r}: plans lists no plan; give at least one plan.csv path")
    if not plans or not isinstance(plans, list) or not all(isinstance(p, str) for p in plans):
        raise ConfigError(f"sweep file {str(path)!r}: plans must be a list of plan.csv paths, got {plans!r}")
    settings = data.get("stabilizer", False)
    settings = settings if isinstance(settings, list) else [settings]
    if not settings or not all(isinstance(v, bool) for v in settings) or len(set(settings)) != len(settings):
        raise ConfigError(f"sweep file {str(path)!r}: stabilizer must be true, false or [false, true], "
                          f"got {data.get('stabilizer')!r}")
    gains_table = data.get("stabilizer_gains", {})
    if not isinstance(gains_table, dict):
        raise ConfigError(f"sweep file {str(path)!r}: [stabilizer_gains] must be a table of gains")
    if "stabilizer_gains" in data and True not in settings:
        raise ConfigError(f"sweep file {str(path)!r}: [stabilizer_gains] without the stabilizer would change "
                          f"nothing; add stabilizer = [true] (or [false, true]), or remove the table")
    replans = data.get("replan", False)
    replans = replans if isinstance(replans, list) else [replans]
    if not replans or not all(isinstance(v, bool) for v in replans) or len(set(replans)) != len(replans):
        raise ConfigError(f"sweep file {str(path)!r}: replan must be true, false or [false, true], "
                          f"got {data.get('replan')!r}")
    if True in replans and True not in settings:
        raise ConfigError(f"sweep file {str(path)!r}: replan = {data.get('replan')!r} needs the stabilizer (it "
                          f"tracks each replanned walk); add stabilizer = [true] (or [false, true])")
    budgets = data.get("replan_budget")
    if budgets is not None:
        budgets = budgets if isinstance(budgets, list) else [budgets]
        fine = all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= 10 for v in budgets)
        if not budgets or not fine or len(set(budgets)) != len(budgets):
            raise ConfigError(f"sweep file {str(path)!r}: replan_budget must be a compute budget [s] or a list of "
                              f"distinct ones, each above 0 and at most 10 s, got {data.get('replan_budget')!r}")
        if True not in replans:
            raise ConfigError(f"sweep file {str(path)!r}: replan_budget {data.get('replan_budget')!r} without "
                              f"replanning would change nothing; add replan = [true] (or [false, true])")
    budgets = [None] if budgets is None else [float(b) for b in budgets]
    try:
        StabilizerGains.from_dict(gains_table)
    except ConfigError as exc:
        raise ConfigError(f"sweep file {str(path)!r}: [stabilizer_gains]: {exc}") from None
    scales = data.get("sensor_noise_scales", [0])  # a list, as its message says (a number alone was taken)
    numbers = isinstance(scales, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                               and 0 <= v <= 100 for v in scales)
    if not scales or not numbers or len(set(scales)) != len(scales):
        raise ConfigError(f"sweep file {str(path)!r}: sensor_noise_scales must be a list of distinct scales of the "
                          f"robots' sensor noise between 0 and 100 (0: perfect sensors, 1: their own), got "
                          f"{data.get('sensor_noise_scales')!r}")
    if any(scales) and True not in settings:
        raise ConfigError(f"sweep file {str(path)!r}: sensor_noise_scales {scales!r} without the stabilizer would "
                          f"change nothing (an open-loop replay reads no sensor); add stabilizer = [true] or "
                          f"[false, true]")
    perturbations = []
    for kind in KINDS:
        tables = data.get(kind, [])
        for table in tables if isinstance(tables, list) else [tables]:
            try:
                perturbations.extend(grid(kind, table))
            except ConfigError as exc:  # named as every other error of the file is
                raise ConfigError(f"sweep file {str(path)!r}: {exc}") from None
    sensing = next((p for p in perturbations if p.reads_sensors), None)
    if sensing is not None and True not in settings:
        raise ConfigError(f"sweep file {str(path)!r}: [[{sensing.kind}]] acts on the sensors, which only the "
                          f"stabilizer reads (an open-loop trial reads none, and would repeat the nominal one); add "
                          f"stabilizer = [true] (or [false, true]: then it runs on the stabilized trials only), or "
                          f"remove the table")
    drawn = True in settings and (any(scales) or any(p.draws() for p in perturbations))
    if "seed" in data and not drawn:
        random = ", ".join(kind for kind, cls in KINDS.items() if cls.draws_at_random)
        raise ConfigError(f"sweep file {str(path)!r}: seed = {seed} seeds what a trial draws at random (the noise "
                          f"of a stabilized trial's sensors: sensor_noise_scales above 0, or a {random} table with "
                          f"a scale above 0), and none of this sweep's trials does: add one, or leave seed out")
    keys = [p.key() for p in perturbations]
    twice = next((p for p, k in zip(perturbations, keys) if keys.count(k) > 1), None)
    if twice is not None:  # the same trial twice: run twice and counted twice in the pass rates
        raise ConfigError(f"sweep file {str(path)!r}: the perturbation {twice.label()} is listed twice (a value "
                          f"given twice in a grid, or two tables that overlap); list each once")
    loaded, costs = {}, {}
    trials = []
    for label in plans:
        p = Path(label) if Path(label).is_absolute() else path.parent / label
        if p.is_dir():
            raise ConfigError(f"sweep file {str(path)!r}: plan {label!r} is a folder ({str(p)!r}); give its "
                              f"plan.csv ({label.rstrip('/')}/plan.csv)")
        if not p.is_file():
            raise ConfigError(f"sweep file {str(path)!r}: plan {label!r} does not exist ({str(p)!r})")
        try:
            table = read_plan_csv(p)
            rr = replay_robot_for(table)
        except WalkgenError as exc:
            raise ConfigError(f"sweep file {str(path)!r}: plan {label!r} cannot be replayed: {exc}") from None
        if True in replans:
            try:
                check_replannable(table)
            except WalkgenError as exc:
                raise ConfigError(f"sweep file {str(path)!r}: plan {label!r} cannot be replanned (replan = "
                                  f"{data.get('replan')!r}): {exc}") from None
        limits = rr.effort_limits
        step = simulation_step(table.dt, ReplayOptions().timestep)
        if True in settings:  # the stabilized trials read the robot's sensors at that step
            check_sensor_timing(rr.robot, step, f"sweep file {str(path)!r}, plan {label!r}: ")
        for pert in perturbations:
            if pert.kind == "torque_limit" and (limits is None or not all(map(math.isfinite, limits))):
                raise ConfigError(f"sweep file {str(path)!r}, plan {label!r}: torque_limit needs an effort limit "
                                  f"for every actuated joint, and robot {rr.name!r} has none")
            try:
                pert.check_for(rr.planar, table.meta)
                if pert.kind == "push":
                    check_push_steps(pert, step)
            except ConfigError as exc:
                raise ConfigError(f"sweep file {str(path)!r}, plan {label!r}: {exc}") from None
        if label in loaded:
            raise ConfigError(f"sweep file {str(path)!r}: plan {label!r} is listed twice")
        loaded[label] = (str(p), table.sha256)
        costs[label] = TRIAL_OVERHEAD + (float(table.t[-1] - table.t[0]) + DEFAULT_SETTLE) / REAL_TIME_FACTOR[rr.planar]
        gains = stabilizer_gains(rr.robot.replay.stabilizer, gains_table, rr.robot.label)
        for on, replan in [(s, rp) for s in settings for rp in (replans if s else (False,))]:
            stab = gains if on else None
            for noise in (scales if on else [0]):
                for budget in (budgets if replan else [None]):
                    for pert in (None, *perturbations):
                        if pert is not None and pert.reads_sensors and not on:
                            continue  # an open-loop trial reads no sensor: it would repeat the nominal one
                        trials.append(Trial(trial_id(table.sha256, pert, seed, stab, noise, replan, budget), str(p),
                                            label, table.sha256, pert, seed, stab, replan, float(noise), budget))
    return Sweep(path, seed, loaded, tuple(trials), tuple(settings), costs)


# ---------------------------------------------------------------------- one trial
def run_trial(trial: Trial) -> dict:
    """Replay one trial; its record (one line of trials.jsonl)."""
    start = time.perf_counter()
    record = {"id": trial.id, "plan": trial.plan_label, "plan_sha256": trial.plan_sha256, "seed": trial.seed,
              "class": trial.kind, "perturbation": None if trial.perturbation is None else trial.perturbation.to_dict(),
              "stabilizer": None if trial.stabilizer is None else trial.stabilizer.to_dict(), "replan": trial.replan}
    if trial.replan:  # the budget in force (the default's value when the sweep file gives none)
        record["replan_budget_s"] = trial.budget_in_force
    perturbations = () if trial.perturbation is None else (trial.perturbation,)
    if trial.sensor_noise:
        record["sensor_noise"] = trial.sensor_noise
        perturbations += (Perturbation.make("sensor_noise", scale=trial.sensor_noise),)
    try:
        result = validate_plan_table(read_plan_csv(trial.plan),
                                     ReplayOptions(stabilizer=trial.stabilizer, replan=trial.replan,
                                                   **({} if trial.replan_budget is None
                                                      else {"replan_budget": trial.replan_budget})),
                                     perturbations=perturbations, seed=trial.seed)
    except WalkgenError as exc:
        return {**record, "verdict": "error", "error": str(exc), "wall_s": time.perf_counter() - start}
    except Exception as exc:  # a bug: this trial's record says so, and the sweep goes on (module docstring)
        return {**record, "verdict": "error", **crash_record(exc), "wall_s": time.perf_counter() - start}
    m = result.metrics
    cop = {k: m[k] for k in ("cop_rms_error_m", "cop_x_rms_error_m", "cop_y_rms_error_m") if k in m}
    verdict = "fell" if not result.walked else ("walked" if result.followed_plan else "off the plan")
    return {**record, "verdict": verdict, "walked": result.walked, "followed_plan": result.followed_plan,
            "fall": None if result.walked else {"time_s": result.fall_time, "reason": result.fall_reason,
                                                "message": result.fall_message},
            "tracking_issue": result.tracking_issue if result.walked else None,
            **cop, "final_base_error_m": m["final_base_error_m"], "wall_s": time.perf_counter() - start,
            **({} if result.replans is None else {"replans": [
                {**{k: r[k] for k in ("t_s", "reason", "outcome", "budget_s", "effect_t_s", "compute_s",
                                      "capture_step_moved_m")},
                 **({"message": _short(r["message"])} if r.get("message") else {})}  # why the last plan was kept
                for r in result.replans]})}


#: characters of a replan's message a trial's record keeps (the loop's messages list every choice tried)
REPLAN_MESSAGE_CHARS = 400


def _short(text: str) -> str:
    return text if len(text) <= REPLAN_MESSAGE_CHARS else text[:REPLAN_MESSAGE_CHARS - 1] + "…"


# ---------------------------------------------------------------------- the results file
def read_trials(out_dir: str | os.PathLike) -> list[dict]:
    """The records of ``DIR/trials.jsonl``; a last line cut short by an interruption is dropped
    (and removed from the file, so that appending goes on cleanly): :func:`walkgen.batch.read_records`."""
    return read_records(Path(out_dir) / TRIALS_FILE)


# ---------------------------------------------------------------------- running the trials
#: SIGINT or SIGTERM during :func:`run_sweep` (:class:`walkgen.batch.BatchInterrupted`): the trials
#: not finished were cancelled and their workers ended; the records of the finished ones are in
#: ``trials.jsonl`` (``recorded`` of them in this run). The command line exits 130.
SweepInterrupted = BatchInterrupted


def run_sweep(sweep: Sweep, out_dir: str | os.PathLike, jobs: int | None = None, max_trials: int | None = None,
              show_progress: bool = True, ray_address: str | None = None) -> dict:
    """Run the trials of ``sweep`` not yet in ``DIR/trials.jsonl`` (at most ``max_trials`` of them),
    ``jobs`` processes at a time (default: every core), appending each record as it finishes; then
    write robustness.json from every record of this sweep (the figure:
    :func:`walkgen.viz.robustness.plot_robustness`). ``ray_address``: run the trials as Ray tasks
    instead; the records are the same. The runner is :func:`walkgen.batch.run_batch`. Returns
    ``{"done": n run now, "skipped": n already there, "remaining": n, "robustness": ...,
    "errors": the records of the trials that ended in an error (:func:`error_trials`)}``.

    A trial that ends in an error that is not a :class:`~walkgen.errors.WalkgenError` (a bug) is
    recorded with ``"internal_error": true`` and its traceback (:func:`walkgen.batch.crash_record`),
    and the sweep goes on; the next run of the same sweep runs it again.

    SIGINT or SIGTERM (in the main thread) cancels the trials not finished, ends the workers and
    raises :class:`SweepInterrupted`; the finished trials' records stay, and the same sweep run
    again resumes from them. A second signal ends the process at once."""
    connect_runner(jobs, ray_address, "trials")  # before the output folder is made: a bad address leaves nothing
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    forget_internal_errors(out)  # run again: a bug fixed since gives them a result
    pending = _pending(sweep, out)
    skipped = len(sweep.trials) - len(pending)
    if max_trials is not None:
        pending = pending[:max_trials]
    pass_rate = lambda records: f"pass rate {sum(r.get('walked', False) for r in records) / len(records):.0%}"
    run_batch(run_trial, pending, out / TRIALS_FILE, jobs=jobs, ray_address=ray_address,
              show_progress=show_progress, desc="trials", unit="trial", postfix=pass_rate)
    ids = {t.id for t in sweep.trials}
    records = [r for r in read_trials(out) if r["id"] in ids]
    remaining = len(ids - {r["id"] for r in records})
    summary = robustness(sweep, records)

    write_json(out / ROBUSTNESS_FILE, summary)
    return {"done": len(pending), "skipped": skipped, "remaining": remaining, "robustness": summary,
            "errors": error_trials(records)}


def _pending(sweep: Sweep, out: Path) -> list:
    done = {r["id"] for r in read_trials(out) if not r.get("internal_error")}
    return [t for t in sweep.trials if t.id not in done]


def forget_internal_errors(out_dir: str | os.PathLike) -> int:
    """Remove from ``DIR/trials.jsonl`` the records of trials that ended in an internal error
    (module docstring), which are then run again; how many were removed."""
    return drop_records(Path(out_dir) / TRIALS_FILE, lambda r: bool(r.get("internal_error")))


def error_trials(records: list[dict]) -> list[dict]:
    """The records (of ``trials.jsonl``) of trials that ended in an error, the internal ones first."""
    errors = [r for r in records if r.get("verdict") == "error"]
    return sorted(errors, key=lambda r: not r.get("internal_error"))


def pending_trials(sweep: Sweep, out_dir: str | os.PathLike, max_trials: int | None = None) -> int:
    """How many trials :func:`run_sweep` would run now (those not in ``DIR/trials.jsonl``)."""
    n = len(_pending(sweep, Path(out_dir)))
    return n if max_trials is None else min(n, max_trials)


def estimated_seconds(sweep: Sweep, trials: int | None = None, jobs: int | None = None) -> float:
    """[s] a rough wall time of ``trials`` of the sweep's trials (default: all) on ``jobs``
    processes (default: every core): each trial's replay at the real-time factors measured on one
    core (:data:`REAL_TIME_FACTOR`), plus :data:`TRIAL_OVERHEAD` to set it up."""
    jobs = jobs or os.cpu_count() or 1
    per_trial = [sweep.costs.get(t.plan_label, TRIAL_OVERHEAD) for t in sweep.trials]
    mean = sum(per_trial) / max(len(per_trial), 1)
    n = len(sweep.trials) if trials is None else trials
    return mean * n / min(jobs, max(n, 1))


# ---------------------------------------------------------------------- analysis
def largest_survived(impulses_fell: list[tuple[float, bool | None]], pending: tuple = ()) -> dict:
    """Largest impulse below the first fall on a grid of (impulse, fell) pairs; ``fell`` None: the
    trial ended in an error, so what it would have done is not known and the scan for the largest
    survived stops there too (``errors_Ns``), as it does at an impulse not run yet (``pending``: a
    sweep stopped early, ``pending_Ns``); ``no_fall_on_grid`` only when every trial has a result."""
    runs = [(i, fell, False) for i, fell in impulses_fell] + [(i, None, True) for i in pending]
    grid_ = sorted(runs, key=lambda run: run[0])
    largest, first_fall, stopped = None, None, False
    for impulse, fell, _ in grid_:
        if fell:
            first_fall = impulse
            break
        if fell is None:
            stopped = True
        if not stopped:
            largest = impulse
    errors = [i for i, fell, waiting in grid_ if fell is None and not waiting]
    survived_above = [i for i, fell, _ in grid_ if fell is False and first_fall is not None and i > first_fall]
    out = {"largest_survived_Ns": largest, "first_fall_Ns": first_fall,
           "no_fall_on_grid": first_fall is None and not errors and not pending, "errors_Ns": errors,
           "survived_above_first_fall_Ns": survived_above, "grid_Ns": [i for i, _, waiting in grid_ if not waiting]}
    if pending:
        out["pending_Ns"] = sorted(pending)
    return out


def push_case(params: dict) -> str:
    """The case a push's largest impulse survived is found for: every push parameter but the
    impulse (the grid's axis). ``"mid_single_support, step 2"``; a push of another duration than
    the default adds it: ``"mid_single_support, step 2, 0.05 s"``."""
    case = f"{params['phase']}, step {params['step']}"
    return case if params["duration"] == PUSH_DURATION else f"{case}, {params['duration']:g} s"


def robustness(sweep: Sweep, records: list[dict]) -> dict:
    """robustness.json: per plan, the largest push survived per direction and phase, and the pass
    rate per perturbation class, from the records (``trials.jsonl``) of this sweep's trials."""
    by_id = {r["id"]: r for r in records}
    plans = {}
    runs = {t.label: t for t in sweep.trials}  # each plan open loop, stabilized, replanning, per sensor noise
    for label, first in runs.items():
        path, sha = sweep.plans[first.plan_label]
        on = first.stabilizer is not None
        trials = [(t, by_id[t.id]) for t in sweep.trials if t.label == label and t.id in by_id]
        classes: dict = {}
        pushes: dict = {}
        waiting: dict = {}  # the pushes of the grid not run yet (a sweep stopped early): no boundary past them
        for t in sweep.trials:
            if t.label == label and t.kind == "push" and t.id not in by_id:
                a = t.perturbation.params
                waiting.setdefault((a["direction"], push_case(a), a["duration"]), []).append(a["impulse"])
        for t, r in trials:
            c = classes.setdefault(t.kind, {"trials": 0, "walked": 0, "followed_plan": 0, "fell": 0, "errors": 0})
            c["trials"] += 1
            c["walked"] += bool(r.get("walked"))
            c["followed_plan"] += bool(r.get("followed_plan"))
            c["fell"] += r["verdict"] == "fell"
            c["errors"] += r["verdict"] == "error"
            if t.kind == "push":
                a = t.perturbation.params
                key = (a["direction"], push_case(a), a["duration"])
                fell = None if r["verdict"] == "error" else r["verdict"] == "fell"
                pushes.setdefault(key, []).append((a["impulse"], fell))
        for c in classes.values():
            c["pass_rate"] = c["walked"] / c["trials"]
        largest: dict = {}
        for key in sorted(set(pushes) | set(waiting)):
            direction, case, duration = key
            largest.setdefault(direction, {})[case] = {**largest_survived(pushes.get(key, []),
                                                                          tuple(waiting.get(key, ()))),
                                                       "duration_s": duration}
        plans[label] = {"path": path, "sha256": sha, "stabilizer": on, "replan": first.replan,
                        "replan_budget_s": first.budget_in_force,
                        "sensor_noise": first.sensor_noise, "trials": len(trials), "largest_push": largest,
                        "pass_rate": dict(sorted(classes.items()))}
    return {"sweep": str(sweep.path), "seed": sweep.seed, "trials": len(sweep.trials),
            "trials_done": sum(p["trials"] for p in plans.values()), "plans": plans}


def display_name(label: str) -> str:
    """A plan's label for tables and figures: ``../../out/bvp/plan.csv + stabilizer`` ->
    ``bvp + stabilizer`` (the plan's folder)."""
    plan, plus, rest = label.partition(" + ")
    name = Path(plan).parent.name if Path(plan).name == "plan.csv" and Path(plan).parent.name else plan
    return name + (plus + rest if plus else "")
