#!/usr/bin/env python
"""Pushed states on the stairs examples, replanned: how many the capture rule brings to rest, and
which footsteps it takes (docs/replanning.md, "Onto the terrain").

    .venv/bin/python scripts/stairs_capture.py [-o out/stairs_capture.json] [--no-terrain-pass]

Each stairs example (Talos up and down, the paper biped up and down) is planned, then replanned
with ``walkgen.replan`` from its own state at 30 % and 50 % of each of its first four single
supports, the base pushed forward or back (Talos 0.15, 0.3, 0.45 m/s forward, 0.15, 0.3 back; the
paper biped 0.1, 0.2, 0.3 forward, 0.1, 0.2 back), as the replay loop asks (``joint_limit_margin =
0``, no capture retries). ``--no-terrain-pass`` runs the capture rule without its second pass onto
the terrain, for comparison. Prints one line per state whose outcome is a capture with a footstep
on another tread than planned, the count, and writes every outcome to the JSON file. About 2-4 min
(the second pass is what the refused states cost again).

A report, not a test: ``tests/test_replan.py`` checks a capture onto the next tread.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import walkgen  # noqa: E402
from walkgen.atomic import write_json  # noqa: E402
from walkgen.outputs import check_output_file  # noqa: E402
from walkgen.planner import replan as replanning  # noqa: E402
from walkgen.planner.replan import pushed_state  # noqa: E402

EXAMPLES = {"talos_stairs": False, "talos_stairs_down": False, "planar_stairs_up": True, "planar_stairs_down": True}
PUSHES = {False: (0.15, 0.3, 0.45, -0.15, -0.3), True: (0.1, 0.2, 0.3, -0.1, -0.2)}  # [m/s], by planar


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", default="out/stairs_capture.json")
    parser.add_argument("--no-terrain-pass", action="store_true", help="the capture rule without its second pass")
    args = parser.parse_args()
    check_output_file(args.output)  # before the long work: a file in the way, no permission
    if args.no_terrain_pass:  # the rule's first pass only: a refusal off the terrain is not tried again
        inner = replanning._replan_walk

        def first_pass_only(*a, off_terrain, **k):
            return inner(*a, off_terrain=[], **k)

        replanning._replan_walk = first_pass_only
    outcomes, started = {}, time.perf_counter()
    for name, planar in EXAMPLES.items():
        plan = walkgen.plan(str(ROOT / "examples" / "walks" / f"{name}.toml"))
        planned = [(f["foot"], f["z"]) for f in plan.meta["footsteps"][2:]]
        for ph in [p for p in plan.meta["phases"] if p["kind"] == "single"][:4]:
            for share in (0.3, 0.5):
                t = round((ph["t0"] + share * (ph["t1"] - ph["t0"])) / 0.005) * 0.005
                for dv in PUSHES[planar]:
                    state = pushed_state(plan, t, [dv] if planar else [dv, 0.0])
                    key = f"{name} t={t:.3f} s dv={dv:+.2f} m/s"
                    try:
                        new = walkgen.replan(plan, t, state, joint_limit_margin=0.0, capture_retries=0)
                    except walkgen.WalkgenError as exc:
                        outcomes[key] = {"captured": False, "error": type(exc).__name__}
                        continue
                    steps = [(f["foot"], round(f["x"], 3), f["z"]) for f in new.meta["footsteps"][2:]]
                    other = [s for s, p in zip(steps, planned) if s[2] != p[1]]
                    outcomes[key] = {"captured": True, "footsteps": steps, "other_tread": bool(other)}
                    if other:
                        print(f"{key}: captured with {other} on another tread than planned", flush=True)
    captured = sum(o["captured"] for o in outcomes.values())
    print(f"captured {captured} of {len(outcomes)} pushed states ({time.perf_counter() - started:.0f} s)"
          + (" without the terrain pass" if args.no_terrain_pass else ""))
    out = Path(args.output)
    write_json(out, {"terrain_pass": not args.no_terrain_pass, "captured": captured,
                     "states": len(outcomes), "outcomes": outcomes})
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("stairs_capture.py", main))
