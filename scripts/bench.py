#!/usr/bin/env python
"""Side-by-side benchmark: ZMP preview control (Kajita 2003) against the DAE planner.

    .venv/bin/python scripts/bench.py [--quick] [-o bench_out] [--no-mujoco] [--no-diagnostic]
                                      [--steps 4 10 20] [--step-lengths 0.25 0.36]
                                      [--single-support 0.6 0.8] [--methods bvp preview preview2]

For every walk (steps x step length x single-support time, paper's robot) and every method:
planning time (wall clock of ``plan_walk``, all plans one after another in this one process,
before any simulation), the multibody ZMP error of the written ``plan.csv`` against the desired
ZMP (max and RMS, by ``walkgen.planner.evaluate`` for every method: the same code judges all), and the
MuJoCo verdict (walked or fell) with the centre-of-pressure error (``validate``; skipped with a
note if it does not import). A method that cannot produce a plan for a walk (preview control's
base out of the legs' reach) is reported with its reason.

Diagnostic rows (``--no-diagnostic`` to leave them out), not methods of ``walkgen plan``:
``preview-base`` / ``preview2-base`` move the *base* along the cart-table's x (at its standing
offset from the CoM) instead of the multibody CoM; they show where the preview methods' error
comes from (``planner/preview.py``).

Writes into the output folder: ``bench.json`` (every number, the command, the machine),
``bench.md`` (the tables), ``bench_zmp_error.png`` (ZMP error over time per method for one walk)
and ``plans/<walk>/<method>/plan.csv`` (each plan judged, and its validation).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from walkgen.atomic import write_json, write_text  # noqa: E402
from walkgen.errors import WalkgenError  # noqa: E402
from walkgen.models import load_robot  # noqa: E402
from walkgen.outputs import check_output_dir  # noqa: E402
from walkgen.planner import WalkDescription, plan_walk  # noqa: E402
from walkgen.planner.evaluate import evaluate  # noqa: E402
from walkgen.planner.plan import library_versions, read_plan_csv  # noqa: E402

METHODS = ("bvp", "preview", "preview2")
DIAGNOSTIC = ("preview-base", "preview2-base")
LABEL = {"bvp": "DAE (bvp)", "preview": "preview", "preview2": "preview2",
         "preview-base": "preview, base follows (diag.)", "preview2-base": "preview2, base follows (diag.)"}


@dataclass
class Row:
    """One method on one walk."""

    walk: str
    steps: int
    step_length: float  #: [m]
    single_support: float  #: [s]
    method: str
    planned: bool = False
    failure: str = ""  #: why there is no plan
    planning_time_s: float = float("nan")
    nodes: int = 0
    zmp_max_m: float = float("nan")
    zmp_rms_m: float = float("nan")
    zmp_max_single_support_m: float = float("nan")
    knee_min_rad: float = float("nan")  #: least knee flexion of the plan (0: straight, singular)
    plan_csv: str = ""
    walked: bool | None = None  #: None: not simulated
    followed: bool | None = None  #: walked, and walked the plan (validate's followed_plan)
    mujoco_note: str = ""
    cop_rms_m: float = float("nan")  #: MuJoCo CoP - desired ZMP (zmp_ref_x), during the walk [m]
    cop_max_m: float = float("nan")
    cop_plan_rms_m: float = float("nan")  #: MuJoCo CoP - the plan's own ZMP (zmp_x): validate's metric [m]
    cop_plan_max_m: float = float("nan")
    extra: dict = field(default_factory=dict)


def walk_name(w: WalkDescription) -> str:
    return f"{w.steps}st_{w.step_length:.2f}m_ss{w.single_support:.1f}s"


def plan_diagnostic(walk: WalkDescription, two_stage: bool):
    """preview / preview2 with the base following the cart-table (see ``walkgen.planner.preview``)."""
    from walkgen.planner.api import _assemble, make_dae, standing_guess  # the same assembly as plan_walk's
    from walkgen.planner.feasibility import check_reach
    from walkgen.planner.preview import plan_preview

    dae = make_dae(walk)
    t = dae.gait.times()
    check_reach(dae, t)
    q, meta = plan_preview(dae, t, standing_guess(dae), two_stage, follow="base")
    return _assemble(dae, t, q, "preview2-base" if two_stage else "preview-base", meta)


def plan_one(walk: WalkDescription, method: str, folder: Path, robot) -> Row:
    row = Row(walk_name(walk), walk.steps, walk.step_length, walk.single_support, method)
    start = time.perf_counter()
    try:
        if method in DIAGNOSTIC:
            plan = plan_diagnostic(walk, two_stage=method.startswith("preview2"))
        else:
            plan = plan_walk(walk, method)
    except WalkgenError as exc:
        row.failure = f"{type(exc).__name__}: {exc}"
        row.extra["time_to_failure_s"] = time.perf_counter() - start
        return row
    row.planning_time_s = time.perf_counter() - start
    row.planned = True
    row.nodes = len(plan.t)
    plan.write(folder)
    row.plan_csv = str(folder / "plan.csv")
    table = read_plan_csv(row.plan_csv)
    ev = evaluate(table, robot)  # the one evaluator, from the file alone
    row.knee_min_rad = float(min(table.columns[k].min() for k in ("l_knee", "r_knee")))
    err = np.abs(ev.error[:, 0])
    single = ~(plan.contact[:, 0] & plan.contact[:, 1])
    row.zmp_max_m, row.zmp_rms_m = ev.max_error(), ev.rms_error()
    row.zmp_max_single_support_m = float(err[single].max()) if single.any() else float("nan")
    solver = plan.meta["solver"]
    if "stage1" in solver:
        row.extra["cart_table_zmp_error_max_m"] = solver["cart_table_zmp_error_max_m"]
    if "newton_iterations" in solver:
        row.extra["newton_iterations"] = solver["newton_iterations"]
    return row


def cop_against_desired(sim, table) -> tuple[float, float]:
    """RMS and max of the simulated CoP minus the *desired* ZMP over the walk (up to a fall) [m].

    ``validate`` measures the CoP against the plan's own ZMP column (is the plan physically what
    it says?); the benchmark's question is how close each method gets to the desired ZMP.
    """
    n = min(sim.walk_samples, table.t.size)
    if sim.fall is not None:
        n = min(n, int(np.searchsorted(sim.t, sim.fall.time, side="right")))
    cop = sim.cop[:n, 0]
    ok = np.isfinite(cop)
    if not ok.any():
        return float("nan"), float("nan")
    e = cop[ok] - table.columns["zmp_ref_x"][:n][ok]
    return float(np.sqrt(np.mean(e**2))), float(np.max(np.abs(e)))


def validate_rows(rows: list[Row], progress) -> str:
    """Fill the MuJoCo columns; returns a note ('' if validate was available)."""
    try:
        from walkgen.validation import ReplayOptions, validate_plan_file
    except Exception as exc:  # not there yet, or broken: the planning columns stand on their own
        note = f"MuJoCo columns empty: `validate` does not import ({type(exc).__name__}: {exc})"
        progress(note)
        return note
    todo = [r for r in rows if r.planned]
    for i, r in enumerate(todo, 1):
        start = time.perf_counter()
        try:
            result = validate_plan_file(r.plan_csv, ReplayOptions())
            result.write(Path(r.plan_csv).parent)
        except Exception as exc:
            r.mujoco_note = f"{type(exc).__name__}: {exc}"
            progress(f"[mujoco {i}/{len(todo)}] {r.walk} {r.method}: error {r.mujoco_note}")
            if not isinstance(exc, WalkgenError):
                traceback.print_exc()
            continue
        r.walked = bool(result.walked)
        r.followed = bool(result.followed_plan)
        r.cop_plan_rms_m = float(result.metrics.get("cop_rms_error_m", float("nan")))
        r.cop_plan_max_m = float(result.metrics.get("cop_max_error_m", float("nan")))
        r.cop_rms_m, r.cop_max_m = cop_against_desired(result.sim, read_plan_csv(r.plan_csv))
        if not r.walked:
            r.mujoco_note = result.verdict
        progress(f"[mujoco {i}/{len(todo)}] {r.walk} {r.method}: {result.verdict}, "
                 f"CoP - desired ZMP RMS {r.cop_rms_m * 1e3:.1f} mm, "
                 f"CoP - plan ZMP RMS {r.cop_plan_rms_m * 1e3:.1f} mm "
                 f"({time.perf_counter() - start:.1f} s)")
    return ""


# ---------------------------------------------------------------------- output
def _mm(x: float, digits: int = 1) -> str:
    if not np.isfinite(x):
        return "—"
    if abs(x) < 1e-6:
        return f"{x * 1e3:.0e}"
    return f"{x * 1e3:.{digits}f}"


def _verdict(r: Row) -> str:
    if r.walked is None:
        return "—" if r.planned else ""
    if not r.walked:
        return "**fell**"
    return "walked" if r.followed else "walked, off the plan"


def results_table(rows: list[Row]) -> str:
    head = ("| walk | method | planning time [s] | ZMP error max [mm] | ZMP error RMS [mm] "
            "| least knee bend [rad] | MuJoCo | CoP − desired ZMP, RMS / max [mm] | CoP − plan's ZMP, RMS [mm] |")
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        walk = f"{r.steps} × {r.step_length:.2f} m, SS {r.single_support:.1f} s"
        if not r.planned:
            reason = r.failure.split(": ", 1)[-1]
            short = reason.split(": with")[0].split(". ")[0]
            lines.append(f"| {walk} | {LABEL[r.method]} | — | no plan: {short} | | | | | |")
            continue
        lines.append(f"| {walk} | {LABEL[r.method]} | {r.planning_time_s:.2f} | {_mm(r.zmp_max_m)} | "
                     f"{_mm(r.zmp_rms_m, 2)} | {r.knee_min_rad:.2f} | {_verdict(r)} | "
                     f"{_mm(r.cop_rms_m)} / {_mm(r.cop_max_m)} | "
                     f"{_mm(r.cop_plan_rms_m)} |")
    return "\n".join(lines)


def summary_table(rows: list[Row], methods) -> str:
    """Per method, over every walk: how many it planned, the ZMP error's range, the MuJoCo verdicts."""
    lines = ["| method | walks planned | ZMP error max [mm], worst | ZMP error RMS [mm], range | MuJoCo walked "
             "| of which followed the plan | CoP − desired ZMP RMS [mm], range |", "|" + "---|" * 7]

    def span(values, digits=1):
        v = [x for x in values if np.isfinite(x)]
        return f"{_mm(min(v), digits)} – {_mm(max(v), digits)}" if v else "—"

    for m in methods:
        mine = [r for r in rows if r.method == m]
        ok = [r for r in mine if r.planned]
        sim = [r for r in ok if r.walked is not None]
        walked = f"{sum(r.walked for r in sim)} of {len(sim)}" if sim else "—"
        followed = f"{sum(bool(r.followed) for r in sim)}" if sim else "—"
        worst = _mm(max(r.zmp_max_m for r in ok)) if ok else "—"
        lines.append(f"| {LABEL[m]} | {len(ok)} of {len(mine)} | {worst} | {span([r.zmp_rms_m for r in ok], 2)} | "
                     f"{walked} | {followed} | {span([r.cop_rms_m for r in sim])} |")
    return "\n".join(lines)


def timing_table(rows: list[Row], methods) -> tuple[str, dict]:
    """Per walk: each method's planning time and the ratio bvp / method."""
    walks = list(dict.fromkeys(r.walk for r in rows))
    by = {(r.walk, r.method): r for r in rows}
    others = [m for m in methods if m != "bvp"]
    lines = ["| walk | nodes | " + " | ".join(f"{LABEL[m]} [s]" for m in methods) + " | "
             + " | ".join(f"bvp / {m}" for m in others) + " |",
             "|" + "---|" * (2 + len(methods) + len(others))]
    totals = {m: 0.0 for m in methods}
    common = []
    for w in walks:
        cells, ratios = [], []
        bvp = by.get((w, "bvp"))
        nodes = bvp.nodes if bvp and bvp.planned else ""
        for m in methods:
            r = by.get((w, m))
            cells.append(f"{r.planning_time_s:.2f}" if r and r.planned else "—")
        for m in others:
            r = by.get((w, m))
            ok = r and r.planned and bvp and bvp.planned
            ratios.append(f"{bvp.planning_time_s / r.planning_time_s:.1f}" if ok else "—")
        if all(by.get((w, m)) and by[(w, m)].planned for m in methods):
            common.append(w)
            for m in methods:
                totals[m] += by[(w, m)].planning_time_s
        lines.append(f"| {w} | {nodes} | " + " | ".join(cells) + " | " + " | ".join(ratios) + " |")
    summary = {"walks_all_methods_planned": common, "total_time_s": totals,
               "ratio_bvp_over": {m: (totals["bvp"] / totals[m] if common and totals[m] > 0 else None)
                                  for m in others}}
    if common and "bvp" in methods:
        lines.append(f"| **total** over the {len(common)} walks every method planned | | "
                     + " | ".join(f"{totals[m]:.2f}" for m in methods) + " | "
                     + " | ".join(f"{summary['ratio_bvp_over'][m]:.1f}" for m in others) + " |")
    return "\n".join(lines), summary


def write_figure(rows: list[Row], walk: str, path: Path, robot) -> bool:
    """ZMP error over time of every method that planned ``walk``: signed (mm) and |error| (log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chosen = [r for r in rows if r.walk == walk and r.planned]
    if not chosen:
        return False
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    first = read_plan_csv(chosen[0].plan_csv)
    single = (first.columns["left_contact"] < 0.5) | (first.columns["right_contact"] < 0.5)
    for ax in (ax1, ax2):
        edges = np.flatnonzero(np.diff(single.astype(int)))
        starts = [first.t[i + 1] for i in edges if not single[i]]
        ends = [first.t[i + 1] for i in edges if single[i]]
        for a, b in zip(starts, ends):
            ax.axvspan(a, b, color="0.92", lw=0)
    for r in chosen:
        table = read_plan_csv(r.plan_csv)
        err = evaluate(table, robot).error[:, 0]
        ax1.plot(table.t, err * 1e3, label=LABEL[r.method], lw=1.2)
        ax2.semilogy(table.t, np.maximum(np.abs(err), 1e-16), label=LABEL[r.method], lw=1.0)
    half_sole = robot.sole_length / 2
    ax1.axhline(half_sole * 1e3, color="k", ls=":", lw=0.8)
    ax1.axhline(-half_sole * 1e3, color="k", ls=":", lw=0.8, label="sole edge (single support)")
    ax1.set_ylabel("multibody ZMP − desired ZMP [mm]")
    ax2.set_ylabel("|ZMP error| [m]")
    ax2.set_xlabel("t [s]   (grey: single support)")
    ax1.set_title(f"ZMP error of each method's plan.csv, judged by walkgen.planner.evaluate — walk {walk}")
    ax1.legend(loc="upper right", fontsize=8)
    ax2.set_ylim(1e-16, 1.0)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def git_state() -> str:
    """The commit the numbers were made at, and which tracked files differed from it."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "diff", "--name-only", "HEAD"], cwd=root, capture_output=True, text=True,
                               check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + (f" with uncommitted changes to {', '.join(dirty)}" if dirty else "")


# ---------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="4-step walks only")
    p.add_argument("--steps", type=int, nargs="+", default=[4, 10, 20])
    p.add_argument("--step-lengths", type=float, nargs="+", default=[0.25, 0.36])
    p.add_argument("--single-support", type=float, nargs="+", default=[0.6, 0.8])
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    p.add_argument("--no-diagnostic", action="store_true", help="leave out the base-follows rows")
    p.add_argument("--no-mujoco", action="store_true", help="skip the MuJoCo replays")
    p.add_argument("--figure-walk", default=None,
                   help="walk for the figure (default: the first walk every method planned)")
    p.add_argument("-o", "--output", default="bench_out")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    check_output_dir(args.output)  # before the long work: a file in the way, no permission
    progress = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    out = Path(args.output)
    steps = [4] if args.quick else args.steps
    methods = list(args.methods) + ([] if args.no_diagnostic else list(DIAGNOSTIC))
    walks = [WalkDescription(steps=n, step_length=sl, single_support=ss)
             for n in steps for sl in args.step_lengths for ss in args.single_support]
    robot = load_robot()
    started = time.strftime("%Y-%m-%d %H:%M:%S")
    rows: list[Row] = []
    n_total = len(walks) * len(methods)
    # Phase 1: every plan, one after another, timed; nothing else runs in between.
    for w in walks:
        for m in methods:
            folder = out / "plans" / walk_name(w) / m
            row = plan_one(w, m, folder, robot)
            rows.append(row)
            if row.planned:
                progress(f"[plan {len(rows)}/{n_total}] {row.walk} {m}: {row.planning_time_s:.2f} s, ZMP error "
                         f"max {row.zmp_max_m:.2e} m, RMS {row.zmp_rms_m:.2e} m")
            else:
                progress(f"[plan {len(rows)}/{n_total}] {row.walk} {m}: no plan ({row.failure[:150]})")
    # Phase 2: MuJoCo.
    mujoco_note = "MuJoCo replays skipped (--no-mujoco)" if args.no_mujoco else validate_rows(rows, progress)
    timing_md, timing = timing_table([r for r in rows if r.method in args.methods], list(args.methods))
    complete = [walk_name(w) for w in walks if all(r.planned for r in rows if r.walk == walk_name(w))]
    figure_walk = args.figure_walk or (complete[0] if complete else walk_name(walks[0]))
    fig_path = out / "bench_zmp_error.png"
    have_fig = write_figure(rows, figure_walk, fig_path, robot)
    command = "python scripts/bench.py " + " ".join(argv if argv is not None else sys.argv[1:])
    machine = f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}"
    revision = git_state()
    md = [f"Command: `{command.strip()}` (started {started}; {machine}, Python {platform.python_version()}; "
          f"git {revision})",
          "", "ZMP error: multibody ZMP of each `plan.csv` against the desired ZMP, by `walkgen.planner.evaluate` "
          "(the same code for every method). MuJoCo: `validate` replays the plan's joints (PD + feed-forward) "
          "with foot contact; 'walked' = no fall by its criteria; 'followed the plan' = walked, base ends "
          "within 5 cm of plan and CoP within 2 cm RMS of the plan's ZMP. CoP: the simulated centre of pressure, "
          "during the walk (up to a fall), against the desired ZMP and against the plan's own `zmp_x` "
          "(validate's metric). Least knee bend: the plan's smallest knee angle (0 = straight, singular).",
          "", summary_table(rows, methods), "", "Every walk:", "", results_table(rows), "",
          "Planning time (wall clock, one process, sequential):", "", timing_md]
    if mujoco_note:
        md += ["", mujoco_note]
    if have_fig:
        md += ["", f"Figure: `{fig_path.name}`, walk {figure_walk}."]
    write_text(out / "bench.md", "\n".join(md) + "\n")
    write_json(out / "bench.json", {
        "command": command.strip(), "started": started, "git": revision, "robot": robot.name,
        "walks": [w.record() for w in walks], "methods": methods, "rows": [r.__dict__ for r in rows],
        "timing": timing, "mujoco_note": mujoco_note, "figure_walk": figure_walk,
        "versions": library_versions(), "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform()},
    })
    print("\n".join(md))
    print(f"\nwrote {out / 'bench.md'}, {out / 'bench.json'}" + (f", {fig_path}" if have_fig else ""))
    return 0


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("bench.py", main))
