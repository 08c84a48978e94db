#!/usr/bin/env python
"""Every nominal walk with the walking stabilizer on noiseless, default and 3x-default sensors.

    .venv/bin/python scripts/sensor_noise_table.py [--jobs 2] [--seed 0] [--scales 0 1 3]

Plans the default walks of the paper biped, Talos and the G1 and every ``examples/walks/*.toml``,
replays each with the stabilizer reading the state estimator on the robot's sensors (its
``[sensors]``) with every noise times each scale (the ``sensor_noise`` perturbation), and prints
one Markdown row per walk: the verdict and the CoP's RMS distance from the planned ZMP per scale,
the ratio of the default's to the noiseless one (the issue's bound: 1.5), and the estimator's
errors at the default noise (RMS / max). A report, not a test (``tests/test_estimator.py`` bounds
the estimator on two of these).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from walkgen.cli import positive_int  # noqa: E402


def walks() -> list[tuple[str, object]]:
    from walkgen.planner import WalkDescription

    out = [("paper_biped (default walk)", WalkDescription()),
           ("talos (default walk)", WalkDescription.for_robot("talos")),
           ("g1 (default walk)", WalkDescription.for_robot("g1"))]
    for toml in sorted((ROOT / "examples" / "walks").glob("*.toml")):
        out.append((f"`{toml.name}`", WalkDescription.from_toml(toml)))
    return out


def replay(job):
    """(name, scale, verdict, walked, followed, CoP RMS [m], metrics) of one stabilized replay."""
    name, csv_path, scale, seed = job
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation import ReplayOptions, validate_plan_table
    from walkgen.validation.perturbations import Perturbation

    noise = [Perturbation.make("sensor_noise", scale=scale)] if scale else []
    r = validate_plan_table(read_plan_csv(csv_path), ReplayOptions(stabilizer=True), perturbations=noise, seed=seed)
    verdict = "fell" if not r.walked else ("walked" if r.followed_plan else "off the plan")
    return name, scale, verdict, r.metrics["cop_rms_error_m"], r.metrics


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=positive_int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scales", type=float, nargs="+", default=[0.0, 1.0, 3.0])
    args = parser.parse_args()
    from walkgen.planner import plan_walk

    tmp = Path(tempfile.mkdtemp(prefix="noise_table_"))
    jobs = []
    for i, (name, walk) in enumerate(walks()):
        csv_path = plan_walk(walk).write(tmp / str(i)).csv
        jobs += [(name, str(csv_path), s, args.seed) for s in args.scales]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(replay, jobs))
    by = {(n, s): (v, c, m) for n, s, v, c, m in results}
    head = " | ".join(f"sensors x{s:g}: verdict, CoP RMS [mm]" for s in args.scales)
    print(f"| walk | {head} | x1 / x0 | estimator at x1, RMS / max: tilt [mrad], base velocity [mm/s], "
          f"DCM [mm], contact wrong |")
    print("|---|" + "---|" * len(args.scales) + "---|---|")
    for name, _ in walks():
        cells = [f"{by[name, s][0]}, {by[name, s][1] * 1e3:.1f}" for s in args.scales]
        ratio = by[name, 1.0][1] / by[name, 0.0][1] if (name, 1.0) in by and (name, 0.0) in by else float("nan")
        m = by.get((name, 1.0), (None, None, {}))[2]
        est = (f"{m['estimator_tilt_rms_error_rad'] * 1e3:.2f} / {m['estimator_tilt_max_error_rad'] * 1e3:.2f}, "
               f"{m['estimator_base_velocity_rms_error_m_s'] * 1e3:.0f} / "
               f"{m['estimator_base_velocity_max_error_m_s'] * 1e3:.0f}, "
               f"{m['estimator_dcm_rms_error_m'] * 1e3:.1f} / {m['estimator_dcm_max_error_m'] * 1e3:.1f}, "
               f"{m['estimator_contact_mismatch_x']:.1%}") if m else "-"
        print(f"| {name} | {' | '.join(cells)} | {ratio:.2f} | {est} |")
    return 0


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("sensor_noise_table.py", main))
