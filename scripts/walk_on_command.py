#!/usr/bin/env python
"""Walks on command, changed mid-walk (docs/commands-loop.md): for each robot, plan a walk forward
at the schedule's first speed, replay it in MuJoCo with the stabilizer and replanning while a
teleoperator's schedule (``examples/commands/<robot>_30s.toml``) changes the remaining footsteps
at the next touchdown after each command, write the plan, the validation, the Rerun recording,
and one figure of the paths (commanded against walked) for every robot.

    .venv/bin/python scripts/walk_on_command.py [-o out/on_command] [--robots talos g1]
        [--figure docs/walk_on_command_paths.png]

Prints one Markdown row per robot: the verdict, the CoP's RMS distance from the planned ZMP (the
plans the loop tracked), the command changes and replans, the walked path against the commands
as sent and as stepped (each command from its touchdown), and the times. A report, not a test
(``tests/test_commands_long.py`` runs it and checks the verdicts).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import walkgen  # noqa: E402
from walkgen.models.registry import load_robot  # noqa: E402
from walkgen.outputs import check_output_dir  # noqa: E402
from walkgen.planner.plan import read_plan_csv  # noqa: E402
from walkgen.validation.commanded import commands_option  # noqa: E402
from walkgen.viz.commands import paths_figure  # noqa: E402
from walkgen.viz.recording import record_plan  # noqa: E402
from walkgen.viz.trace import read_validation  # noqa: E402

HEADER = ("| robot | schedule | verdict | CoP RMS [mm] | changes / replans | walked path from the commands as sent: "
          "RMS, max, end [mm], heading [°] | as stepped: RMS, max, end [mm], heading [°] | planning, replay [s] |\n"
          "|---|---|---|---|---|---|---|---|")


def walk_on_command(robot: str, commands: Path, out: Path) -> tuple[str, tuple]:
    """Plan, replay with the schedule, write everything under ``out``; (the Markdown row, the figure's run)."""
    option = commands_option(str(commands))
    first = {k: v for k, v in option["command"][0].items() if k != "t"}
    duration = option["duration"]
    started = time.perf_counter()
    plan = walkgen.plan(robot=robot, commands=[first], duration=duration)
    planned = time.perf_counter() - started
    csv_path = plan.write(out).csv
    started = time.perf_counter()
    result = walkgen.validate(plan, stabilizer=True, replan=True, commands=str(commands))
    replayed = time.perf_counter() - started
    result.write(out)
    record_plan(csv_path, out)
    m = result.metrics

    def path(prefix: str) -> str:
        heading = round(m[prefix + "_end_heading_rad"] * 57.29578, 1) + 0.0  # + 0.0: no "-0.0"
        return (f"{m[prefix + '_path_rms_m'] * 1e3:.0f}, {m[prefix + '_path_max_m'] * 1e3:.0f}, "
                f"{m[prefix + '_end_position_m'] * 1e3:.0f}, {heading:.1f}")

    changes = result.command_changes or []
    row = (f"| {robot} | `{commands.relative_to(ROOT) if commands.is_relative_to(ROOT) else commands}` | "
           f"{result.verdict} | {m['cop_rms_error_m'] * 1e3:.1f} | {len(changes)} / {len(result.replans)} | "
           f"{path('command')} | {path('stepped')} | {planned:.1f}, {replayed:.0f} |")
    table = read_plan_csv(csv_path)
    return row, (robot, table, read_validation(out, table.sha256), load_robot(robot))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", default="out/on_command", help="folder for each robot's files")
    parser.add_argument("--robots", nargs="+", default=["talos", "g1"])
    parser.add_argument("--commands", nargs="+", default=None, metavar="FILE.toml",
                        help="one schedule per robot (default: examples/commands/<robot>_30s.toml)")
    parser.add_argument("--figure", default=None, help="the paths figure (default: OUTPUT/paths.png)")
    args = parser.parse_args()
    check_output_dir(args.output)  # before the long work: a file in the way, no permission
    out = Path(args.output)
    files = args.commands or [ROOT / "examples" / "commands" / f"{r}_30s.toml" for r in args.robots]
    if len(files) != len(args.robots):
        parser.error("give one --commands file per robot")
    for robot, commands in zip(args.robots, files):  # every robot and schedule read before the first walk
        load_robot(robot)
        commands_option(str(Path(commands).resolve()))
    print(HEADER)
    runs = []
    for robot, commands in zip(args.robots, files):
        row, run = walk_on_command(robot, Path(commands).resolve(), out / robot)
        print(row, flush=True)
        runs.append(run)
    figure = paths_figure(runs, args.figure or out / "paths.png")
    print(f"\nwrote {figure} and, per robot, plan.csv, validation.json, walk.rrd under {out}")
    return 0


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("walk_on_command.py", main))
