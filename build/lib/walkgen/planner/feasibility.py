"""Checks a walk before solving: can the legs reach every footstep at the prescribed height?

At each node both ankles' targets are known (the feet are prescribed) and so is the hip's
height; only the base x (and y) is free. A leg reaches its ankle while the horizontal distance
from hip to ankle is at most sqrt(R^2 - dz^2 - dy^2); both legs are satisfiable by one base x
when the two allowed intervals overlap. The shortfall is reported against the step that put the
feet there.
"""

from __future__ import annotations

import numpy as np

from walkgen.planner.dae import DaeSystem
from walkgen.errors import UnreachableStepError

#: Fraction of the straight-leg reach usable: a straight knee is a kinematic singularity.
REACH_MARGIN = 0.99


def check_reach(dae: DaeSystem, t: np.ndarray) -> None:
    """Raise :class:`UnreachableStepError` naming the first step the legs cannot reach."""
    reach = REACH_MARGIN * dae.robot.leg_reach
    hips, ankles = dae.hip_ankle_targets(t)
    lo = np.full(t.size, -np.inf)
    hi = np.full(t.size, np.inf)
    deficit = np.zeros(t.size)
    for side in hips:
        d = ankles[side] - hips[side]  # hip relative to the base, at base x = 0
        dx, rest2 = d[:, 0], d[:, 1] ** 2 + d[:, 2] ** 2
        half = np.sqrt(np.maximum(reach**2 - rest2, 0.0))
        deficit = np.maximum(deficit, np.sqrt(np.maximum(rest2, 0.0)) - reach)
        lo, hi = np.maximum(lo, dx - half), np.minimum(hi, dx + half)
    excess = np.maximum(lo - hi, 0.0) + np.maximum(deficit, 0.0)  # how much too long [m]
    bad = np.flatnonzero(excess > 1e-9)
    if bad.size == 0:
        return
    g = dae.gait
    steps = np.array([_responsible_step(g, float(tt)) for tt in t[bad]])
    step = int(steps[0])  # the first step in trouble; report its worst moment
    same = bad[steps == step]
    k = int(same[np.argmax(excess[same])])
    worst = float(excess[k])
    phase = g.support_phase_at(float(t[k]))
    if step == 0:
        raise UnreachableStepError(
            f"the base height {g.walk.base_height:.3f} m is out of the legs' reach by {worst:.3f} m "
            f"at t = {t[k]:.2f} s (legs reach {dae.robot.leg_reach:.3f} m, {REACH_MARGIN:.0%} usable)",
            step=0, excess=worst)
    side, target = [(s, xy) for s, xy in g.footprints[2:]][step - 1]
    raise UnreachableStepError(
        f"step {step} ({side} foot to x = {target[0]:.3f} m) is out of reach by {worst:.3f} m "
        f"(it must be at least that much shorter): at t = {t[k]:.2f} s ({phase.kind} support) no base "
        f"position lets both legs reach their feet "
        f"at base height {g.walk.base_height:.3f} m (legs reach {dae.robot.leg_reach:.3f} m, "
        f"{REACH_MARGIN:.0%} usable); shorten the step or lower the base",
        step=step, excess=worst)


def _responsible_step(gait, t: float) -> int:
    """The step that swings at t, or else the last step that landed before t (0: none yet)."""
    step = 0
    for ph in gait.phases:
        if ph.kind == "single" and ph.t0 - 1e-9 <= t:
            step = ph.step
    return step
