#!/usr/bin/env python
"""Benchmark of the MuJoCo check: speed, PD alone against PD + feed-forward, sensitivity.

    .venv/bin/python scripts/bench_validate.py [-o out] [--repeat 3] [--no-sweep]

Plans the default 4-step walk and a 10-step walk with the bvp planner (or reads ``--plan4`` /
``--plan10``), then replays each

* with the default replay options (PD + feed-forward), ``--repeat`` times, reporting the best
  real-time factor of the simulation loop (simulated time / wall-clock time, one core);
* with PD alone at the same gains, and with PD alone at 10x the stiffness;
* with the stabilizer on its simulated sensors (noiseless, the replay's default; a sweep's
  ``sensor_noise`` adds noise), ``--repeat`` times;
* (sweep) at the default gains for friction 0.5 / 0.8 / 1.0 and joint armature 0 / 0.05 kg m^2,
  the two settings the replay is sensitive to (see ``validate/options.py``).

Prints the tables and writes every number to ``<out>/bench_validate.json``. A benchmark, not a
test: nothing here asserts.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from walkgen.atomic import write_json  # noqa: E402
from walkgen.cli import positive_int  # noqa: E402
from walkgen.outputs import check_output_dir  # noqa: E402
from walkgen.validation import ReplayOptions, validate_plan_file  # noqa: E402


def paper_kp() -> float:
    """The paper biped's PD stiffness [N m/rad], the one of every gain group of its robot file."""
    from walkgen.models import load_robot

    [kp] = {g.kp for g in load_robot("paper_biped").replay.groups}
    return kp


KEYS = ("cop_rms_error_m", "cop_max_error_m", "final_base_error_m", "base_x_rms_error_m", "base_z_rms_error_m",
        "base_pitch_rms_error_rad", "joint_rms_error_rad", "joint_max_error_rad", "stance_slip_max_m",
        "swing_foot_ground_contact_s", "peak_torque_max_Nm", "real_time_factor_x", "wall_time_s",
        "simulated_time_s")


def plan(out: Path, steps: int) -> Path:
    from walkgen.planner import WalkDescription, plan_walk

    p = plan_walk(WalkDescription(steps=steps), "bvp")
    csv_path = p.write(out / f"plans/{steps}_steps").csv
    return csv_path


def run(path: Path, options: ReplayOptions, repeat: int = 1) -> dict:
    best = None
    for _ in range(repeat):
        r = validate_plan_file(path, options)
        if best is None or r.metrics["real_time_factor_x"] > best.metrics["real_time_factor_x"]:
            best = r
    row = {"walked": best.walked, "fall_time_s": best.fall_time, "fall_reason": best.fall_reason}
    row.update({k: best.metrics[k] for k in KEYS})
    return row


def fmt(row: dict) -> str:
    verdict = "walked" if row["walked"] else f"FELL {row['fall_time_s']:.2f} s {row['fall_reason']}"
    return (f"{verdict:<36} CoP rms {row['cop_rms_error_m'] * 1e3:6.1f} mm  "
            f"max {row['cop_max_error_m'] * 1e3:6.1f} mm  "
            f"final {row['final_base_error_m'] * 1e3:7.1f} mm  joint rms {row['joint_rms_error_rad'] * 1e3:5.1f} mrad  "
            f"peak {row['peak_torque_max_Nm']:6.1f} N m  RTF {row['real_time_factor_x']:5.1f}x")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default="out", help="output folder (default: out)")
    parser.add_argument("--plan4", help="plan.csv of the 4-step walk (default: plan it)")
    parser.add_argument("--plan10", help="plan.csv of the 10-step walk (default: plan it)")
    parser.add_argument("--repeat", type=positive_int, default=3, help="replays per walk for the real-time factor")
    parser.add_argument("--no-sweep", action="store_true", help="skip the friction x armature sweep")
    args = parser.parse_args(argv)
    check_output_dir(args.output)  # before the long work: a file in the way, no permission
    out = Path(args.output)
    plans = {"4 steps": Path(args.plan4) if args.plan4 else plan(out, 4),
             "10 steps": Path(args.plan10) if args.plan10 else plan(out, 10)}
    base = ReplayOptions(robot="paper_biped").resolved()  # the defaults in force, armature included
    variants = {"PD + feed-forward": base, "PD alone": replace(base, feedforward=False),
                "PD alone, kp x10": replace(base, feedforward=False, kp=10 * paper_kp()),
                "stabilizer": ReplayOptions(robot="paper_biped", stabilizer=True).resolved()}
    results: dict = {"command": " ".join(sys.argv), "machine": platform.platform(), "python": platform.python_version(),
                     "defaults": base.to_dict(), "plans": {k: str(v) for k, v in plans.items()}, "replays": {},
                     "sweep": []}
    start = time.perf_counter()
    print("replays (default options unless stated):")
    for walk, path in plans.items():
        for label, opts in variants.items():
            row = run(path, opts, args.repeat if label in ("PD + feed-forward", "stabilizer") else 1)
            results["replays"][f"{walk} / {label}"] = row
            print(f"  {walk:<9} {label:<18} {fmt(row)}")
    if not args.no_sweep:
        print("sensitivity at the default gains (friction x armature):")
        for walk, path in plans.items():
            for armature in (0.0, base.armature):
                for friction in (0.5, 0.8, 1.0):
                    opts = replace(base, armature=armature, contact=replace(base.contact, friction=friction))
                    row = run(path, opts)
                    row.update({"walk": walk, "armature_kgm2": armature, "friction": friction})
                    results["sweep"].append(row)
                    print(f"  {walk:<9} armature {armature:<5g} friction {friction:<4g} {fmt(row)}")
    results["total_s"] = time.perf_counter() - start
    path = out / "bench_validate.json"
    write_json(path, results)
    print(f"wrote {path} ({results['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("bench_validate.py", main))
