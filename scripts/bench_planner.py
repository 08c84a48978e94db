#!/usr/bin/env python
"""Benchmark (not a test): planning time, Newton iterations, residuals and memory of the bvp planner.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/bench_planner.py [--repeat 3] [--quick] [-o bench_out]

For each walk (planar 4/10/20 steps, planar 10 steps at a 2 ms sample period, Talos 6 and 10
steps): CPU time of ``plan_walk`` (best of ``--repeat``; ``time.process_time``, so other load on
the machine inflates it less than wall-clock time) and its wall-clock time (best of the same
runs), time per node, Newton iterations, the largest
ZMP error and constraint residual, and, from one extra run with Pinocchio's functions timed, the
share of the time spent inside Pinocchio against the rest (Python and numpy). Then the peak memory
of planning the 20- and 100-step planar walks and the 10-step Talos walk, each in a fresh process. Prints a table and
writes ``bench_planner.json``. Run single-threaded (``OPENBLAS_NUM_THREADS=1``): planning uses one
core.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from walkgen.atomic import write_json  # noqa: E402
from walkgen.cli import positive_int  # noqa: E402
from walkgen.outputs import check_output_dir  # noqa: E402
from walkgen.planner import WalkDescription, plan_walk  # noqa: E402
from walkgen.planner.plan import library_versions  # noqa: E402

WALKS = [  # (label, robot, steps, sample period [s] or None for the default)
    ("planar, 4 steps", "paper_biped", 4, None),
    ("planar, 10 steps", "paper_biped", 10, None),
    ("planar, 20 steps", "paper_biped", 20, None),
    ("planar, 10 steps, 2 ms", "paper_biped", 10, 0.002),
    ("Talos, 6 steps", "talos", 6, None),
    ("Talos, 10 steps", "talos", 10, None),
]

_RSS_CHILD = """
import sys, tracemalloc
from walkgen.planner import WalkDescription, plan_walk

def hwm():  # peak RSS [kB] of this process image (ru_maxrss would include the parent's, across exec)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])

base = hwm()
tracemalloc.start()
plan = plan_walk(WalkDescription.for_robot(sys.argv[1], steps=int(sys.argv[2])), "bvp")
peak_alloc = tracemalloc.get_traced_memory()[1]
print(base, hwm(), peak_alloc, len(plan.t))
"""


def walk_of(robot: str, steps: int, period: float | None) -> WalkDescription:
    walk = WalkDescription.for_robot(robot, steps=steps)
    return walk.replace(sample_period=period) if period else walk


def pinocchio_share(walk: WalkDescription) -> float:
    """Fraction of one run's time spent inside Pinocchio's functions.

    Every function of the ``pinocchio`` module is wrapped with a timer for the run (cProfile does
    not see Boost.Python functions); reading results back (``data.oMi[j]`` ...) counts as Python.
    """
    import pinocchio as pin

    function = type(pin.computeJointJacobians)
    spent = [0.0]

    def timed(f):
        def call(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent[0] += time.perf_counter() - t0
        return call

    originals = {name: getattr(pin, name) for name in dir(pin) if type(getattr(pin, name)) is function}
    try:
        for name, f in originals.items():
            setattr(pin, name, timed(f))
        start = time.perf_counter()
        plan_walk(walk, "bvp")
        total = time.perf_counter() - start
    finally:
        for name, f in originals.items():
            setattr(pin, name, f)
    return spent[0] / total


def peak_rss(robot: str, steps: int) -> dict:
    """Peak memory of planning in a fresh process: its peak RSS (VmHWM; the imports alone take
    ~150 MB) and the peak of Python's and numpy's allocations during ``plan_walk`` (tracemalloc),
    which is what grows with the walk."""
    out = subprocess.run([sys.executable, "-c", _RSS_CHILD, robot, str(steps)], capture_output=True, text=True,
                         check=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"}).stdout.split()
    base, peak, alloc, nodes = (int(x) for x in out[-4:])
    return {"robot": robot, "steps": steps, "nodes": nodes, "rss_after_imports_mb": base / 1024,
            "peak_rss_mb": peak / 1024, "planning_peak_allocation_mb": alloc / 2**20}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=positive_int, default=3)
    parser.add_argument("--quick", action="store_true", help="planar 4 and 10 steps and Talos 6 steps, no memory runs")
    parser.add_argument("-o", "--output", default="bench_out")
    args = parser.parse_args()
    check_output_dir(args.output)  # before the long work: a file in the way, no permission
    walks = [w for w in WALKS if not args.quick or w[0] in ("planar, 4 steps", "planar, 10 steps", "Talos, 6 steps")]
    rows = []
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'walk':24} {'nodes':>6} {'CPU [s]':>8} {'wall [s]':>8} {'per node [ms]':>13} {'newton':>6} "
          f"{'max zmp err [m]':>15} {'max |Φ|':>8} {'pinocchio':>9}")
    for label, robot, steps, period in walks:
        walk = walk_of(robot, steps, period)
        best, wall, plan = float("inf"), float("inf"), None
        for _ in range(args.repeat):
            start, start_wall = time.process_time(), time.perf_counter()
            plan = plan_walk(walk, "bvp")
            best = min(best, time.process_time() - start)
            wall = min(wall, time.perf_counter() - start_wall)
        nodes = len(plan.t)
        solver = plan.meta["solver"]
        row = {"walk": label, "robot": robot, "steps": steps, "sample_period_s": float(plan.t[1] - plan.t[0]),
               "nodes": nodes, "duration_s": plan.duration, "cpu_time_s": best, "wall_time_s": wall,
               "time_per_node_ms": 1e3 * best / nodes,
               "newton_iterations": solver["newton_iterations"], "max_zmp_error_m": plan.max_zmp_error(),
               "max_constraint_residual": plan.max_constraint_residual(),
               "pinocchio_share": pinocchio_share(walk)}
        rows.append(row)
        print(f"{label:24} {nodes:>6} {best:>8.3f} {wall:>8.3f} {row['time_per_node_ms']:>13.3f} "
              f"{row['newton_iterations']:>6} "
              f"{row['max_zmp_error_m']:>15.1e} {row['max_constraint_residual']:>8.0e} "
              f"{100 * row['pinocchio_share']:>8.0f}%", flush=True)
    memory = []
    if not args.quick:
        for robot, steps in (("paper_biped", 20), ("paper_biped", 100), ("talos", 10)):
            m = peak_rss(robot, steps)
            memory.append(m)
            print(f"{robot} {steps} steps ({m['nodes']} nodes): planning allocates at most "
                  f"{m['planning_peak_allocation_mb']:.0f} MB; process peak RSS {m['peak_rss_mb']:.0f} MB "
                  f"({m['rss_after_imports_mb']:.0f} MB after imports)", flush=True)
    out = Path(args.output) / "bench_planner.json"
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    write_json(out, {"repeat": args.repeat, "clock": "time.process_time (CPU) and time.perf_counter (wall), best of "
                     "repeat", "results": rows,
                     "memory": memory, "versions": library_versions(),
                     "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                                 "load_average": os.getloadavg()},
                     "threads": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}})
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("bench_planner.py", main))
