#!/usr/bin/env python3
"""A walk of your own, given as walk keys (the same keys as a walk TOML file), with the
paper's figures drawn from the files.

    python examples/custom_walk.py [OUT_DIR]       (default: out_custom_walk)
"""

import sys

import walkgen
from walkgen.viz import write_figures

out = sys.argv[1] if len(sys.argv) > 1 else "out_custom_walk"
walk = {"steps": 6, "step_length": 0.25, "single_support": 0.8, "double_support": 0.3, "foot_lift": 0.04}

plan = walkgen.plan(walk)
files = plan.write(out)
table = walkgen.read_plan(files.csv)        # the plan as anyone reads it back, with its plan.json
for name, path in write_figures(table, out).items():
    print(f"{name}: {path}")
print(f"{plan.meta['solver']['newton_iterations']} Newton iterations, "
      f"ZMP error <= {plan.max_zmp_error():.1e} m")
