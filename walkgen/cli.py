"""Command line: ``walkgen plan | validate | sweep | dataset | view | robot check``.

Exit codes: 0 success (for ``validate``: the robot walked), 1 a computation that ran and failed
(divergence, no convergence; for ``validate``: the robot fell), 2 bad input. User errors print
one message, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from walkgen.batch import BatchInterrupted
from walkgen.errors import ConfigError, DivergenceError, WalkgenError
from walkgen.outputs import SIM_CSV, VALIDATION_JSON, check_output_dir
from walkgen.planner import WalkDescription, plan_walk
from walkgen.planner.api import METHODS
from walkgen.planner.dataset import ENTRIES_FILE, INDEX_CSV, INDEX_JSON, load_dataset, run_dataset
from walkgen.planner.plan import read_plan_csv
from walkgen.planner.walk import STRAIGHT_WALK_KEYS
from walkgen.robot_check import check_robot
from walkgen.validation import ReplayOptions, print_validation_table, validate_plan_table
from walkgen.validation.perturbations import KINDS as PERTURBATION_KINDS
from walkgen.validation.perturbations import Perturbation, check_one_replay, checked_seed
from walkgen.validation.result import check_validation_folder
from walkgen.validation.sweep import (
    FIGURE_FILE,
    ROBUSTNESS_FILE,
    TRIALS_FILE,
    SweepInterrupted,
    estimated_seconds,
    load_sweep,
    pending_trials,
    run_sweep,
)
from walkgen.viz.recording import record_plan, viewer_executable
from walkgen.viz.robustness import plot_robustness


def package_version() -> str:
    """The installed walkgen's version (from the package metadata)."""
    try:
        return version("walkgen")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def _progress(quiet: bool):
    if quiet:
        return lambda msg: None
    return lambda msg: print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------- plan
def cmd_plan(args: argparse.Namespace) -> int:
    flags = {"steps": args.steps, "step_length": args.step_length, "first_foot": args.first_foot,
             "sample_period": args.sample_period, "robot": args.robot}
    flags = {k: v for k, v in flags.items() if v is not None}
    data = WalkDescription.read_toml(args.config) if args.config else {}
    made = "[[footstep]] tables" if "footstep" in data else "[[command]] tables" if "command" in data else None
    straight = [k for k in STRAIGHT_WALK_KEYS if k in flags and (k != "first_foot" or "footstep" in data)]
    if made and straight:  # the file's message would blame the file for a flag
        raise ConfigError(f"--{straight[0].replace('_', '-')} makes a straight walk, and {args.config} walks its "
                          f"{made}: leave --{straight[0].replace('_', '-')} out")
    flags.update(_velocity_flags(args, data))
    walk = WalkDescription.from_mapping({**data, **flags}, source=args.config or "command line")
    out = check_output_dir(args.output)
    progress = _progress(args.quiet)
    straight = not (walk.footsteps or walk.commands)
    what = f"{walk.steps} steps of {walk.step_length} m" if straight else f"{walk.n_steps} footsteps"
    progress(f"planning {what} on {walk.robot} by {args.method} ...")
    try:
        plan = plan_walk(walk, args.method, progress=progress, horizon=args.horizon)
    except DivergenceError as exc:
        if args.keep_partial and exc.partial is not None:
            exc.partial.write(out)
            print(f"partial plan up to t = {exc.partial.t[-1]:.3f} s written to {out}", file=sys.stderr)
        raise
    files = plan.write(out)
    print_plan_summary(plan)
    print(f"wrote {files.csv} and {files.json}")
    if files.removed:
        print(f"removed the files of the plan {out} held before: {', '.join(p.name for p in files.removed)}")
    return 0


def _velocity_flags(args: argparse.Namespace, data: dict) -> dict:
    """``--velocity VX,VY,WZ`` (one command from t = 0, replacing the file's) and ``--duration T``."""
    out = {}
    if args.velocity is not None:
        parts = args.velocity.split(",")
        try:
            if len(parts) != 3:
                raise ValueError
            vx, vy, wz = (float(p) for p in parts)
        except ValueError:
            raise ConfigError(f"--velocity {args.velocity!r}: expected three numbers VX,VY,WZ (forward and sideways "
                              f"speed [m/s], turning rate [rad/s]), e.g. 0.2,0,0.1") from None
        if args.duration is None:
            raise ConfigError("--velocity needs --duration T: how long [s] the robot walks at that velocity")
        out["command"] = [{"t": 0.0, "vx": vx, "vy": vy, "wz": wz}]
        data.pop("commands", None)
    if args.duration is not None:
        if args.velocity is None and "command" not in data and "commands" not in data:
            raise ConfigError("--duration is the length of a command schedule: give --velocity VX,VY,WZ or a walk "
                              "file with [[command]] tables")
        out["duration"] = args.duration
    return out


def print_plan_summary(plan) -> None:
    s = plan.summary()
    meta = plan.meta
    iters = meta["solver"].get("newton_iterations", "-")
    rows = [
        ("method", plan.method),
        ("steps", sum(1 for f in meta["footsteps"] if f["step"] > 0)),
        ("duration", f"{s['duration_s']:.3f} s ({s['samples']} samples at {s['sample_period_s'] * 1e3:g} ms)"),
        ("max |zmp_x - zmp_ref_x|" if plan.planar else "max |zmp - zmp_ref| (x, y)", f"{s['max_zmp_error_m']:.3e} m"),
        ("max constraint residual", f"{s['max_constraint_residual']:.3e}"),
        ("newton iterations", iters),
        *([("receding horizons", f"{len(meta['receding_horizon']['horizons'])} of "
            f"{meta['receding_horizon']['horizon_footsteps']} footsteps")] if meta.get("receding_horizon") else []),
        ("planning time", f"{meta['timings']['total_s']:.2f} s"),
    ]
    beyond = meta.get("joints_beyond_limits") or {}
    if beyond:
        rows.append(("joints beyond their limits", ", ".join(f"{j} by {e:.3f}" for j, e in beyond.items())
                     + " (the MuJoCo replay enforces the limits)"))
    effort = meta.get("feedforward_effort") or {}
    ratio = effort.get("peak_over_limit_x") or {}
    if ratio:
        worst = max(ratio, key=ratio.get)
        over = effort.get("joints_over_limit") or []
        rows.append(("feed-forward / effort limit", f"{ratio[worst]:.2f} ({worst})" + (
            "; WARNING: over the limit: " + ", ".join(f"{j} {ratio[j]:.2f}x" for j in over)
            + " (the replay's drives saturate)" if over else "")))
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")


# ---------------------------------------------------------------------- validate
def cmd_validate(args: argparse.Namespace) -> int:
    stabilizer = None  # open loop; True: the robot's gains; a dict: these over the robot's
    if args.stabilizer or args.stabilizer_gain:
        stabilizer = dict(_gain(g) for g in args.stabilizer_gain or ()) or True
    # the replay options' own checks name their API keys (replan = true ...): the flags' here
    if args.commands is not None and len(args.commands) > 1:  # (append: argparse would keep the last alone)
        raise ConfigError(f"--commands given {len(args.commands)} times "
                          f"({', '.join(repr(c) for c in args.commands)}): the loop follows one schedule; give "
                          f"--commands once")
    commands = args.commands[0] if args.commands else None
    if not args.replan:
        for flag, value in (("--replan-budget", args.replan_budget), ("--replan-state", args.replan_state),
                            ("--commands", commands)):
            if value is not None:
                raise ConfigError(f"{flag} acts only when the replay replans: give --replan too, or leave {flag} out")
    elif stabilizer is None:
        raise ConfigError("--replan needs --stabilizer: each replanned walk is tracked by the walking stabilizer, "
                          "which holds the robot while a replan computes")
    options = ReplayOptions(feedforward=not args.no_feedforward, kp=args.kp, kd=args.kd, settle=args.settle,
                            robot=args.robot, stabilizer=stabilizer,
                            torque_limits=False if args.no_torque_limits else None,
                            replan=args.replan, replan_budget=args.replan_budget, replan_state=args.replan_state,
                            commands=commands)
    perturbations = [_perturbation(text) for text in args.perturb or ()]
    if args.seed is not None:
        checked_seed(args.seed, "--seed")
    check_one_replay(perturbations, stabilizer is not None, args.seed is not None, flags=True)
    table = read_plan_csv(args.plan)
    out = check_validation_folder(args.output if args.output is not None else Path(args.plan).parent, table.sha256)
    result = validate_plan_table(table, options, progress=_progress(args.quiet), perturbations=perturbations,
                                 seed=args.seed or 0)
    path = result.write(out)
    print_validation_table(result)
    print(f"wrote {path} (with {', '.join(result.written_files())})")
    if args.figures:
        # lazy: matplotlib is loaded only by the code that draws
        from walkgen.viz import read_validation, write_figures
        from walkgen.viz.recording import tracked_table

        validation = read_validation(out, table.sha256)
        drawn = write_figures(tracked_table(table, validation), out, validation, robot=args.robot)
        print(f"wrote {', '.join(Path(p).name for p in drawn.values())} in {out}")
    return 0 if result.walked else 1


def _perturbation(text: str) -> Perturbation:
    """KIND:KEY=VALUE,... of --perturb (numbers as numbers, the rest as words)."""
    kind, _, rest = text.partition(":")
    params = {}
    for item in filter(None, (i.strip() for i in rest.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--perturb {text!r}: expected KIND:KEY=VALUE,..., e.g. "
                              f"push:impulse=30,direction=forward")
        key = key.strip()
        if key in params:  # the last one silently won: scale=1,scale=2 ran scale 2
            raise ConfigError(f"--perturb {text!r}: key {key!r} is given twice ({params[key]!r} and "
                              f"{_word_or_number(value.strip())!r}); give each key once")
        params[key] = _word_or_number(value.strip())
    return Perturbation.make(kind.strip(), **params)


def _word_or_number(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _gain(text: str) -> tuple[str, float]:
    """NAME=VALUE of --stabilizer-gain."""
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise ConfigError(f"--stabilizer-gain {text!r}: expected NAME=NUMBER, e.g. dcm=2.5") from None


# ---------------------------------------------------------------------- sweep
#: [s] a sweep estimated to take longer than this is announced with its estimate before it starts
LONG_SWEEP_S = 3600.0


def _summarised_sweep(path: Path) -> str | None:
    """The sweep file a folder's robustness.json summarises (None: none, or not readable)."""
    try:
        return json.loads(path.read_text()).get("sweep")
    except (OSError, ValueError, AttributeError):
        return None


def cmd_sweep(args: argparse.Namespace) -> int:
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {args.jobs}")
    if args.max_trials is not None and args.max_trials < 0:
        raise ConfigError(f"--max-trials must not be negative, got {args.max_trials}")
    sweep = load_sweep(args.sweep)
    out = check_output_dir(args.output)
    before = _summarised_sweep(out / ROBUSTNESS_FILE)
    if before is not None and Path(before).resolve() != Path(sweep.path).resolve():
        print(f"walkgen sweep: note: {out / ROBUSTNESS_FILE} and {FIGURE_FILE} summarised sweep file {before}; they "
              f"will summarise {sweep.path} (its trials; {TRIALS_FILE} keeps the other file's too)", file=sys.stderr)
    pending = pending_trials(sweep, out, args.max_trials)
    seconds = estimated_seconds(sweep, pending, None if args.ray else args.jobs)
    if seconds > LONG_SWEEP_S:
        where = "on as many cores as this machine's" if args.ray else f"on {args.jobs or os.cpu_count() or 1} processes"
        print(f"walkgen sweep: warning: {pending} trials to run, about {seconds / 3600:.1f} h {where} (a rough "
              f"estimate from the plans' durations); Ctrl-C stops it and keeps the finished trials, "
              f"--max-trials N runs a part", file=sys.stderr, flush=True)
    try:
        result = run_sweep(sweep, out, jobs=args.jobs, max_trials=args.max_trials, show_progress=not args.quiet,
                           ray_address=args.ray)
    except SweepInterrupted as exc:
        print(f"walkgen sweep: interrupted ({exc}): the unfinished trials were cancelled; "
              f"{exc.recorded} trials of this run are recorded in {out / TRIALS_FILE}: run the same command "
              f"again to resume", file=sys.stderr, flush=True)
        return 130

    plot_robustness(result["robustness"], out / FIGURE_FILE)
    print(f"{result['done']} trials run, {result['skipped']} already in {out / TRIALS_FILE}, "
          f"{result['remaining']} left")
    for label, plan in result["robustness"]["plans"].items():
        for direction, phases in plan["largest_push"].items():
            for phase, r in phases.items():
                s = r["largest_survived_Ns"]
                more = (" (no fall on the grid)" if r["no_fall_on_grid"] else
                        "" if r["first_fall_Ns"] is None else f", first fall {r['first_fall_Ns']:g} N s")
                if r["errors_Ns"]:
                    more += f"; {', '.join(f'{i:g}' for i in r['errors_Ns'])} N s ended in an error (no result)"
                if r.get("pending_Ns"):
                    more += f"; {', '.join(f'{i:g}' for i in r['pending_Ns'])} N s not run yet"
                print(f"  {label}: largest push survived {direction}, {phase}: "
                      f"{'none' if s is None else f'{s:g} N s'}{more}")
    print(f"wrote {out / TRIALS_FILE}, {out / ROBUSTNESS_FILE} and {out / FIGURE_FILE}")
    if result["remaining"]:
        print(f"{result['remaining']} trials not run yet: run the same command again to resume")
    errors = result["errors"]
    trials = {t.id: t for t in sweep.trials}
    for r in errors[:SWEEP_ERRORS_SHOWN]:
        t = trials[r["id"]]
        what = "nominal" if t.perturbation is None else t.perturbation.label()
        print(f"  error in trial {r['id']} ({t.label}, {what}): {r['error']}", file=sys.stderr)
    if len(errors) > SWEEP_ERRORS_SHOWN:
        print(f"  ... and {len(errors) - SWEEP_ERRORS_SHOWN} more (\"verdict\": \"error\" in {out / TRIALS_FILE})",
              file=sys.stderr)
    internal = sum(bool(r.get("internal_error")) for r in errors)
    if internal:
        print(f"walkgen sweep: {internal} of the trials failed on an internal error (a walkgen bug; each record in "
              f"{out / TRIALS_FILE} has its traceback); the other trials are recorded, and the same command run "
              f"again runs those trials again", file=sys.stderr)
        return 1
    return 0


#: how many of the trials that ended in an error ``walkgen sweep`` lists at its end
SWEEP_ERRORS_SHOWN = 10


# ---------------------------------------------------------------------- dataset
def cmd_dataset(args: argparse.Namespace) -> int:
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {args.jobs}")
    if args.max_entries is not None and args.max_entries < 0:
        raise ConfigError(f"--max-entries must not be negative, got {args.max_entries}")
    dataset = load_dataset(args.file)  # every entry checked: nothing is planned for a bad file
    out = check_output_dir(args.output)
    try:
        run = run_dataset(dataset, out, jobs=args.jobs, ray_address=args.ray, max_entries=args.max_entries,
                          retry_failed=args.retry_failed, show_progress=not args.quiet)
    except BatchInterrupted as exc:
        print(f"walkgen dataset: interrupted ({exc}): the unfinished plans were cancelled; {exc.recorded} plans "
              f"of this run are recorded in {out / ENTRIES_FILE}: run the same command again to resume",
              file=sys.stderr, flush=True)
        return 130
    print(f"{run.planned} plans run, {run.skipped} already in {out / ENTRIES_FILE}; {run.ok} of {run.entries} "
          f"entries planned, {run.failed} failed, {run.pending} not run yet")
    for e in run.index["entries"]:
        if e["status"] == "failed":
            print(f"  failed: {e['name']} ({e['id']}): {e['message']}")
    print(f"wrote {out / INDEX_JSON} and {out / INDEX_CSV}")
    if run.pending:
        print(f"{run.pending} entries not run yet: run the same command again to resume")
    if run.failed:
        print(f"walkgen dataset: {run.failed} of {run.entries} plans failed (listed in {out / INDEX_JSON} with "
              f"their messages)", file=sys.stderr)
        return 1
    return 0


# ---------------------------------------------------------------------- view
def cmd_view(args: argparse.Namespace) -> int:
    if args.no_validation and args.validation is not None:
        raise ConfigError(f"--validation {args.validation} and --no-validation ask for opposite things: give one")
    path = record_plan(args.plan, validation_dir=args.validation, output=args.output, spawn=args.spawn,
                       with_validation=not args.no_validation, robot=args.robot)
    folder = Path(args.plan).parent
    if not args.no_validation and args.validation is None and not (folder / VALIDATION_JSON).is_file():
        why = (f"{folder / SIM_CSV} has no {VALIDATION_JSON} beside it (a validation cut short?)"
               if (folder / SIM_CSV).is_file() else f"there is no {VALIDATION_JSON} beside it")
        print(f"drew the plan without a validation: {why}; to draw the MuJoCo run too: "
              f"{command('walkgen')} validate {args.plan}", file=sys.stderr)
    if path is not None:
        print(f"wrote {path}; open it with: {viewer_executable() or 'rerun'} {path}")
    return 0


def command(name: str) -> str:
    """How to run this installation's ``name`` (walkgen, rerun): bare when it is on PATH, else its
    path beside this Python (a virtual environment that is not activated)."""
    beside = Path(sys.executable).parent / name
    on_path = shutil.which(name)
    if on_path and (not beside.is_file() or Path(on_path).resolve() == beside.resolve()):
        return name
    return str(beside) if beside.is_file() else name


# ---------------------------------------------------------------------- robot check
def cmd_robot_check(args: argparse.Namespace) -> int:
    check = check_robot(args.robot)
    rows = check.lines()
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    print(f"robot {check.robot.name!r}: check passed")
    return 0


def add_robot_parser(sub) -> None:
    p = sub.add_parser("robot", help="robot descriptions: check one")
    rsub = p.add_subparsers(dest="robot_command", required=True)
    c = rsub.add_parser("check", help="load a robot (name or FILE.toml) and say whether it can stand and step",
                        description="Load a robot description and print its mass, leg length, soles, the standing "
                                    "centre of mass over the support polygon and the reach of a step. Exit 0: the "
                                    "robot is usable; 2: a broken file (the missing key, frame, joint or file is "
                                    "named) "
                                    "or a robot that cannot stand or take its default step.")
    c.add_argument("robot", help="a registered robot name or a robot file PATH.toml (see docs/robots.md)")
    c.set_defaults(func=cmd_robot_check)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="walkgen", description="Biped walking patterns by the DAE method "
                                     "(Kang, Park, Yim 2005): plan, validate in MuJoCo, view in Rerun.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan a walk (the paper's DAE method)")
    p.add_argument("config", nargs="?", help="walk description (TOML); defaults to the paper's walk")
    p.add_argument("-o", "--output", default="out", help="output folder (default: out)")
    p.add_argument("--method", default="bvp", choices=list(METHODS),
                   help="; ".join(f"{m.name}: {m.summary}" for m in METHODS.values()))
    p.add_argument("--steps", type=int, help="number of steps (overrides the config)")
    p.add_argument("--step-length", type=float, help="step length [m] (overrides the config)")
    p.add_argument("--first-foot", choices=["left", "right"], help="the foot that swings first")
    p.add_argument("--sample-period", type=float, help="node spacing and plan.csv sampling [s]")
    p.add_argument("--velocity", metavar="VX,VY,WZ",
                   help="walk on a velocity command: forward and sideways speed [m/s], turning rate [rad/s] "
                        "(replaces the walk file's commands; needs --duration; see docs/footsteps.md)")
    p.add_argument("--duration", type=float, metavar="T", help="how long [s] the commands drive the walk")
    p.add_argument("--robot", help="robot: a registered name or a robot file PATH.toml (default: paper_biped)")
    p.add_argument("--horizon", type=int, metavar="N",
                   help="plan by receding horizons of N footsteps (long walks; docs/long-walks.md)")
    p.add_argument("--keep-partial", action="store_true", help="ivp: write the plan up to divergence")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("validate", help="replay a plan in MuJoCo with foot contact",
                       description="Replay a plan on the robot its plan.json names (or --robot) in MuJoCo with PD "
                                   "tracking and feed-forward; say whether the robot walked, walked off the "
                                   "plan, or fell. Exit 0: did not fall; 1: fell; 2: bad input.")
    p.add_argument("plan", help="plan.csv (any uniform sampling period)")
    p.add_argument("-o", "--output", default=None, help="output folder (default: beside the plan)")
    p.add_argument("--no-feedforward", action="store_true", help="PD tracking alone")
    p.add_argument("--figures", action="store_true",
                   help="also draw the figures (the paper's, the footsteps, the CoP check) into the output folder; "
                        "a replanned replay's are of the plan it tracked")
    p.add_argument("--no-torque-limits", action="store_true",
                   help="unlimited actuators (for studies); by default each saturates at its effort limit")
    p.add_argument("--kp", type=float, default=None,
                   help="PD stiffness [N m/rad] of every joint (default: the robot's gains per joint group)")
    p.add_argument("--kd", type=float, default=None, help="PD damping [N m s/rad] of every joint")
    p.add_argument("--settle", type=float, default=None, help="simulated time after the plan [s]")
    p.add_argument("--robot", default=None, help="robot (name or PATH.toml); default: the one plan.json names")
    p.add_argument("--stabilizer", action="store_true",
                   help="run the walking stabilizer (DCM feedback, CoM admittance, foot damping, step adjustment) "
                        "on top of the plan, from encoders, IMU and foot force sensors")
    p.add_argument("--stabilizer-gain", action="append", metavar="NAME=VALUE",
                   help="a stabilizer gain (implies --stabilizer; see walkgen.validation.stabilizer)")
    p.add_argument("--replan", action="store_true",
                   help="replan the walk in the loop at each touchdown and when the DCM leaves its band, from the "
                        "robot's state (needs --stabilizer; see walkgen.validation.replanning)")
    p.add_argument("--replan-budget", type=float, default=None, metavar="S",
                   help="simulated time a replan takes before its plan takes effect [s] (with --replan; "
                        "default 0.1)")
    p.add_argument("--replan-state", default=None, metavar="SOURCE",
                   help="where the replanner's state comes from (with --replan): estimator (the state estimated "
                        "from the sensors, the default) or simulation (MuJoCo's state)")
    p.add_argument("--commands", action="append", default=None, metavar="FILE.toml",
                   help="a velocity command schedule ([[command]] tables, optional duration) followed in the loop: "
                        "the remaining footsteps regenerated at the next touchdown after each command (with "
                        "--replan, once; see walkgen.validation.commanded)")
    p.add_argument("--perturb", action="append", metavar="KIND:KEY=VALUE,...",
                   help="a perturbation of the replay, as a sweep file's (repeatable; each key once), e.g. "
                        "push:impulse=30,direction=forward,phase=mid_single_support,step=2 or sensor_noise:scale=1 "
                        "(kinds: " + ", ".join(PERTURBATION_KINDS) + "; see walkgen.validation.perturbations)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of what a perturbation draws at random (sensor noise; a whole number >= 0, default 0)")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("sweep", help="replay plans over a grid of perturbations (pushes, model errors, friction)",
                       description="Replay every (plan, perturbation) trial of a sweep file in MuJoCo, in separate "
                                   "processes; append each result to DIR/trials.jsonl (an interrupted sweep "
                                   "resumes, skipping the trials there); write DIR/robustness.json and "
                                   "DIR/robustness.png. Exit 0: the sweep ran; 1: it ran, but a trial failed on an "
                                   "internal error (a bug: its traceback is in its record; the others are "
                                   "recorded); 2: a bad sweep file (nothing run).")
    p.add_argument("sweep", help="sweep file (TOML; see walkgen.validation.sweep)")
    p.add_argument("-o", "--output", default="sweep", help="output folder (default: sweep)")
    p.add_argument("--jobs", type=int, default=None, help="processes at a time (default: every core)")
    p.add_argument("--max-trials", type=int, default=None, help="run at most this many new trials, then stop")
    p.add_argument("--ray", default=None, metavar="ADDRESS|auto",
                   help="run the trials as tasks on a Ray cluster (pip install 'walkgen[cluster]')")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("dataset", help="plan a grid of velocity commands into a folder of reference motions",
                       description="Plan every entry of a dataset file (a grid of velocity commands and/or command "
                                   "schedules) and write each as DIR/plans/ID.npz (named arrays at the file's rate, "
                                   "numpy-loadable), DIR/index.json and DIR/index.csv; resumable from "
                                   "DIR/entries.jsonl (docs/dataset.md). Exit 0: every entry planned; 1: some plans "
                                   "failed (listed in the index); 2: a bad dataset file (nothing planned).")
    p.add_argument("file", help="dataset file (TOML; see docs/dataset.md)")
    p.add_argument("-o", "--output", default="dataset", help="output folder (default: dataset)")
    p.add_argument("--jobs", type=int, default=None, help="processes at a time (default: every core)")
    p.add_argument("--max-entries", type=int, default=None, help="plan at most this many new entries, then stop")
    p.add_argument("--retry-failed", action="store_true", help="plan the entries recorded as failed again")
    p.add_argument("--ray", default=None, metavar="ADDRESS|auto",
                   help="plan the entries as tasks on a Ray cluster (pip install 'walkgen[cluster]')")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_dataset)

    p = sub.add_parser("view", help="write (or show) a Rerun recording of a plan")
    p.add_argument("plan", help="plan.csv")
    p.add_argument("--validation", default=None, help="folder with validation.json and the simulated run "
                   "(default: the plan's folder, when it holds a validation of this plan)")
    p.add_argument("--no-validation", action="store_true", help="draw the plan alone")
    p.add_argument("-o", "--output", default=None, help="recording path (default: walk.rrd beside the plan)")
    p.add_argument("--spawn", action="store_true", help="open the Rerun viewer instead of saving")
    p.add_argument("--robot", default=None, help="robot (name or PATH.toml); default: the one plan.json names")
    p.set_defaults(func=cmd_view)

    add_robot_parser(sub)
    return parser


def positive_int(text: str) -> int:
    """An argparse type: a whole number >= 1 (a count of repeats, processes, footsteps)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"a whole number >= 1, got {value}")
    return value


def guarded(prog: str, func, *args) -> int:
    """Run ``func(*args)``; a WalkgenError becomes one message and its exit code, no traceback."""
    try:
        return func(*args)
    except WalkgenError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return guarded(f"walkgen {args.command}", args.func, args)


if __name__ == "__main__":
    sys.exit(main())
