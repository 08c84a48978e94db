#!/usr/bin/env python
"""Benchmark of the MuJoCo check on a 3D robot (Talos by default): speed, PD alone, sensitivity.

    .venv/bin/python scripts/bench_talos.py [-o out] [--robot talos|g1|FILE.toml] [--plan PLAN.csv]
                                            [--repeat 3] [--no-sweep]

Plans the robot's default walk (Talos: 6 steps of 0.2 m, bvp planner) or reads ``--plan``, then replays it

* with the default replay options (PD + feed-forward, per-joint gains), ``--repeat`` times,
  reporting the best real-time factor of the simulation loop (simulated time / wall-clock
  time, one core) and the figures of merit;
* with PD alone at the same gains;
* with the stabilizer on the robot's simulated sensors (noiseless, the replay's default), ``--repeat``
  times (its real-time factor: the state estimator and the stabilizer's laws in Python at every
  5 ms control tick);
* (sweep) for the two gain constants of the robot file's ``[[replay.gains]]`` groups (all set
  alike): the saturation error (``kp = effort / e``) and the derivative time (``kd = T_d kp``);
  then for leg armature
  0 / 0.05 / 0.1 kg m^2 and friction 0.5 / 1.0 (see ``validate/options.py`` for what they show).

Prints the tables and writes every number to ``<out>/bench_<robot>.json``. A benchmark, not a
test: nothing here asserts.
"""

from __future__ import annotations

import argparse
import platform
import re
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from walkgen.atomic import write_json  # noqa: E402
from walkgen.cli import positive_int  # noqa: E402
from walkgen.models.registry import load_robot  # noqa: E402
from walkgen.outputs import check_output_dir  # noqa: E402
from walkgen.validation import ReplayOptions, validate_plan_file  # noqa: E402

KEYS = ("cop_x_rms_error_m", "cop_x_max_error_m", "cop_y_rms_error_m", "cop_y_max_error_m", "final_base_error_m",
        "base_x_rms_error_m", "base_y_rms_error_m", "base_z_rms_error_m", "base_roll_max_error_rad",
        "base_pitch_max_error_rad", "leg_joint_rms_error_rad", "leg_joint_max_error_rad", "joint_max_error_rad",
        "stance_slip_max_m", "footstep_max_error_m", "swing_foot_ground_contact_s", "peak_torque_max_Nm",
        "peak_torque_over_effort_limit_max_x", "peak_torque_over_effort_limit_joint",
        "feedforward_roll_residual_max_Nm", "feedforward_pitch_residual_max_Nm", "real_time_factor_x",
        "wall_time_s", "simulated_time_s", "total_time_s")


def plan(out: Path, robot: str) -> Path:
    from walkgen.planner import WalkDescription, plan_walk

    walk = WalkDescription.for_robot(robot)
    p = plan_walk(walk, "bvp")
    csv_path = p.write(out / "plans" / p.meta["robot"]["name"]).csv
    return csv_path


@contextmanager
def robot_gains(robot_file: Path, saturation_error: float, derivative_time: float):
    """A copy of the robot file with every gain group at these numbers: its path (beside the
    original, so that its relative paths still resolve)."""
    text = robot_file.read_text()
    text = re.sub(r"saturation_error = [0-9.]+", f"saturation_error = {saturation_error}", text)
    text = re.sub(r"derivative_time = [0-9.]+", f"derivative_time = {derivative_time}", text)
    with tempfile.TemporaryDirectory(dir=robot_file.parent) as tmp:
        path = Path(tmp) / robot_file.name
        path.write_text(re.sub(r'(path = ")(?![/~])', r"\1../", text))  # relative paths: one folder up
        yield str(path)


def run(path: Path, options: ReplayOptions, repeat: int = 1) -> dict:
    best = None
    for _ in range(repeat):
        r = validate_plan_file(path, options)
        if best is None or r.metrics["real_time_factor_x"] > best.metrics["real_time_factor_x"]:
            best = r
    row = {"walked": best.walked, "fall_time_s": best.fall_time, "fall_reason": best.fall_reason}
    row.update({k: best.metrics[k] for k in KEYS})
    row["peak_torque_Nm"] = best.metrics["peak_torque_Nm"]
    return row


def fmt(row: dict) -> str:
    verdict = "walked" if row["walked"] else f"FELL {row['fall_time_s']:.2f} s {row['fall_reason']}"
    return (f"{verdict:<30} CoP x {row['cop_x_rms_error_m'] * 1e3:5.1f} / {row['cop_x_max_error_m'] * 1e3:5.1f} mm  "
            f"y {row['cop_y_rms_error_m'] * 1e3:5.1f} / {row['cop_y_max_error_m'] * 1e3:5.1f} mm  "
            f"final {row['final_base_error_m'] * 1e3:5.1f} mm  "
            f"leg rms {row['leg_joint_rms_error_rad'] * 1e3:4.1f} mrad  "
            f"slip {row['stance_slip_max_m'] * 1e3:4.1f} mm  "
            f"peak {row['peak_torque_max_Nm']:5.1f} N m ({row['peak_torque_over_effort_limit_max_x']:.2f} of limit)  "
            f"RTF {row['real_time_factor_x']:4.1f}x")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default="out", help="output folder (default: out)")
    parser.add_argument("--robot", default="talos", help="robot: a name or a robot file (default: talos)")
    parser.add_argument("--plan", help="plan.csv of a walk of that robot (default: plan its default walk)")
    parser.add_argument("--repeat", type=positive_int, default=3, help="replays for the real-time factor")
    parser.add_argument("--no-sweep", action="store_true", help="skip the gain, armature and friction sweeps")
    args = parser.parse_args(argv)
    check_output_dir(args.output)  # before the long work: a file in the way, no permission
    out = Path(args.output)
    robot = load_robot(args.robot)
    robot_file = Path(robot.file)
    path = Path(args.plan) if args.plan else plan(out, args.robot)
    base = ReplayOptions(robot=args.robot).resolved()
    results: dict = {"command": " ".join(sys.argv), "machine": platform.platform(), "python": platform.python_version(),
                     "plan": str(path), "defaults": {**base.to_dict(), "robot_file": str(robot_file)},
                     "replays": {}, "gain_sweep": [], "sweep": []}
    start = time.perf_counter()
    print(f"{robot.name} replays of {path}:")
    stabilized = ReplayOptions(robot=args.robot, stabilizer=True).resolved()
    for label, opts, repeat in (("PD + feed-forward", base, args.repeat),
                                ("PD alone", replace(base, feedforward=False), 1),
                                ("stabilizer", stabilized, args.repeat)):
        row = run(path, opts, repeat)
        results["replays"][label] = row
        print(f"  {label:<18} {fmt(row)}")
    if not args.no_sweep:
        print("gains (kp = effort / e, kd = T_d kp):")
        for e in (0.03, 0.05, 0.1):
            for td in (0.02, 0.05, 0.1):
                with robot_gains(robot_file, e, td) as copy:
                    row = run(path, replace(base, robot=copy))
                row.update({"saturation_error_rad": e, "derivative_time_s": td})
                results["gain_sweep"].append(row)
                print(f"  e {e:<5g} T_d {td:<5g} {fmt(row)}")
        print("at the default gains (armature, friction):")
        for armature, friction in ((0.0, 1.0), (0.05, 1.0), (0.1, 1.0), (0.05, 0.5)):
            row = run(path, replace(base, armature=armature, contact=replace(base.contact, friction=friction)))
            row.update({"armature_kgm2": armature, "friction": friction})
            results["sweep"].append(row)
            print(f"  armature {armature:<5g} friction {friction:<4g} {fmt(row)}")
    results["total_s"] = time.perf_counter() - start
    json_path = out / f"bench_{robot.name}.json"
    write_json(json_path, results)
    print(f"wrote {json_path} ({results['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("bench_talos.py", main))
