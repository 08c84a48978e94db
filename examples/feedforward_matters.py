#!/usr/bin/env python3
"""The same plan replayed twice: PD tracking with the planned motion's feed-forward torques,
and PD alone at the same gains. With the feed-forward the robot walks its plan; without it,
the trunk pitches over.

    python examples/feedforward_matters.py
"""

import walkgen

plan = walkgen.plan()  # the paper's walk
results = {}
for feedforward in (True, False):
    result = walkgen.validate(plan, feedforward=feedforward)
    label = "PD + feed-forward" if feedforward else "PD alone        "
    print(f"{label}: {result.verdict}")
    results[feedforward] = result
raise SystemExit(0 if results[True].followed_plan and not results[False].walked else 1)
