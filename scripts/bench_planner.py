#!/usr/bin/env python
"""Benchmark (not a test): planning time, Newton iterations and ZMP error of the bvp planner.

    .venv/bin/python scripts/bench_planner.py [--steps 4 10 20] [--repeat 3] [-o bench_out]

Prints a table and writes ``bench_planner.json``. Times are the best of ``--repeat`` runs on one
core (planning is single-threaded Python + Pinocchio).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from walkgen.planner import WalkDescription, plan_walk  # noqa: E402
from walkgen.planner.plan import library_versions  # noqa: E402
from walkgen.atomic import write_json  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, nargs="+", default=[4, 10, 20])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--robot", default="paper_biped")
    parser.add_argument("--step-length", type=float, default=None)
    parser.add_argument("-o", "--output", default="bench_out")
    args = parser.parse_args()
    rows = []
    print(f"{'steps':>5} {'nodes':>6} {'time [s]':>9} {'per node [ms]':>13} {'newton':>6} {'max zmp err [m]':>16}")
    for n in args.steps:
        walk = WalkDescription.for_robot(args.robot, steps=n).replace(step_length=args.step_length)
        best, plan = float("inf"), None
        for _ in range(args.repeat):
            start = time.perf_counter()
            plan = plan_walk(walk, "bvp")
            best = min(best, time.perf_counter() - start)
        nodes = len(plan.t)
        row = {"steps": n, "nodes": nodes, "duration_s": plan.duration, "planning_time_s": best,
               "time_per_node_ms": 1e3 * best / nodes, "newton_iterations": plan.meta["solver"]["newton_iterations"],
               "max_zmp_error_m": plan.max_zmp_error(),
               "max_constraint_residual": plan.max_constraint_residual()}
        rows.append(row)
        print(f"{n:>5} {nodes:>6} {best:>9.2f} {row['time_per_node_ms']:>13.3f} {row['newton_iterations']:>6} "
              f"{row['max_zmp_error_m']:>16.2e}", flush=True)
    out = Path(args.output) / f"bench_planner_{args.robot}.json"
    write_json(out, {"robot": args.robot, "repeat": args.repeat, "results": rows, "versions": library_versions(),
                     "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform()}})
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
