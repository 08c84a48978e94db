#!/usr/bin/env python
"""The robustness tables of docs/benchmarks.md, from a sweep's ``robustness.json`` (``walkgen sweep ... -o DIR``).

    .venv/bin/python scripts/robustness_table.py out/sweep [--transpose]
    .venv/bin/python scripts/robustness_table.py out/sweep --columns

One Markdown table: a row per push direction and phase (the largest push survived below the
first fall on the grid, N·s; ">= X" when nothing fell on the grid) and per perturbation class
(trials walked / trials), a column per plan (its folder's name; ``<plan> + stabilizer`` for the
stabilized replays). ``--transpose``: a row per plan instead (for sweeps of many plans).
``--columns``: the three-column robustness table of docs/benchmarks.md from every trial recorded
in the folder's ``trials.jsonl`` (all the sweep files run into it, on perfect sensors): a row per
plan, push direction and phase, the columns open loop / stabilizer / stabilizer + replanning, each
cell the largest push survived below the first fall [N·s] and the first fall in brackets (">= X"
when nothing fell on its grid), then the grid each column ran and a row for the nominal walk
(verdict and CoP RMS from the planned ZMP). A report, not a test.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from walkgen.validation.sweep import display_name, largest_survived  # noqa: E402

COLUMNS = (("open loop", lambda r: r.get("stabilizer") is None),
           ("stabilizer", lambda r: r.get("stabilizer") is not None and not r.get("replan")),
           ("stabilizer + replanning", lambda r: bool(r.get("replan"))))


def _grid(values: list) -> str:
    """A sorted grid of impulses as runs: 0, 5-25 by 5, 26-30 by 1."""
    v = sorted(set(values))
    out, i = [], 0
    while i < len(v):
        j = i
        while j + 2 < len(v) and abs((v[j + 2] - v[j + 1]) - (v[j + 1] - v[j])) < 1e-9:
            j += 1
        if j > i:
            step = v[i + 1] - v[i]
            out.append(f"{v[i]:g}-{v[j + 1]:g} by {step:g}")
            i = j + 2
        else:
            out.append(f"{v[i]:g}")
            i += 1
    return ", ".join(out)


def column_rows(trials: list[dict]) -> list[str]:
    """The three-column table (module docstring) of the trial records ``trials``."""
    clean = [r for r in trials if not r.get("sensor_noise") and ("error" not in r or r.get("perturbation"))]
    cases = {}
    nominal = {}
    for r in clean:
        col = next(name for name, test in COLUMNS if test(r))
        pert = r.get("perturbation") or {}
        if r.get("class") == "nominal" or not pert:
            nominal[(r["plan"], col)] = r
            continue
        if pert.get("kind", r.get("class")) != "push":
            continue
        params = pert.get("params", pert)
        key = (r["plan"], params["direction"], params["phase"], params.get("step"))
        fell = None if "error" in r else not r["walked"]  # None: the trial ended in an error
        cases.setdefault(key, {}).setdefault(col, []).append((float(params["impulse"]), fell))
    lines = ["| plan, push | " + " | ".join(name for name, _ in COLUMNS) + " | grids [N·s] |",
             "|---" * (len(COLUMNS) + 2) + "|"]
    for (plan, direction, phase, step), cols in sorted(cases.items()):
        cells, grids = [], []
        for name, _ in COLUMNS:
            pairs = list(cols.get(name, []))
            for key, r in nominal.items():  # the nominal walk is the push of 0 N·s
                if key == (plan, name):
                    pairs.append((0.0, not r["walked"]))
            if not pairs:
                cells.append("-")
                grids.append("-")
                continue
            res = largest_survived(pairs)
            best = "fell at the smallest" if res["largest_survived_Ns"] is None else f"{res['largest_survived_Ns']:g}"
            cells.append(_cell(best, res))
            grids.append(_grid(res["grid_Ns"]))
        label = f"{Path(plan).parent.name}, {direction}, {phase.replace('_', ' ')} of footstep {step}"
        lines.append(f"| {label} | " + " | ".join(cells) + " | " + "; ".join(grids) + " |")
    for plan in sorted({p for p, _ in nominal}):
        cells = []
        for name, _ in COLUMNS:
            r = nominal.get((plan, name))
            cells.append("-" if r is None else f"{r['verdict']}, CoP {r['cop_rms_error_m'] * 1e3:.2f} mm RMS")
        lines.append(f"| {Path(plan).parent.name}, nominal | " + " | ".join(cells) + " | |")
    return lines


def _cell(best: str, res: dict) -> str:
    """A three-column cell: the largest push survived, the first fall in brackets (">= X": none on
    the grid), and the impulses whose trial ended in an error (no result)."""
    if res["no_fall_on_grid"]:
        return f">= {best}"
    text = best if res["first_fall_Ns"] is None else f"{best} ({res['first_fall_Ns']:g})"
    errors = res.get("errors_Ns") or []
    return text + (f", error at {', '.join(f'{i:g}' for i in errors)}" if errors else "")


def _push(cell: dict | None) -> str:
    if cell is None:
        return "-"
    best = cell["largest_survived_Ns"]
    text = "fell at 0" if best is None else f"{best:g}"
    errors = cell.get("errors_Ns") or []
    return (f">= {text}" if cell["no_fall_on_grid"] else text) + (
        f" (error at {', '.join(f'{i:g}' for i in errors)})" if errors else "")


def rows(summary: dict) -> tuple[list[str], list[tuple[str, list[str]]]]:
    plans = summary["plans"]
    labels = list(plans)
    cases = sorted({(d, ph) for p in plans.values() for d, phases in p["largest_push"].items() for ph in phases})
    classes = sorted({c for p in plans.values() for c in p["pass_rate"] if c != "push"})
    out = []
    for d, ph in cases:
        out.append((f"largest push survived [N·s], {d}, {ph.replace('_', ' ')}",
                    [_push(plans[label]["largest_push"].get(d, {}).get(ph)) for label in labels]))
    for c in classes:
        cells = []
        for label in labels:
            pr = plans[label]["pass_rate"].get(c)
            cells.append("-" if pr is None else f"{pr['walked']}/{pr['trials']}")
        out.append((f"{c} (walked / trials)", cells))
    return labels, out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep_dir", help="the sweep's output folder (with robustness.json)")
    parser.add_argument("--transpose", action="store_true", help="a row per plan")
    parser.add_argument("--columns", action="store_true",
                        help="the three-column table (open loop / stabilizer / + replanning) of trials.jsonl")
    args = parser.parse_args()
    needed = Path(args.sweep_dir) / ("trials.jsonl" if args.columns else "robustness.json")
    if not needed.is_file():
        parser.error(f"{needed} does not exist: give the output folder of a `walkgen sweep`")
    if args.columns:
        path = Path(args.sweep_dir) / "trials.jsonl"
        trials = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        print("\n".join(column_rows(trials)))
        return 0
    summary = json.loads((Path(args.sweep_dir) / "robustness.json").read_text())
    labels, table = rows(summary)
    if args.transpose:
        print("| plan | " + " | ".join(name for name, _ in table) + " |")
        print("|---" * (len(table) + 1) + "|")
        for i, label in enumerate(labels):
            print(f"| {display_name(label)} | " + " | ".join(cells[i] for _, cells in table) + " |")
    else:
        print("| | " + " | ".join(map(display_name, labels)) + " |")
        print("|---" * (len(labels) + 1) + "|")
        for name, cells in table:
            print(f"| {name} | " + " | ".join(cells) + " |")
    print(f"\n{summary['trials_done']} of {summary['trials']} trials done.")
    return 0


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("robustness_table.py", main))
