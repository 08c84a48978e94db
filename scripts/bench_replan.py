#!/usr/bin/env python
"""Benchmark (not a test): replanning time, cold and warm, at several times of a walk, against issue 21's aims.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/bench_replan.py [--repeat 3] [--robots NAMES] [-o DIR]
        [--baseline OLD.json | --side-by-side OTHER_CHECKOUT]

For each robot's default walk (the paper biped's 4 steps, Talos's 6) and each junction time
(standing, mid single support, the touchdown that starts a double support, mid double support),
the CPU time (``time.process_time``, best of ``--repeat``; other load on the machine inflates it
less than wall-clock time, which is reported too) of ``walkgen.planner.replan.replan_walk``
making the whole joint trajectory of:

* ``full cold``: the rest of the walk from the plan's own state, Newton from the pendulum;
* ``full warm, pushed``: the rest of the walk from the state pushed by 0.1 m/s forward,
  Newton from the plan;
* ``horizon N cold`` / ``horizon N warm``: the next N footsteps then rest (N = 2, 3), from the
  plan's own state, Newton from the pendulum / from the full plan (which walks on where the
  horizon stops: a changed motion);
* ``horizon 2 warm, settle 0.5 s``: the same standing 0.5 s at the end instead of the walk's
  ``stand_after`` (the part of a horizon the next replan replaces anyway);
* ``horizon N warm, chained``: the same from the horizon-N plan made at the previous junction
  time (what a loop replanning at every touchdown does: at a touchdown the horizon takes one
  more footstep, between touchdowns it is the plan's own motion).

The aims (issue 21: Talos 100 ms, the paper biped 30 ms, on one core) apply to the warm receding
horizons; each row says whether it is met, and the summary splits them into replans of the plan's
own motion (no Newton step needed) and replans whose motion changes (a new footstep in the
horizon, a push). ``--baseline`` takes an earlier run's ``bench_replan.json`` (e.g. of the main
branch, run just before in the same conditions) and prints its CPU time beside each row.

``--side-by-side OTHER_CHECKOUT`` (a checkout of another version with its own ``.venv``, e.g. a
worktree of the main branch) times the same cases in two worker processes, this version's and the
other's, one case after the other, alternating within each repeat: on a shared machine the load
then weighs on both alike (``bench_replan_side_by_side.json``).

There a case that one version refuses (a ``WalkgenError``: the G1 pushed forward in mid double
support puts a leg out of reach) is printed with its cause instead of a time, and the run goes on.

Prints a table and writes ``bench_replan.json`` with the load average before and after (the
machine may be shared: say so when quoting the numbers).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

# ``--root`` (a worker of --side-by-side): import walkgen from that checkout instead of this one
ROOT = sys.argv[sys.argv.index("--root") + 1] if "--root" in sys.argv else str(Path(__file__).resolve().parents[1])
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from walkgen.atomic import write_json  # noqa: E402
from walkgen.cli import positive_int  # noqa: E402
from walkgen.errors import WalkgenError  # noqa: E402
from walkgen.outputs import check_output_dir  # noqa: E402
from walkgen.planner import WalkDescription, plan_walk  # noqa: E402
from walkgen.planner.plan import library_versions  # noqa: E402
from walkgen.planner.replan import pushed_state, replan_walk  # noqa: E402

AIMS_MS = {"paper_biped": 30.0, "talos": 100.0}  #: issue 21's aims for a replan, one core
MOONSHOTS_MS = {"paper_biped": 10.0, "talos": 20.0}  #: and its moonshots


def junction_times(plan) -> dict:
    """Standing, mid single support of footstep 1, the touchdown of footstep 1, mid double support after it."""
    phases = plan.meta["phases"]
    single = [p for p in phases if p["kind"] == "single"]
    stand, ss1 = phases[0], single[0]
    ds = next(p for p in phases if p["kind"] == "double" and p["t0"] >= ss1["t1"] - 1e-9)
    h = float(plan.t[1] - plan.t[0])

    def on_grid(t):
        return round(round(t / h) * h, 6)

    return {"standing": on_grid(0.5 * (stand["t0"] + stand["t1"])),
            "single support": on_grid(0.5 * (ss1["t0"] + ss1["t1"])),
            "touchdown": on_grid(ss1["t1"]),
            "double support": on_grid(0.5 * (ds["t0"] + ds["t1"]))}


def timed(repeat: int, call):
    best, wall, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        out = call()
        best, wall = min(best, time.process_time() - c0), min(wall, time.perf_counter() - w0)
    return out, best, wall


def load_baseline(path: str | None) -> dict:
    if not path:
        return {}
    rows = json.loads(Path(path).read_text())["results"]
    return {(r["robot"], r["phase"], r["case"]): r for r in rows}


def summary(rows: list) -> dict:
    """Per robot: the slowest warm receding horizon of the plan's own motion and of a changed one, against the aims."""
    out = {}
    for robot in dict.fromkeys(r["robot"] for r in rows):
        mine = [r for r in rows if r["robot"] == robot and r["aim_ms"] is not None]
        entry = {"aim_ms": AIMS_MS.get(robot), "moonshot_ms": MOONSHOTS_MS.get(robot)}
        for kind, pick in (("own motion", lambda r: r["newton_iterations"] == 0),
                           ("changed motion", lambda r: r["newton_iterations"] > 0)):
            sel = [r for r in mine if pick(r)]
            if not sel:
                continue
            cpu = [r["cpu_time_ms"] for r in sel]
            entry[kind] = {"cases": len(sel), "cpu_ms_min": min(cpu), "cpu_ms_max": max(cpu),
                           "met": sum(r["aim_met"] for r in sel),
                           "moonshot_met": sum(r["cpu_time_ms"] <= entry["moonshot_ms"] for r in sel),
                           "nodes": [min(r["nodes"] for r in sel), max(r["nodes"] for r in sel)],
                           "newton_matrices": sorted({r["newton_matrices"] for r in sel})}
        out[robot] = entry
    return out


CASES = ("full cold", "full warm, pushed", "horizon 2 cold", "horizon 2 warm", "horizon 3 warm",
         "horizon 2 warm, settle 0.5 s", "horizon 2 warm, chained", "horizon 3 warm, chained")


def worker(robot: str) -> int:
    """--side-by-side's worker: plans ``robot``'s walk, then times the case named on each stdin line."""
    plan = plan_walk(WalkDescription.for_robot(robot), "bvp")
    times = junction_times(plan)
    chained, last = {}, {2: None, 3: None}
    for phase, t in times.items():
        for n in last:
            chained[n, phase] = last[n]
            last[n] = replan_walk(plan if last[n] is None else last[n], t, horizon=n)
    print("ready", flush=True)
    for line in sys.stdin:
        phase, case = json.loads(line)
        t = times[phase]
        kw = {"full cold": dict(warm_start=False),
              "full warm, pushed": dict(state=pushed_state(plan, t, [0.1] + [0.0] * (1 - plan.planar))),
              "horizon 2 cold": dict(horizon=2, warm_start=False), "horizon 2 warm": dict(horizon=2),
              "horizon 3 warm": dict(horizon=3), "horizon 2 warm, settle 0.5 s": dict(horizon=2, settle=0.5),
              "horizon 2 warm, chained": dict(horizon=2), "horizon 3 warm, chained": dict(horizon=3)}[case]
        source = chained[int(case[8]), phase] if "chained" in case else plan
        if source is None:
            print("null", flush=True)
            continue
        c0 = time.process_time()
        try:
            new = replan_walk(source, t, **kw)
        except WalkgenError as exc:  # a case this version refuses (e.g. a leg out of reach): said, not timed
            print(json.dumps({"refused": str(exc)}), flush=True)
            continue
        history = new.meta["solver"]["residual_history_m"]
        print(json.dumps([time.process_time() - c0, new.meta["solver"]["newton_iterations"], len(new.t), history[0]]),
              flush=True)
    return 0


def _start(error: float | None) -> str:
    """", from 7.6e-04 m": a row's starting max |ZMP - ref| after its Newton steps (nothing if unknown)."""
    return "" if error is None else f", from {error:.1e} m"


def side_by_side(args) -> int:
    """This version and the one at ``args.side_by_side``, case by case, alternating (best of --repeat)."""
    import subprocess

    other = Path(args.side_by_side).resolve()
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    load_before, rows = os.getloadavg(), []
    print(f"load average {' '.join(f'{x:.2f}' for x in load_before)} (the machine may be shared); "
          f"'other' is {other}")
    for robot in args.robots.split(","):
        cmds = {"this": [sys.executable, __file__, "--worker", robot],
                "other": [str(other / ".venv" / "bin" / "python"), __file__, "--worker", robot, "--root", str(other)]}
        procs = {k: subprocess.Popen(c, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
                 for k, c in cmds.items()}
        for p in procs.values():
            if p.stdout.readline().strip() != "ready":
                raise SystemExit(f"a worker for {robot} did not start")
        for phase in ("standing", "single support", "touchdown", "double support"):
            for case in CASES:
                best, info = {"this": float("inf"), "other": float("inf")}, {}
                for _ in range(args.repeat):
                    for k, p in procs.items():
                        p.stdin.write(json.dumps([phase, case]) + "\n")
                        p.stdin.flush()
                        info[k] = json.loads(p.stdout.readline())
                        if isinstance(info[k], list):
                            best[k] = min(best[k], info[k][0])
                if info["this"] is None:
                    continue
                refused = {k: v["refused"] for k, v in info.items() if isinstance(v, dict)}
                if refused:
                    rows.append({"robot": robot, "phase": phase, "case": case, "refused": refused})
                    print(f"{robot:12} {phase:15} {case:30} refused by {', '.join(refused)}: "
                          f"{next(iter(refused.values()))[:120]}", flush=True)
                    continue
                aim = AIMS_MS.get(robot) if case.startswith("horizon") and "warm" in case else None
                row = {"robot": robot, "phase": phase, "case": case, "nodes": info["this"][2],
                       "cpu_time_ms": 1e3 * best["this"], "newton_iterations": info["this"][1],
                       "other_cpu_time_ms": 1e3 * best["other"], "other_newton_iterations": info["other"][1],
                       # the starting point's max |ZMP - ref| [m] (an older worker may not report it)
                       "start_zmp_error_m": info["this"][3] if len(info["this"]) > 3 else None,
                       "other_start_zmp_error_m": info["other"][3] if len(info["other"]) > 3 else None,
                       "aim_ms": aim, "aim_met": None if aim is None else bool(1e3 * best["this"] <= aim)}
                rows.append(row)
                print(f"{robot:12} {phase:15} {case:30} {row['nodes']:>6} this {row['cpu_time_ms']:>6.0f} ms "
                      f"({row['newton_iterations']}{_start(row['start_zmp_error_m'])})  other "
                      f"{row['other_cpu_time_ms']:>6.0f} ms ({row['other_newton_iterations']}"
                      f"{_start(row['other_start_zmp_error_m'])})  other/this {best['other'] / best['this']:.2f}",
                      flush=True)
        for p in procs.values():
            p.stdin.close()
            p.wait()
    load_after = os.getloadavg()
    print(f"load average {' '.join(f'{x:.2f}' for x in load_after)}")
    out = Path(args.output) / "bench_replan_side_by_side.json"
    write_json(out, {"repeat": args.repeat, "clock": "time.process_time (CPU), best of repeat, alternating",
                     "other": str(other), "aims_ms": AIMS_MS, "results": rows,
                     "machine": {"cpu_count": os.cpu_count(), "load_average_before": load_before,
                                 "load_average_after": load_after}})
    print(f"wrote {out}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=positive_int, default=3)
    parser.add_argument("--robots", default="paper_biped,talos")
    parser.add_argument("--baseline", help="an earlier run's bench_replan.json, printed beside (CPU time)")
    parser.add_argument("--side-by-side", help="another checkout (with its .venv): time both, alternating")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--root", help=argparse.SUPPRESS)
    parser.add_argument("-o", "--output", default="bench_out")
    args = parser.parse_args()
    check_output_dir(args.output)  # before the long work: a file in the way, no permission
    if args.worker:
        return worker(args.worker)
    if args.side_by_side:
        return side_by_side(args)
    baseline = load_baseline(args.baseline)
    load_before = os.getloadavg()
    print(f"load average {' '.join(f'{x:.2f}' for x in load_before)} (the machine may be shared)")
    print(f"{'robot':12} {'t [s]':>6} {'phase':15} {'case':30} {'nodes':>6} {'steps':>5} {'mat':>4} {'CPU [ms]':>9} "
          f"{'wall [ms]':>9} {'aim':>5} {'met':>4}" + (f" {'old CPU':>8} {'old/new':>7}" if baseline else ""))
    rows = []
    for robot in args.robots.split(","):
        plan = plan_walk(WalkDescription.for_robot(robot), "bvp")
        chained = {2: None, 3: None}
        for phase, t in junction_times(plan).items():
            push = pushed_state(plan, t, [0.1] + [0.0] * (1 - plan.planar))
            cases = [
                ("full cold", dict(warm_start=False)),
                ("full warm, pushed", dict(state=push)),
                ("horizon 2 cold", dict(horizon=2, warm_start=False)),
                ("horizon 2 warm", dict(horizon=2)),
                ("horizon 3 warm", dict(horizon=3)),
                ("horizon 2 warm, settle 0.5 s", dict(horizon=2, settle=0.5)),
            ]
            for n, source in chained.items():
                if source is not None:
                    cases.append((f"horizon {n} warm, chained", dict(horizon=n, source=source)))
            for case, kw in cases:
                source = kw.pop("source", plan)
                new, cpu, wall = timed(args.repeat, lambda s=source, k=kw, tt=t: replan_walk(s, tt, **k))
                solver, record = new.meta["solver"], new.meta["replan"]
                n = 1 if new.planar else 2
                aim = AIMS_MS.get(robot) if case.startswith("horizon") and "warm" in case else None
                row = {"robot": robot, "t_s": t, "phase": phase, "case": case, "nodes": len(new.t),
                       "newton_iterations": solver["newton_iterations"],
                       "newton_matrices": solver["newton_matrices"], "chord_steps": solver.get("chord_steps", 0),
                       "pendulum_steps": solver.get("pendulum_steps", 0), "start": record["start"],
                       "cpu_time_ms": 1e3 * cpu, "wall_time_ms": 1e3 * wall, "aim_ms": aim,
                       "aim_met": None if aim is None else bool(1e3 * cpu <= aim),
                       "max_zmp_error_m": float(np.max(np.abs(new.zmp[1:, :n] - new.zmp_ref[1:, :n]))),
                       "zmp_amplitude_m": record["zmp_amplitude_m"]}
                old = baseline.get((robot, phase, case))
                if old is not None:
                    row["baseline_cpu_time_ms"] = old["cpu_time_ms"]
                    row["baseline_newton_iterations"] = old["newton_iterations"]
                rows.append(row)
                met = "" if aim is None else ("yes" if row["aim_met"] else "no")
                line = (f"{robot:12} {t:>6.3f} {phase:15} {case:30} {row['nodes']:>6} {row['newton_iterations']:>5} "
                        f"{row['newton_matrices']:>4} {row['cpu_time_ms']:>9.0f} {row['wall_time_ms']:>9.0f} "
                        f"{aim or '':>5} {met:>4}")
                if old is not None:
                    line += f" {old['cpu_time_ms']:>8.0f} {old['cpu_time_ms'] / row['cpu_time_ms']:>7.2f}"
                print(line, flush=True)
            for n in chained:
                chained[n] = replan_walk(plan if chained[n] is None else chained[n], t, horizon=n)
    load_after = os.getloadavg()
    print(f"load average {' '.join(f'{x:.2f}' for x in load_after)}")
    table = summary(rows)
    for robot, entry in table.items():
        for kind in ("own motion", "changed motion"):
            if kind in entry:
                e = entry[kind]
                print(f"{robot:12} warm horizons, {kind:15}: {e['cpu_ms_min']:.0f}-{e['cpu_ms_max']:.0f} ms CPU "
                      f"({e['cases']} cases, {e['nodes'][0]}-{e['nodes'][1]} nodes, Newton matrices "
                      f"{e['newton_matrices']}); aim {entry['aim_ms']:.0f} ms met by {e['met']}/{e['cases']}, "
                      f"moonshot {entry['moonshot_ms']:.0f} ms by {e['moonshot_met']}/{e['cases']}")
    out = Path(args.output) / "bench_replan.json"
    write_json(out, {"repeat": args.repeat, "clock": "time.process_time (CPU) and time.perf_counter (wall), best of "
                     "repeat", "aims_ms": AIMS_MS, "moonshots_ms": MOONSHOTS_MS, "summary": table, "results": rows,
                     "baseline": args.baseline, "versions": library_versions(),
                     "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                                 "load_average_before": load_before, "load_average_after": load_after,
                                 "shared": "the machine runs other jobs; the load average says how many"},
                     "threads": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}})
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("bench_replan.py", main))
