"""How much the in-loop replanner's compute budget changes a push recovery.

Replays a robot's default walk pushed in mid single support, with the stabilizer alone and with the
walk replanned in the loop at each compute budget given (``replan_budget``: the simulated time a
replan takes before its plan acts), on noiseless sensors, and prints which walked::

    python scripts/replan_budget_pushes.py --robot g1 --direction left --step 2 \\
        --impulses 3 4 5 6 7 8 9 --budgets 0.1 0.35 -o out/replan_budget.json

The plan is made first (``walkgen.plan(robot=...)``); trials run in ``--jobs`` processes.
"""
from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import walkgen
from walkgen.atomic import atomic_path
from walkgen.cli import positive_int
from walkgen.outputs import check_output_file
from walkgen.validation.api import validate_plan_table
from walkgen.validation.perturbations import Perturbation


def trial(args):
    plan_csv, direction, step, impulse, budget = args
    push = Perturbation.make("push", impulse=impulse, direction=direction, phase="mid_single_support", step=step)
    options = {"stabilizer": True} if budget is None else {"stabilizer": True, "replan": True, "replan_budget": budget}
    result = validate_plan_table(walkgen.read_plan(plan_csv), walkgen.ReplayOptions(**options), perturbations=(push,))
    computes = [r["compute_s"] for r in result.replans or []]
    return {"impulse_Ns": impulse, "budget_s": budget, "walked": result.walked, "verdict": result.verdict,
            "replans": len(computes), "compute_s_max": max(computes, default=0.0)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="g1")
    ap.add_argument("--direction", default="left")
    ap.add_argument("--step", type=int, default=2)
    ap.add_argument("--impulses", type=float, nargs="+", default=[3, 4, 5, 6, 7, 8, 9])
    ap.add_argument("--budgets", type=float, nargs="+", default=[0.1, 0.35])
    ap.add_argument("--jobs", type=positive_int, default=2)
    ap.add_argument("-o", "--output", default="out/replan_budget.json")
    a = ap.parse_args()
    check_output_file(a.output)  # before the long work: a file in the way, no permission
    out = Path(a.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    plan_dir = out.parent / f"replan_budget_{a.robot}"
    walkgen.plan(robot=a.robot).write(plan_dir)
    cases = [(str(plan_dir / "plan.csv"), a.direction, a.step, i, b) for b in [None, *a.budgets] for i in a.impulses]
    with ProcessPoolExecutor(a.jobs) as ex:
        rows = list(ex.map(trial, cases))
    print(f"{a.robot}, push {a.direction} in mid single support of footstep {a.step} [N s]: "
          + " ".join(f"{i:g}" for i in a.impulses))
    for b in [None, *a.budgets]:
        cells = ["walked" if r["walked"] else "fell" for r in rows if r["budget_s"] == b]
        print(f"  {'stabilizer' if b is None else f'+ replanning, budget {b:g} s':32s} " + " ".join(cells))
    with atomic_path(out) as tmp:
        Path(tmp).write_text(json.dumps({"robot": a.robot, "direction": a.direction, "step": a.step,
                                         "trials": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("replan_budget_pushes.py", main))
