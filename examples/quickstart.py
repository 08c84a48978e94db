#!/usr/bin/env python3
"""Plan the paper's walk, replay it in MuJoCo, write the files: the README's API example.

    python examples/quickstart.py [OUT_DIR]        (default: out_quickstart)
"""

import sys

import walkgen

out = sys.argv[1] if len(sys.argv) > 1 else "out_quickstart"

plan = walkgen.plan()                       # the paper's robot and walk: 4 steps of 0.36 m
print(f"planned {plan.duration:.2f} s; multibody ZMP - desired ZMP <= {plan.max_zmp_error():.1e} m")

result = walkgen.validate(plan)             # MuJoCo, PD + feed-forward, foot contact; in memory
print(f"MuJoCo: {result.verdict}; CoP - planned ZMP {result.metrics['cop_rms_error_m'] * 1e3:.1f} mm RMS")

plan.write(out)                             # plan.csv, plan.json
result.write(out)                           # validation.json, sim.csv
print(f"wrote {out}/")
sys.exit(0 if result.followed_plan else 1)
