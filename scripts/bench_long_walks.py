#!/usr/bin/env python
"""Benchmark (not a test): long walks by receding horizons against one whole-horizon plan.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/bench_long_walks.py [--horizon 3] [--walks 10,60,300]
        [--whole-up-to 300] [--talos 10,60] [-o DIR]

For each walk length (the paper biped's straight walk of 0.36 m steps, 0.8 s a step: 10, 72 and
372 footsteps for 10.2, 59.8 and 299.8 s; and, with ``--talos``, Talos on a forward velocity
command of 0.2 m/s for that long), one fresh process per case plans it by receding horizons
(``walkgen.plan(..., horizon=N)``) and, up to ``--whole-up-to`` seconds, as one whole-horizon
plan, and reports:

* planning time: wall clock and CPU time (``time.process_time``: other load on the shared
  machine inflates it less), and for the receding plan the first and last horizons' times (linear
  time: the last horizon costs what the first replan does);
* peak memory: the process's peak RSS (VmHWM) less the imports' (and, with ``--tracemalloc``,
  in a run whose times are then not quoted, the peak of Python's and numpy's allocations);
* exactness: the ZMP of the written plan.csv recomputed by ``walkgen.planner.evaluate`` against
  the tolerance in force;
* receding against whole (same footsteps, same grid): max |Δq| and max |Δ base x|.

Prints a table and writes ``bench_long_walks.json`` with the load average (/proc/loadavg) before
and after each case: the machine may be shared, say so when quoting the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from walkgen.atomic import write_json  # noqa: E402
from walkgen.cli import positive_int  # noqa: E402
from walkgen.outputs import check_output_dir  # noqa: E402
from walkgen.planner.plan import library_versions  # noqa: E402

STEP_PERIOD = 0.8  #: [s] the paper's single (0.6 s) and double (0.2 s) support
ENDS = 2.2  #: [s] the stands before and after and the first double support

_CHILD = r"""
import json, sys, time, tracemalloc
import numpy as np

def hwm():  # peak RSS [kB] of this process image
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])

import walkgen
from walkgen.models.registry import load_robot
from walkgen.planner.evaluate import evaluate
case = json.loads(sys.argv[1])
load_robot(case["robot"])
base = hwm()
if case["tracemalloc"]:
    tracemalloc.start()
wall, cpu = time.perf_counter(), time.process_time()
plan = walkgen.plan(case["walk"], horizon=case["horizon"])
wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
alloc = tracemalloc.get_traced_memory()[1] if case["tracemalloc"] else float("nan")
tracemalloc.stop()
peak = hwm()
out = {"nodes": len(plan.t), "duration_s": float(plan.t[-1]), "wall_s": wall, "cpu_s": cpu,
       "rss_after_imports_mb": base / 1024, "peak_rss_mb": peak / 1024, "peak_rss_planning_mb": (peak - base) / 1024,
       "planning_peak_allocation_mb": alloc / 2**20, "newton_iterations": plan.meta["solver"]["newton_iterations"],
       "tolerance_m": plan.meta["solver"]["tolerance_m"]}
rh = plan.meta.get("receding_horizon")
if rh:
    hs = rh["horizons"]
    out.update(horizons=len(hs), first_horizon_s=hs[0]["seconds"], first_replan_s=hs[1]["seconds"],
               last_replans_s=float(np.mean([r["seconds"] for r in hs[-6:-1]])),
               replan_mean_s=float(np.mean([r["seconds"] for r in hs[1:-1]])),
               horizon_nodes=max(r["nodes"] for r in hs),
               max_zmp_amplitude_m=max(abs(a) for r in hs for a in r["zmp_amplitude_m"]),
               max_junction_position_jump=max(r["junction_position_jump"] for r in hs),
               max_junction_velocity_mismatch=max(r["junction_velocity_mismatch"] for r in hs))
table = plan.to_table()
out["max_zmp_error_plan_csv_m"] = evaluate(table, load_robot(case["robot"])).max_error()
np.save(case["q_file"], plan.q)
print("RESULT " + json.dumps(out))
"""


def loadavg() -> list[float]:
    return [float(x) for x in open("/proc/loadavg").read().split()[:3]]


def walk_of(robot: str, seconds: float) -> dict:
    steps = max(int(round((seconds - ENDS) / STEP_PERIOD)), 2)
    if robot == "paper_biped":
        return {"robot": robot, "steps": steps}
    return {"robot": robot, "command": [{"t": 0.0, "vx": 0.2}], "duration": seconds - 2.0}


def run_case(robot: str, seconds: float, horizon: int | None, tmp: Path, timeout: float, traced: bool) -> dict:
    label = f"{robot} {seconds:g} s {f'horizon {horizon}' if horizon else 'whole'}"
    q_file = tmp / f"{robot}_{seconds:g}_{horizon or 'whole'}.npy"
    case = {"robot": robot, "walk": walk_of(robot, seconds), "horizon": horizon, "q_file": str(q_file),
            "tracemalloc": traced}
    before = loadavg()
    try:
        r = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(case)], capture_output=True, text=True,
                           timeout=timeout, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    except subprocess.TimeoutExpired:
        return {"case": label, "robot": robot, "seconds": seconds, "horizon": horizon,
                "skipped": f"over the {timeout:g} s time limit", "load_before": before, "load_after": loadavg()}
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    if r.returncode != 0 or not lines:
        return {"case": label, "robot": robot, "seconds": seconds, "horizon": horizon,
                "failed": (r.stderr.strip().splitlines() or ["?"])[-1], "load_before": before, "load_after": loadavg()}
    out = json.loads(lines[-1][len("RESULT "):])
    return {"case": label, "robot": robot, "seconds": seconds, "horizon": horizon, **out, "q_file": str(q_file),
            "load_before": before, "load_after": loadavg()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=positive_int, default=3, help="footsteps per horizon (default 3)")
    parser.add_argument("--walks", default="10,60,300", help="paper biped walk lengths [s]")
    parser.add_argument("--whole-up-to", type=float, default=300.0,
                        help="plan the whole-horizon walk only up to this length [s]")
    parser.add_argument("--talos", default="", help="Talos walk lengths [s] on a velocity command (default: none)")
    parser.add_argument("--timeout", type=float, default=900.0, help="time limit of one case [s]")
    parser.add_argument("--tracemalloc", action="store_true",
                        help="also the peak of Python's allocations (tracemalloc slows planning 2-3 times: the "
                             "times are then not the planner's)")
    parser.add_argument("-o", "--output", default="bench_out")
    args = parser.parse_args()
    check_output_dir(args.output)  # before the long work: a file in the way, no permission
    cases = [("paper_biped", float(s)) for s in args.walks.split(",") if s]
    cases += [("talos", float(s)) for s in args.talos.split(",") if s]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for robot, seconds in cases:
            pair = [run_case(robot, seconds, args.horizon, Path(tmp), args.timeout, args.tracemalloc)]
            if seconds <= args.whole_up_to:
                pair.append(run_case(robot, seconds, None, Path(tmp), args.timeout, args.tracemalloc))
            else:
                pair.append({"case": f"{robot} {seconds:g} s whole", "robot": robot, "seconds": seconds,
                             "horizon": None, "skipped": f"--whole-up-to {args.whole_up_to:g} s"})
            rec, whole = pair
            if "q_file" in rec and "q_file" in whole:
                qr, qw = np.load(rec["q_file"]), np.load(whole["q_file"])
                rec["max_dq_vs_whole"] = float(np.max(np.abs(qr - qw)))
                rec["max_dbase_x_vs_whole_m"] = float(np.max(np.abs(qr[:, 0] - qw[:, 0])))
            for row in pair:
                row.pop("q_file", None)
                rows.append(row)
                print(summary_line(row), flush=True)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "bench_long_walks.json", {
        "cases": rows, "horizon_footsteps": args.horizon, "machine": platform.platform(), "cpus": os.cpu_count(),
        "versions": library_versions(), "command": " ".join(sys.argv)})
    print(f"wrote {out / 'bench_long_walks.json'}")
    return 0


def summary_line(row: dict) -> str:
    head = f"{row['case']:<32}"
    if "skipped" in row or "failed" in row:
        return f"{head} {row.get('skipped') or 'FAILED: ' + row['failed']}"
    text = (f"{head} {row['nodes']:>6} nodes  wall {row['wall_s']:7.1f} s  cpu {row['cpu_s']:7.1f} s  "
            f"peak RSS +{row['peak_rss_planning_mb']:6.0f} MB  alloc {row['planning_peak_allocation_mb']:6.0f} MB  "
            f"csv ZMP err {row['max_zmp_error_plan_csv_m']:.1e} (tol {row['tolerance_m']:.1e})")
    if "horizons" in row:
        text += (f"  {row['horizons']} horizons, replan {row['first_replan_s']:.2f} s first, "
                 f"{row['last_replans_s']:.2f} s last")
    if "max_dq_vs_whole" in row:
        text += f"  |dq| {row['max_dq_vs_whole']:.1e}  |dx| {row['max_dbase_x_vs_whole_m']:.1e} m"
    return text + f"  load {row['load_before'][0]:.1f}"


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("bench_long_walks.py", main))
