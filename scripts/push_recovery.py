#!/usr/bin/env python
"""A pushed walk recovered by stepping: one robot's default walk, pushed, replayed in MuJoCo with the
stabilizer alone and with replanning in the loop, and one figure of both (where the feet stood,
the centre of mass and the DCM, the replans: :mod:`walkgen.viz.recovery`).

    .venv/bin/python scripts/push_recovery.py [-o out/push_recovery] [--robot g1] [--impulse 9]
        [--direction outward] [--step 2] [--phase mid_single_support] [--figure docs/push_recovery.png]

The default is the Unitree G1 pushed 9 N·s (0.27 m/s) outward, to its left while it stands on its
left foot, in mid single support of footstep 2: the stabilizer alone falls, replanning moves the
swinging foot under the pushed DCM. Writes, under the output folder, the plan, each replay's
validation folder and Rerun recording (``stabilizer/``, ``replanning/``) and the figure; prints
one Markdown row per replay. A report, not a test (``tests/test_replan_loop.py`` checks pushes
replanned in the loop).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import walkgen  # noqa: E402
from walkgen.cli import guarded  # noqa: E402
from walkgen.errors import ConfigError  # noqa: E402
from walkgen.models.registry import load_robot  # noqa: E402
from walkgen.outputs import check_output_dir, check_output_file  # noqa: E402
from walkgen.planner.plan import read_plan_csv  # noqa: E402
from walkgen.validation.perturbations import DIRECTIONS, PHASES, STANCE_DIRECTIONS, Perturbation  # noqa: E402
from walkgen.viz.recording import record_plan  # noqa: E402
from walkgen.viz.recovery import figure_format, recovery_figure  # noqa: E402
from walkgen.viz.trace import read_validation  # noqa: E402

HEADER = ("| replay | verdict | replans (in effect) | next step moved [mm] | CoP RMS from the plan tracked [mm] | "
          "replay [s] |\n"
          "|---|---|---|---|---|---|")
FIGURE = "push_recovery.png"  #: the figure's name in the output folder, by default
REPLAYS = (("stabilizer alone", "stabilizer", dict(stabilizer=True)),
           ("stabilizer + replanning", "replanning", dict(stabilizer=True, replan=True)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", default="out/push_recovery", help="folder for the plan and the replays")
    parser.add_argument("--robot", default="g1", help="a robot's name or robot file (default: g1)")
    parser.add_argument("--impulse", type=float, default=9.0, help="[N·s] (default: 9)")
    parser.add_argument("--direction", default="outward", choices=[*DIRECTIONS, *STANCE_DIRECTIONS],
                        help="world axes, or outward / inward from the stance foot (default: outward)")
    parser.add_argument("--step", type=int, default=2, help="the footstep the push is timed on (default: 2)")
    parser.add_argument("--phase", default="mid_single_support", choices=PHASES)
    parser.add_argument("--figure", default=None, help="the figure (default: OUTPUT/push_recovery.png)")
    args = parser.parse_args()
    check_output_dir(args.output)  # before the long work: a file in the way, no permission
    figure = Path(args.figure) if args.figure else Path(args.output) / FIGURE
    check_output_file(figure)
    figure_format(figure)  # .png, .pdf or .svg
    if not args.impulse > 0:
        raise ConfigError(f"--impulse {args.impulse:g}: a push of {args.impulse:g} N·s pushes nothing; give an "
                          f"impulse > 0 [N·s]")
    robot = load_robot(args.robot)
    push = Perturbation.make("push", impulse=args.impulse, direction=args.direction, step=args.step,
                             phase=args.phase)
    out = Path(args.output)
    print(f"planning the default walk of {robot.name}", file=sys.stderr, flush=True)
    plan = walkgen.plan(robot=args.robot)
    push.check_for(plan.planar, plan.meta)  # a footstep the plan has, a direction the robot can be pushed in
    csv_path = plan.write(out).csv
    table = read_plan_csv(csv_path)
    print(HEADER)
    runs = []
    for title, folder, options in REPLAYS:
        print(f"replaying: {title} (pushed {push.label()})", file=sys.stderr, flush=True)
        started = time.perf_counter()
        result = walkgen.validate(plan, perturbations=[push], **options)
        took = time.perf_counter() - started
        result.write(out / folder)
        record_plan(csv_path, out / folder, out / folder / "walk.rrd")
        replans = result.replans or []
        adopted = [r for r in replans if r.get("outcome") == "replanned"]
        moved = [f"{1e3 * float(np.linalg.norm(r['capture_step_moved_m'])):.0f}" for r in adopted
                 if r.get("capture_step_moved_m")]
        on = result.metrics.get("against_tracked_plan") or result.metrics  # the plan the loop tracked, if replanned
        print(f"| {title} | {result.verdict} | {len(replans)} ({len(adopted)}) | {', '.join(moved) or '-'} | "
              f"{on['cop_rms_error_m'] * 1e3:.1f} | {took:.0f} |", flush=True)
        runs.append((title, table, read_validation(out / folder, table.sha256), robot))
    recovery_figure(runs, figure)
    stale = out / FIGURE
    if figure.resolve() != stale.resolve() and stale.is_file():  # an earlier run's, of another plan perhaps
        stale.unlink()
    print(f"\nwrote {figure}; the plan under {out}, each replay's validation.json, sim.csv and walk.rrd in "
          f"{out / 'stabilizer'} and {out / 'replanning'}")
    return 0


if __name__ == "__main__":
    sys.exit(guarded("push_recovery.py", main))
