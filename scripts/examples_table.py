#!/usr/bin/env python
"""The footstep examples' table (docs/benchmarks.md): plan each ``examples/walks/*.toml``, replay it in
MuJoCo on its terrain, and print one Markdown row per example.

    .venv/bin/python scripts/examples_table.py [-o out/examples]

Columns: the ZMP error recomputed from plan.csv alone (:func:`walkgen.planner.evaluate.evaluate`,
the same plane definition as the planner), Newton iterations, planning time (wall clock, this
machine), the replay's verdict and its CoP RMS distance from the planned ZMP, open loop, with
the walking stabilizer (``walkgen validate --stabilizer``) and with the walk replanned in the loop
(``--stabilizer --replan``: its replans, those that took effect). Plans and validations are written
under ``-o``.

A second table pushes each example forward in mid single support of footstep 2 (the paper biped
12 N s, Talos 40 N s; 0.1 s), with the stabilizer alone and with replanning, and checks every
footstep of every replan that took effect against the plan's treads, in this script's own
geometry: a raised footstep's sole (its four corners) inside a tread of its height, a floor
footstep's sole touching no tread's footprint.

A report, not a test: nothing here asserts (the test suite checks the same examples in
``tests/test_footsteps.py``, the treads of a replan in ``tests/test_replan.py``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from walkgen.models.registry import load_robot  # noqa: E402
from walkgen.models.terrain import Box, polygon_distance, rectangle  # noqa: E402
from walkgen.outputs import check_output_dir  # noqa: E402
from walkgen.planner import WalkDescription, plan_walk  # noqa: E402
from walkgen.planner.evaluate import evaluate  # noqa: E402
from walkgen.planner.plan import read_plan_csv  # noqa: E402
from walkgen.validation import ReplayOptions, validate_plan_file, validate_plan_table  # noqa: E402
from walkgen.validation.perturbations import Perturbation  # noqa: E402

#: [N s] the forward push of the second table, per robot (0.1 s in mid single support of footstep 2)
PUSH_NS = {"paper_biped": 12.0, "talos": 40.0}


def row(toml: Path, out: Path) -> str:
    walk = WalkDescription.from_toml(toml)
    plan = plan_walk(walk)
    csv_path = plan.write(out / toml.stem).csv
    table = read_plan_csv(csv_path)
    err = evaluate(table, load_robot(walk.robot)).max_error()
    result = validate_plan_file(csv_path)
    result.write(out / toml.stem)
    stabilized = validate_plan_file(csv_path, ReplayOptions(stabilizer=True))
    replanned = validate_plan_file(csv_path, ReplayOptions(stabilizer=True, replan=True))

    def cop(r) -> str:
        m = r.metrics
        text = f"{m['cop_rms_error_m'] * 1e3:.1f}"
        if not plan.planar:
            text += f" ({m['cop_x_rms_error_m'] * 1e3:.1f} / {m['cop_y_rms_error_m'] * 1e3:.1f})"
        return text

    return (f"| `{toml.name}` | {walk.robot} | {len(walk.footsteps)} | {err:.1e} | "
            f"{plan.meta['solver']['newton_iterations']} | {plan.meta['timings']['total_s']:.1f} | "
            f"{result.verdict} | {cop(result)} | {stabilized.verdict} | {cop(stabilized)} | "
            f"{replanned.verdict} | {cop(replanned)} | {_taken(replanned)} |")


def _short(result) -> str:
    """The verdict in a few words (the replay's own message has every detail)."""
    if not result.walked:
        return f"fell (t = {result.fall_time:.2f} s)"
    return "walked" if result.followed_plan else "walked, off the plan"


def _taken(result) -> str:
    return f"{sum(r['effect_t_s'] is not None for r in result.replans)} of {len(result.replans)}"


def off_treads(record: dict, boxes: list[Box], sole: tuple) -> list[str]:
    """The footsteps of one replan's ``footsteps_after`` that are not on the terrain's treads: a
    raised footstep whose sole is not inside a tread of its height, a floor footstep whose sole
    meets a tread's footprint."""
    treads = [b for b in boxes if b.top > 1e-9]
    bad = []
    for fs in record["footsteps_after"]:
        corners = rectangle([fs["x"], fs["y"]], fs["yaw"], *sole)
        if fs["z"] > 1e-9:
            ok = any(abs(b.top - fs["z"]) < 1e-6 and _inside(corners, b.corners_xy()) for b in treads)
        else:
            ok = all(polygon_distance(corners, b.corners_xy()) > 0.0 for b in treads)
        if not ok:
            bad.append(f"step {fs['step']} at t = {record['t_s']:.2f} s")
    return bad


def _inside(points, polygon) -> bool:
    """Whether every point (n, 2) lies in the counter-clockwise convex ``polygon`` (m, 2)."""
    edges = [(polygon[i], polygon[(i + 1) % len(polygon)]) for i in range(len(polygon))]
    return all((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= -1e-12
               for a, b in edges for p in points)


def pushed_row(toml: Path, out: Path) -> str:
    walk = WalkDescription.from_toml(toml)
    table = read_plan_csv(out / toml.stem / "plan.csv")
    robot = load_robot(walk.robot)
    push = [Perturbation.make("push", impulse=PUSH_NS[walk.robot], direction="forward",
                              phase="mid_single_support", step=2)]
    alone = validate_plan_table(table, ReplayOptions(stabilizer=True), perturbations=push)
    replanned = validate_plan_table(table, ReplayOptions(stabilizer=True, replan=True), perturbations=push)
    boxes = [Box.from_dict(b) for b in (table.meta.get("terrain") or {}).get("boxes", ())]
    taken = [r for r in replanned.replans if r["effect_t_s"] is not None]
    moved = [max(abs(v) for v in r["capture_step_moved_m"]) for r in taken if r["capture_step_moved_m"]]
    bad = [b for r in taken for b in off_treads(r, boxes, (robot.sole_length, robot.sole_width))]
    treads = sum(b.top > 1e-9 for b in boxes)
    where = "on its tread" if treads else "off the treads (flat ground)"
    check = f"every one {where}" if not bad else "OFF: " + ", ".join(bad)
    return (f"| `{toml.name}` | {PUSH_NS[walk.robot]:g} | {_short(alone)} | {_short(replanned)} | "
            f"{_taken(replanned)} | {f'{max(moved) * 1e3:.0f}' if moved else '-'} | {treads} | {check} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", default="out/examples", help="folder for the plans and validations")
    args = parser.parse_args()
    check_output_dir(args.output)  # before the long work: a file in the way, no permission
    out = Path(args.output)
    print("| example | robot | footsteps | ZMP error, independent [m] | Newton iterations | planning [s] | "
          "replay verdict | CoP RMS [mm] (x / y) | with the stabilizer | CoP RMS [mm] | with replanning | "
          "CoP RMS [mm] | replans taken |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    walks = sorted((ROOT / "examples" / "walks").glob("*.toml"))
    for toml in walks:
        print(row(toml, out), flush=True)
    print()
    print("| example, pushed forward in mid single support of footstep 2 | push [N s] | stabilizer | "
          "stabilizer + replanning | replans taken | largest step move [mm] | treads | "
          "footsteps of the replans taken |")
    print("|---|---|---|---|---|---|---|---|")
    for toml in walks:
        if WalkDescription.from_toml(toml).robot in PUSH_NS:
            print(pushed_row(toml, out), flush=True)
    return 0


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("examples_table.py", main))
