"""The verdict of a replay: walked or fell, figures of merit, and the files they are written to.

``validation.json``::

    {"walked": bool, "verdict": str (as printed), "fall": null | {"time_s", "reason", "message"}, "followed_plan": bool,
     "tracking_issue": null | str, "saturation": null | str, "metrics": {...},
     "options": {...}, "plan": {"path", "sha256", "robot", "robot_file", "planar", "samples",
     "sample_period_s", "duration_s"},
     "replans": [...] (only when the loop replans: walkgen.validation.replanning.ReplanRecord),
     "command_changes": [...] (only with commands in the loop: walkgen.validation.commanded.CommandChange),
     "files": {"sim_csv": "sim.csv", "sim_csv_sha256", and when a replan took effect "tracked_csv":
     "tracked.csv", "tracked_csv_sha256", and with the stabilizer "estimate_csv": "estimate.csv",
     "estimate_csv_sha256"}, "versions": {...}}

``sim.csv`` columns (the simulated run at the plan's sample times, through settling; SI units):
``t``, the plan's coordinate columns (3D: base pose and joints, Pinocchio's convention, as in
``plan.csv``), ``cop_x, cop_y, fz_left, fz_right``, then ``tau_<joint>`` for every actuated joint
(:func:`sim_columns`; for the planar robot :data:`SIM_COLUMNS`). ``cop_x``/``cop_y`` are
``nan`` where no foot touches.

``tracked.csv`` (a replanning replay in which a replan took effect): the plan the loop tracked, at
the plan's sample times (:func:`tracked_columns`); the recording draws it as the planned robot.

``estimate.csv`` (a stabilized replay): the state estimator's estimate beside MuJoCo's state at
every controller tick, through settling
(:meth:`walkgen.validation.estimator.EstimateErrors.columns`); ``metrics``' ``estimator_*``
errors summarise its ticks up to the plan's end (or the fall).
"""

from __future__ import annotations

import csv
import io
import math
import platform
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from walkgen.atomic import atomic_files, json_text
from walkgen.errors import OutputError
from walkgen.models.paper_biped import LEG_JOINTS, PLANAR_COORDINATES
from walkgen.outputs import (
    ESTIMATE_CSV,
    PLAN_CSV,
    SIM_CSV,
    TRACKED_CSV,
    VALIDATION_JSON,
    check_output_dir,
    sha256_file,
    sha256_text,
)
from walkgen.planner.plan import csv_text
from walkgen.validation.metrics import SWING_LOAD
from walkgen.validation.perturbations import Perturbation
from walkgen.validation.replay import SimTrace


def sim_columns(coordinate_names: tuple, actuated: tuple) -> tuple:
    """The ``sim.csv`` header of a robot with these plan coordinates and actuated joints."""
    return ("t", *coordinate_names, "cop_x", "cop_y", "fz_left", "fz_right", *(f"tau_{j}" for j in actuated))


#: [m] largest distance of the base's final position from the plan's for "followed the plan".
FINAL_BASE_LIMIT = 0.05
#: [m] largest RMS distance of the measured CoP from the planned ZMP (planar, per axis in 3D).
COP_RMS_LIMIT = {False: 0.02, True: 0.03}

#: [s] longest time any one drive may spend at its effort limit (in all, over the walk) in a run
#: that followed its plan: 10 samples of 5 ms, longer than a touchdown's force transient. Shorter
#: saturation is reported in the verdict ("walked, but saturated: …") but the run still followed
#: the plan. Measured on the paper walk with its hip drives' limit lowered: at 100 N m (the
#: feed-forward's peak is 1.10 times that) the left hip saturates for 0.045 s and the CoP stays
#: 6.5 mm RMS from the ZMP (5.4 mm unlimited); at 90 N m (1.23 times) for 0.07 s, 9.9 mm; at 80 N m
#: for 0.10 s, 15 mm.
SATURATION_LIMIT = 0.05

#: [s] longest time a swing foot may carry more than SWING_LOAD (5 %) of the weight before its
#: planned touchdown in a run that followed its plan. Measured at the default settings: 10 ms on
#: the paper walk (up to 15 % of the weight in one 5 ms sample), 5 ms on Talos's, none on the G1's,
#: 10 ms on Talos's turn and on the paper biped's stairs down.
SCUFF_LIMIT = 0.02


def worst_scuff(metrics: dict) -> dict | None:
    """The planned swing (``metrics["touchdowns"]``) whose foot carried weight longest before its
    planned touchdown, or None."""
    steps = metrics.get("touchdowns") or []
    return max(steps, key=lambda d: (d["loaded_before_s"], d["peak_load_x"]), default=None)


#: ``sim.csv`` columns of the planar paper biped.
SIM_COLUMNS = sim_columns(PLANAR_COORDINATES, LEG_JOINTS)


#: the saturated joints a verdict names (longest first; validation.json lists them all)
SATURATIONS_SHOWN = 5


@dataclass
class ValidationResult:
    """Outcome of :func:`validate.validate_plan_table`: verdict, figures of merit, simulated trace."""

    walked: bool
    fall_time: float | None  #: [s]
    fall_reason: str | None  #: one of :data:`walkgen.validation.replay.FALL_REASONS`
    fall_message: str | None  #: human-readable detail of the fall
    metrics: dict  #: figures of merit, see :func:`walkgen.validation.metrics.compute_metrics`
    sim: SimTrace  #: the simulated run
    options: dict  #: the replay options in force
    plan: dict = field(default_factory=dict)  #: path, robot, robot_file, planar, samples, sample period, duration
    torque_groups: dict = field(default_factory=dict)  #: label -> joints, for the printed peak torques
    #: every replan of the loop (:class:`walkgen.validation.replanning.ReplanRecord`), None: not replanning
    replans: list | None = None
    #: every change of the commands in the loop (:class:`walkgen.validation.commanded.CommandChange`),
    #: None: no commands
    command_changes: list | None = None
    #: the plan the loop tracked, when a replan took effect (:func:`tracked_columns`): name -> (T,)
    tracked: dict | None = None

    @property
    def verdict(self) -> str:
        """"walked", "walked, but saturated: JOINT for S s" (a drive at its effort limit, briefly:
        at most :data:`SATURATION_LIMIT` on every joint), "walked, but off the plan (…)" or
        "fell at t = … (…)"."""
        if self.walked:
            saturated = self.saturation_note
            if not self.followed_plan:
                issue = self.tracking_issue
                also = "" if saturated is None or "saturated:" in issue else f"; saturated: {saturated}"
                return f"walked, but off the plan ({issue}{also})"
            return "walked" if saturated is None else f"walked, but saturated: {saturated}"
        return f"fell at t = {self.fall_time:.3f} s ({self.fall_reason}: {self.fall_message})"

    @property
    def saturation_note(self) -> str | None:
        """Where and how long the drives sat at their effort limits ("r_hip for 0.40 s from
        t = 2.10 s; l_knee for 0.01 s from …", longest first), or None if none did."""
        m = self.metrics
        times = m.get("saturation_s") or {}
        if not times:
            return None
        start = m.get("saturation_start_s") or {}
        order = sorted(times, key=lambda j: -times[j])

        def took(s: float) -> str:  # a few control steps read in ms, not as "0.00 s"
            return f"{s:.2f} s" if s >= 0.01 else f"{s * 1e3:.0f} ms"

        shown = "; ".join(f"{j} for {took(times[j])} from t = {start.get(j, float('nan')):.2f} s"
                          for j in order[:SATURATIONS_SHOWN])
        more = len(order) - SATURATIONS_SHOWN
        return shown + (f"; and {more} more joint{'s' if more > 1 else ''} (validation.json)" if more > 0 else "")

    @property
    def tracking_issue(self) -> str | None:
        """Why a robot that did not fall still did not walk the planned walk, or None.

        Not falling is not enough: with poor control (PD alone, stiff) the robot can stay up
        while its feet tip and slide and it ends far from the plan. The limits are the CI
        stability test's: base within :data:`FINAL_BASE_LIMIT` of its planned
        final position, measured CoP within :data:`COP_RMS_LIMIT` RMS of the planned ZMP
        (per axis for a 3D robot); no swing foot carrying more than
        :data:`~walkgen.validation.metrics.SWING_LOAD` of the weight for longer than
        :data:`SCUFF_LIMIT` before its planned touchdown (a scuff, or a landing that takes weight
        early: the support is not the planned one); and no drive at its effort limit for longer than
        :data:`SATURATION_LIMIT` in all (a drive that long at its limit is not producing the
        torque the plan and the servo ask: the motion is no longer the planned one, even when
        the tracking figures do not show it yet).
        """
        m = self.metrics
        spatial = not self.plan["planar"]
        limit = COP_RMS_LIMIT[spatial]
        cop = max(m["cop_x_rms_error_m"], m["cop_y_rms_error_m"]) if spatial else m["cop_rms_error_m"]
        issues = []
        if not m["final_base_error_m"] <= FINAL_BASE_LIMIT:
            issues.append(f"base ends {m['final_base_error_m'] * 1e3:.0f} mm from plan, "
                          f"limit {FINAL_BASE_LIMIT * 1e3:.0f} mm")
        if not cop <= limit:
            issues.append(f"CoP {cop * 1e3:.0f} mm RMS from the planned ZMP, limit {limit * 1e3:.0f} mm")
        scuff = worst_scuff(m)
        h = self.plan.get("sample_period_s")
        # counted in the plan's samples: the limit in whole samples (at 7.5 ms, 3 of them: 22.5 ms)
        scuff_limit = SCUFF_LIMIT if not h else max(SCUFF_LIMIT, math.ceil(SCUFF_LIMIT / h - 1e-9) * h)
        if scuff is not None and scuff["loaded_before_s"] > scuff_limit + 1e-12:
            issues.append(f"the {scuff['foot']} swing foot carried more than {SWING_LOAD:.0%} of the weight for "
                          f"{scuff['loaded_before_s'] * 1e3:.0f} ms before its planned touchdown at "
                          f"t = {scuff['planned_s']:.2f} s (up to {scuff['peak_load_x']:.0%}), limit "
                          f"{scuff_limit * 1e3:.3g} ms")
        for key in ("plan_beyond_joint_limits", "plan_soles_in_ground"):  # the plan asked what the robot cannot do
            if m.get(key):
                issues.append(m[key])
        kept = [c for c in self.command_changes or () if c.get("outcome") != "replanned"]
        if kept:  # a walk on command that did not take a command up: not the walk the commands asked for
            c = kept[0]
            issues.append(f"{len(kept)} of {len(self.command_changes)} command changes not replanned (the one at "
                          f"t = {c['t_s']:.2f} s, vx {c['command'].get('vx', 0.0):g} m/s, vy "
                          f"{c['command'].get('vy', 0.0):g} m/s, wz {c['command'].get('wz', 0.0):g} rad/s: "
                          f"{c.get('outcome')}, {c.get('message')})")
        longest = m.get("saturation_max_s", 0.0)
        if longest > SATURATION_LIMIT:
            issues.append(f"saturated: {self.saturation_note}; limit {SATURATION_LIMIT:.2f} s")
        return "; ".join(issues) or None

    @property
    def followed_plan(self) -> bool:
        """Walked, and walked the planned walk (:attr:`tracking_issue` is None)."""
        return self.walked and self.tracking_issue is None

    def to_json(self) -> dict:
        fall = None if self.walked else {"time_s": self.fall_time, "reason": self.fall_reason,
                                         "message": self.fall_message}
        return {"walked": self.walked, "verdict": self.verdict, "fall": fall, "followed_plan": self.followed_plan,
                "tracking_issue": self.tracking_issue if self.walked else None,
                "saturation": self.saturation_note,
                "metrics": _finite(self.metrics), "options": self.options,
                "plan": self.plan, **({} if self.replans is None else {"replans": _finite(self.replans)}),
                **({} if self.command_changes is None else {"command_changes": _finite(self.command_changes)}),
                "versions": _versions()}

    def sim_csv_text(self) -> str:
        s = self.sim
        table = np.column_stack([s.t, s.q, s.cop, s.fz_left, s.fz_right, s.torque])
        return columns_csv_text(dict(zip(sim_columns(s.coordinate_names, s.actuated), table.T)))

    def write(self, out_dir: str | Path | None = None) -> Path:
        """Write ``validation.json`` and ``sim.csv`` atomically, as one unit, into ``out_dir``
        (:func:`walkgen.atomic.atomic_files`: both or neither, ``validation.json`` last).

        ``out_dir`` None means the plan's folder (a plan read from a file only).
        ``validation.json`` records the SHA-256 of the plan replayed (``plan.sha256``) and of the
        ``sim.csv`` written with it (``files.sim_csv_sha256``). Raises
        :class:`~walkgen.errors.OutputError` before writing anything if ``out_dir`` holds
        another plan's ``plan.csv`` (see :func:`check_validation_folder`). Returns the path of
        ``validation.json``.
        """
        if out_dir is None:
            if self.plan.get("in_memory") or not self.plan.get("path"):
                raise OutputError("an in-memory plan's validation needs an output folder: result.write(FOLDER)")
            out_dir = Path(self.plan["path"]).parent
        folder = check_validation_folder(out_dir, self.plan.get("sha256"))
        text = self.sim_csv_text()
        out = self.to_json()
        out["files"] = {"sim_csv": SIM_CSV, "sim_csv_sha256": sha256_text(text)}
        files = {SIM_CSV: text}
        for name, (key, body) in self._optional_files().items():
            files[name] = body()
            out["files"].update({key: name, f"{key}_sha256": sha256_text(files[name])})
        names = [*files, VALIDATION_JSON]
        with atomic_files([folder / n for n in names]) as tmps:  # all whole, then renamed: validation.json last
            for tmp, name in zip(tmps, names):
                tmp.write_text(files[name] if name != VALIDATION_JSON else json_text(out))
        for name in OPTIONAL_FILES:  # an earlier run's, not this run's
            if name not in files:
                (folder / name).unlink(missing_ok=True)
        return folder / VALIDATION_JSON

    def written_files(self) -> list[str]:
        """The names of the files :meth:`write` writes beside ``validation.json``: ``sim.csv``, and
        ``tracked.csv`` and ``estimate.csv`` when this replay has them."""
        return [SIM_CSV, *self._optional_files()]

    def _optional_files(self) -> dict:
        """name -> (its key in validation.json's ``files``, a function giving its text) of the files only
        some replays write (:data:`OPTIONAL_FILES`): the plan a replanning loop tracked, at a plan's full
        precision, and a stabilized replay's state estimate."""
        out = {}
        if self.tracked is not None:
            out[TRACKED_CSV] = (OPTIONAL_FILES[TRACKED_CSV],
                                lambda: csv_text(list(self.tracked), np.column_stack(list(self.tracked.values()))))
        if self.sim.estimate is not None:
            out[ESTIMATE_CSV] = (OPTIONAL_FILES[ESTIMATE_CSV], lambda: columns_csv_text(self.sim.estimate))
        return out


#: the files only some replays write beside sim.csv, by their key in validation.json's ``files``
OPTIONAL_FILES = {TRACKED_CSV: "tracked_csv", ESTIMATE_CSV: "estimate_csv"}


def tracked_columns(ref, coordinate_names: tuple, planar: bool) -> dict:
    """The plan a replanning loop tracked (``ref``: its spliced
    :class:`~walkgen.validation.reference.ReplayReference`) as plan columns: ``t``, the coordinates,
    the planned ZMP (``zmp_x``, 3D ``zmp_y``) and as the desired ZMP the same (every plan the loop
    tracked follows its desired ZMP to 1e-10 m), and each sole's contact as the replay reads it
    from the plan (1/0: the sole within ``contact_height`` of the ground).

    The splice is the loop's references, not one motion: each replan starts from the state estimated
    when it was decided and takes effect after its compute budget, so at each splice the
    configuration steps by how far the robot had drifted from the earlier plan (the PD targets step
    there, towards where the robot is), and the ZMP of the file's motion there is no ZMP (two
    motions mixed in its second differences). Between splices it is each replan's motion, exact."""
    out = {"t": ref.t}
    out.update({name: ref.q[:, i] for i, name in enumerate(coordinate_names)})
    for k, axis in enumerate("x" if planar else "xy"):
        out[f"zmp_{axis}"] = ref.zmp[:, k]
        out[f"zmp_ref_{axis}"] = ref.zmp[:, k]
    for k, side in enumerate(("left", "right")):
        out[f"{side}_contact"] = ref.contact[:, k].astype(float)
    return out


def columns_csv_text(columns: dict) -> str:
    """A CSV of named columns, 12 significant digits (``sim.csv``; ``tracked.csv``, a plan, is written at a
    plan's full precision: :func:`~walkgen.planner.plan.csv_text`)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(list(columns))
    for row in np.column_stack(list(columns.values())):
        writer.writerow([f"{x:.12g}" for x in row])
    return buf.getvalue()


def check_validation_folder(out_dir: str | Path, plan_sha256: str | None) -> Path:
    """A writable folder for a validation of the plan with SHA-256 ``plan_sha256``.

    A folder that holds a ``plan.csv`` of another plan is refused
    (:class:`~walkgen.errors.OutputError`): its validation would be read as that plan's.
    """
    folder = check_output_dir(out_dir, "validation folder")
    there = folder / PLAN_CSV
    if plan_sha256 is not None and there.is_file() and sha256_file(there) != plan_sha256:
        raise OutputError(f"{str(folder)!r} holds another plan's {PLAN_CSV}; its validation would be read as "
                          f"that plan's. Write into the plan's own folder or an empty one")
    return folder


def _finite(obj):
    """JSON has no NaN: replace non-finite floats by None."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def _versions() -> dict:
    # lazy: MuJoCo is loaded only by the code that needs it
    import mujoco

    return {"python": platform.python_version(), "mujoco": mujoco.__version__, "numpy": np.__version__}


def print_validation_table(result: ValidationResult, file=None) -> None:
    """The verdict and the figures of merit, one per line."""
    m = result.metrics
    mm = lambda x: "-" if x is None or not np.isfinite(x) else f"{x * 1e3:.1f} mm"  # noqa: E731
    mrad = lambda x: "-" if x is None or not np.isfinite(x) else f"{x * 1e3:.1f} mrad"  # noqa: E731
    peak = m["peak_torque_Nm"]
    spatial = not result.plan["planar"]
    axes = ("x", "y", "z") if spatial else ("x", "z")
    groups = result.torque_groups or {j: (f"l_{j}", f"r_{j}") for j in ("hip", "knee", "ankle")}
    rows = [
        ("verdict", result.verdict),
        ("robot", result.plan.get("robot", "-")),
        ("distance walked / planned", f"{m['distance_walked_m']:.3f} / {m['distance_planned_m']:.3f} m"),
        (f"final base error ({', '.join(axes)})", ", ".join(mm(m[f"final_base_{a}_error_m"]) for a in axes)),
    ]
    for a in axes:
        rows.append((f"base {a} error rms / max",
                     f"{mm(m[f'base_{a}_rms_error_m'])} / {mm(m[f'base_{a}_max_error_m'])}"))
    for a in (("roll", "pitch", "yaw") if spatial else ("pitch",)):
        rows.append((f"base {a} error rms / max",
                     f"{mrad(m[f'base_{a}_rms_error_rad'])} / {mrad(m[f'base_{a}_max_error_rad'])}"))
    rows.append(("joint error rms / max", f"{mrad(m['joint_rms_error_rad'])} / {mrad(m['joint_max_error_rad'])}"))
    if spatial:
        rows.append(("leg joint error rms / max",
                     f"{mrad(m['leg_joint_rms_error_rad'])} / {mrad(m['leg_joint_max_error_rad'])}"))
        rows.append(("CoP - planned ZMP x rms / max", f"{mm(m['cop_x_rms_error_m'])} / {mm(m['cop_x_max_error_m'])}"))
        rows.append(("CoP - planned ZMP y rms / max", f"{mm(m['cop_y_rms_error_m'])} / {mm(m['cop_y_max_error_m'])}"))
    else:
        rows.append(("CoP - planned ZMP rms / max", f"{mm(m['cop_rms_error_m'])} / {mm(m['cop_max_error_m'])}"))
    rows += [
        ("stance-foot slip max", mm(m["stance_slip_max_m"])),
        ("footstep error max", mm(m["footstep_max_error_m"])),
        ("swing foot on the ground", f"{m['swing_foot_ground_contact_s'] * 1e3:.0f} ms"),
        ("touchdowns", _touchdown_line(m)),
        (f"peak torque ({', '.join(groups)})",
         " / ".join(f"{max(peak[j] for j in joints):.1f}" for joints in groups.values()) + " N m"),
    ]
    if "peak_torque_over_effort_limit_max_x" in m:
        over = m["joints_over_effort_limit"]
        peak = m["peak_torque_over_effort_limit_max_x"]
        where = ("over the limit: " + ", ".join(over) if over else
                 "at the limit: the drives saturate (below)" if peak >= 1.0 - 1e-6 else "all within the limits")
        rows.append(("peak torque / effort limit", f"{peak:.2f} ({m['peak_torque_over_effort_limit_joint']}); {where}"))
    if m.get("torque_limited_joints"):
        note = result.saturation_note
        rows.append(("torque saturation", f"{note}" if note else
                     f"none ({m['torque_limited_joints']} actuators limited at their effort limits)"))
    elif "torque_limited_joints" in m:
        rows.append(("torque saturation", "off (unlimited actuators)"))
    over = {j: r for j, r in (m.get("feedforward_over_effort_limit_x") or {}).items() if r > 1.0}
    if over:
        rows.append(("feed-forward over the effort limit",
                     ", ".join(f"{j} {r:.2f}x" for j, r in sorted(over.items(), key=lambda kv: -kv[1]))))
    rows += [
        ("real-time factor", f"{m['real_time_factor_x']:.1f}x ({m['simulated_time_s']:.2f} s simulated in "
                             f"{m['wall_time_s']:.2f} s, step {m['timestep_s'] * 1e3:g} ms)"),
        ("feed-forward", "on" if result.options.get("feedforward") else "off (PD alone)"),
        ("stabilizer", _stabilizer_line(m) if result.options.get("stabilizer") else "off"),
    ]
    if "estimator_tilt_rms_error_rad" in m:  # the stabilizer's state estimate against MuJoCo's state
        rows.append(("state estimator", _estimator_line(m, result.options)))
    if result.options.get("perturbations"):
        given = [Perturbation.from_dict(p) for p in result.options["perturbations"]]
        drawn = any(p.draws() for p in given)  # the seed only when something was drawn from it
        rows.append(("perturbations", "; ".join(p.label() for p in given)
                     + (f" (seed {result.options.get('seed', 0)})" if drawn else "")))
    if result.replans is not None:
        rows.append(("replanning", _replanning_line(result.replans, result.options)))
    if result.command_changes is not None:  # a walk on command (walkgen.validation.commanded)
        done = sum(c["outcome"] == "replanned" for c in result.command_changes)
        rows.append(("command changes", f"{len(result.command_changes)} ({done} replanned)"
                     + ("" if "stepped_end_position_m" not in m else
                        f"; the walk ends {mm(m['stepped_end_position_m'])} from where the stepped commands lead, "
                        f"{mm(m['command_end_position_m'])} from the commands as sent")))
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}", file=file)


def _stabilizer_line(m: dict) -> str:
    if "stabilizer_max_dcm_error_m" not in m:
        return "on"
    return (f"on; largest DCM error {m['stabilizer_max_dcm_error_m'] * 1e3:.1f} mm, base offset "
            f"{m['stabilizer_max_base_offset_m'] * 1e3:.1f} mm, foot angle "
            f"{m['stabilizer_max_foot_angle_rad']:.3f} rad, step adjustment "
            f"{m['stabilizer_max_step_adjustment_m'] * 1e3:.1f} mm")


def _estimator_line(m: dict, options: dict) -> str:
    """The state estimator's errors against MuJoCo's state over the walk (RMS / max, as
    ``docs/sensors.md`` tabulates them), and the sensors it read: their noise scale and seed, or
    perfect sensors."""
    def pair(name: str, unit: str, digits: int) -> str:
        rms, peak = m[f"estimator_{name}_rms_error_{unit}"], m[f"estimator_{name}_max_error_{unit}"]
        return f"{rms * 1e3:.{digits}f} / {peak * 1e3:.{digits}f}"

    scales = [p.get("scale", 1.0) for p in options.get("perturbations") or () if p.get("kind") == "sensor_noise"]
    noise = max(scales, default=0.0)
    sensors = (f"the robot's sensors x{noise:g} (seed {options.get('seed', 0)})" if noise
               else "perfect sensors (at their rates and latencies)")
    return (f"tilt {pair('tilt', 'rad', 2)} mrad, base position {pair('base_position', 'm', 1)} mm, base velocity "
            f"{pair('base_velocity', 'm_s', 0)} mm/s, DCM {pair('dcm', 'm', 1)} mm (RMS / max); contact wrong at "
            f"{m['estimator_contact_mismatch_x']:.1%} of ticks; on {sensors}")


#: how the replanning row of :func:`print_validation_table` names each outcome of a replan
#: (:class:`walkgen.validation.replanning.ReplanRecord`)
REPLAN_OUTCOMES = {"replanned": "took effect", "stale": "stale", "not_adopted": "left to the stabilizer",
                   "not_capturable": "not capturable", "failed": "failed"}


def _replanning_line(replans: list[dict], options: dict) -> str:
    """The replans of a replay in one line: how many and why, what came of them, the largest step
    the capture rule moved, and their compute time against the budget (``validation.json`` lists each)."""
    if not replans:
        return "on; no replan (no touchdown, no DCM outside its band)"
    why = {r: sum(x["reason"] == r for x in replans) for r in ("touchdown", "dcm_band")}
    outcomes = [(name, sum(x["outcome"] == o for x in replans)) for o, name in REPLAN_OUTCOMES.items()]
    moved = [float(np.linalg.norm(x["capture_step_moved_m"])) for x in replans
             if x.get("capture_step_moved_m") is not None and x["outcome"] == "replanned"]
    compute = [x["compute_s"] for x in replans]
    budget = options.get("replan_budget")
    return (f"{len(replans)} ({why['touchdown']} at touchdowns, {why['dcm_band']} for the DCM band): "
            + ", ".join(f"{n} {name}" for name, n in outcomes if n)
            + (f"; a step moved by up to {max(moved) * 1e3:.0f} mm" if moved else "; no step moved")
            + f"; compute {min(compute) * 1e3:.0f}-{max(compute) * 1e3:.0f} ms"
            + ("" if budget is None else f" (a {budget:g} s budget in simulated time)"))


def _touchdown_line(m: dict) -> str:
    if not m.get("touchdowns"):
        return "-"
    early, late = m["touchdown_early_max_s"], m["touchdown_late_max_s"]
    return (f"{len(m['touchdowns'])}; up to {max(early, 0.0) * 1e3:.0f} ms early, {max(late, 0.0) * 1e3:.0f} ms late; "
            f"swing foot over {SWING_LOAD:.0%} of the weight for up to {m['swing_loaded_max_s'] * 1e3:.0f} ms "
            f"(peak {m['swing_load_max_x']:.0%})")
