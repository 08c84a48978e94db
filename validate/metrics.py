"""Figures of merit of a replay: how closely the simulated robot followed its plan.

Every key carries its unit as a suffix (``_m``, ``_rad``, ``_s``, ``_Nm``, ``_N``, ``_x`` for a
ratio). "During the walk" means the plan's samples up to the fall, if any; settling is left out,
except for the final position (the last simulated sample against the plan's last sample).
"""

from __future__ import annotations

import numpy as np

from models.mjcf import LEG_JOINTS
from validate.reference import SIDE_ORDER, ReplayReference
from validate.replay import SimTrace


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _max_abs(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else float("nan")


def _intervals(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges where ``mask`` is True."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]))


def compute_metrics(ref: ReplayReference, sim: SimTrace) -> dict:
    """All figures of merit (SI units) of the replay ``sim`` of ``ref``."""
    h = ref.dt
    n_walk = sim.walk_samples
    if sim.fall is not None:
        n_walk = min(n_walk, int(np.searchsorted(sim.t, sim.fall.time, side="right")))
    n_walk = max(n_walk, 1)
    e = sim.q[:n_walk] - ref.q[:n_walk]
    out: dict = {}

    # Distance and final position.
    out["distance_planned_m"] = float(ref.q[-1, 0] - ref.q[0, 0])
    out["distance_walked_m"] = float(sim.q[-1, 0] - sim.q[0, 0])
    out["final_base_x_error_m"] = float(sim.q[-1, 0] - ref.q[-1, 0])
    out["final_base_z_error_m"] = float(sim.q[-1, 1] - ref.q[-1, 1])
    out["final_base_error_m"] = float(np.hypot(out["final_base_x_error_m"], out["final_base_z_error_m"]))

    # Tracking.
    for i, name, unit in ((0, "base_x", "m"), (1, "base_z", "m"), (2, "base_pitch", "rad")):
        out[f"{name}_rms_error_{unit}"] = _rms(e[:, i])
        out[f"{name}_max_error_{unit}"] = _max_abs(e[:, i])
    out["joint_rms_error_rad"] = _rms(e[:, 3:])
    out["joint_max_error_rad"] = _max_abs(e[:, 3:])

    # Centre of pressure against the planned ZMP, where the simulation has foot contact.
    cop = sim.cop[:n_walk, 0]
    ok = np.isfinite(cop)
    ce = cop[ok] - ref.zmp[:n_walk][ok]
    out["cop_rms_error_m"] = _rms(ce)
    out["cop_max_error_m"] = _max_abs(ce)
    out["cop_samples"] = int(ok.sum())

    # Feet: slip while the plan has them down; contact while the plan has them in the air.
    slip = []
    step_error = []
    swing_contact = 0
    for s in range(len(SIDE_ORDER)):
        planned = ref.contact[:n_walk, s]
        touching = sim.foot_contact[:n_walk, s]
        swing_contact += int(np.sum(~planned & touching))
        for a, b in _intervals(planned & touching):
            x = sim.sole[a:b, s, 0]
            slip.append(float(np.max(x) - np.min(x)))
        for a, b in _intervals(planned):
            step_error.append(abs(float(sim.sole[b - 1, s, 0] - ref.sole[b - 1, s, 0])))
    out["stance_slip_max_m"] = max(slip) if slip else 0.0
    out["footstep_max_error_m"] = max(step_error) if step_error else 0.0
    out["swing_foot_ground_contact_s"] = swing_contact * h

    # Effort and cost.
    out["peak_torque_Nm"] = {name: float(v) for name, v in zip(LEG_JOINTS, sim.peak_torque)}
    out["peak_torque_max_Nm"] = float(np.max(sim.peak_torque))
    fz = sim.fz_left[:n_walk] + sim.fz_right[:n_walk]
    out["peak_vertical_force_N"] = float(np.max(fz)) if fz.size else float("nan")
    out["feedforward_pitch_residual_max_Nm"] = _max_abs(ref.base_residual[:, 2])
    out["simulated_time_s"] = sim.simulated_time
    out["wall_time_s"] = sim.wall_time
    out["real_time_factor_x"] = sim.simulated_time / sim.wall_time if sim.wall_time > 0 else float("inf")
    out["timestep_s"] = sim.timestep
    out["initial_penetration_m"] = -sim.base_offset
    return out
