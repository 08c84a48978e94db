"""Replanning in the MuJoCo replay loop (walkgen.validation.replanning): a nominal walk replans at
each touchdown and keeps its CoP, a push that fells the stabilized G1 is recovered by stepping,
the options that cannot act are refused through every door, and each replan is recorded."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from walkgen.cli import main
from walkgen.errors import ConfigError, PlanFileError
from walkgen.validation import ReplayOptions, validate_plan_table
from walkgen.validation.perturbations import Perturbation
from walkgen.validation.replanning import DEFAULT_REPLAN_BUDGET, ReplanningControl, ReplanRecord

RECORD_KEYS = set(ReplanRecord.__dataclass_fields__)


@pytest.fixture(scope="module")
def paper_runs(default_plan):
    """The paper walk stabilized, without and with replanning (table, result, result)."""
    from walkgen.planner.plan import read_plan_csv

    table = read_plan_csv(default_plan[1])
    alone = validate_plan_table(table, ReplayOptions(stabilizer=True))
    replanned = validate_plan_table(table, ReplayOptions(stabilizer=True, replan=True))
    return table, alone, replanned


def test_a_nominal_walk_replans_at_each_touchdown_and_keeps_its_cop(paper_runs):
    """One replan per planned touchdown, each taking effect one budget later; the same verdict, and
    the CoP's RMS distance to the planned ZMP within 1 mm of the stabilizer's alone."""
    table, alone, replanned = paper_runs
    assert alone.walked and replanned.walked and alone.verdict == replanned.verdict
    touchdowns = [fs["touch_down_s"] for fs in table.meta["footsteps"] if fs["step"] >= 1]
    records = replanned.replans
    assert [r["reason"] for r in records] == ["touchdown"] * len(touchdowns)
    assert all(r["outcome"] == "replanned" for r in records)
    h = table.dt
    for r, t in zip(records, touchdowns):
        assert r["t_s"] == pytest.approx(t, abs=1e-9)
        assert r["effect_t_s"] == pytest.approx(r["t_s"] + DEFAULT_REPLAN_BUDGET, abs=h)
        assert max(abs(x) for x in r["dcm_offset_m"]) < 0.005  # unpushed: the state is near the plan
    cop = alone.metrics["cop_rms_error_m"], replanned.metrics["cop_rms_error_m"]
    assert abs(cop[1] - cop[0]) < 1e-3, cop
    assert alone.replans is None and "replans" not in alone.to_json()


def test_each_replan_is_recorded_in_validation_json(paper_runs, tmp_path):
    """validation.json lists every replan with its time, reason, outcome, budget and measured compute
    time, effect time, DCM offset and the footsteps before and after."""
    table, _, replanned = paper_runs
    path = replanned.write(tmp_path)
    out = json.loads(path.read_text())
    assert out["options"]["replan"] is True and out["options"]["replan_budget"] == DEFAULT_REPLAN_BUDGET
    assert out["options"]["replan_state"] == "estimator"
    first = out["replans"][0]
    assert RECORD_KEYS <= set(first)
    assert first["budget_s"] == DEFAULT_REPLAN_BUDGET and first["compute_s"] > 0
    assert first["state_source"] == "estimator"  # the state from the sensors only, by default
    landing = [fs for fs in table.meta["footsteps"] if fs["step"] >= 1 and fs["touch_down_s"] > first["t_s"]]
    assert [fs["step"] for fs in first["footsteps_before"]] == [fs["step"] for fs in landing]
    # unpushed, the replanned footsteps are the plan's (to the planner's round-off)
    for before, after in zip(first["footsteps_before"], first["footsteps_after"]):
        assert before["foot"] == after["foot"] and abs(before["x"] - after["x"]) < 1e-9
    assert len(first["footsteps_after"]) == len(first["footsteps_before"])


def _falls_alone_walks_replanned(plan_fixture, **push):
    """The replay of ``plan_fixture``'s plan pushed by ``push``: it falls with the stabilizer alone
    (asserted); returned with the stabilizer and replanning, having walked (asserted)."""
    from walkgen.planner.plan import read_plan_csv

    table = read_plan_csv(plan_fixture[1])
    pushes = [Perturbation.make("push", **push)]
    alone = validate_plan_table(table, ReplayOptions(stabilizer=True), perturbations=pushes)
    assert not alone.walked
    replanned = validate_plan_table(table, ReplayOptions(stabilizer=True, replan=True), perturbations=pushes)
    assert replanned.walked, replanned.verdict
    return replanned


def test_a_push_that_fells_the_stabilized_g1_is_recovered_by_replanning(g1_plan):
    """Measured (docs/replanning.md, in the loop): the G1 pushed outward (left, on its left foot) by
    4 N s in mid single support of footstep 2 falls with the stabilizer alone; replanning moves
    the swinging right foot out (the capture rule) and it walks on."""
    replanned = _falls_alone_walks_replanned(g1_plan, impulse=4.0, direction="left", phase="mid_single_support",
                                             step=2)
    band = [r for r in replanned.replans if r["reason"] == "dcm_band" and r["outcome"] == "replanned"]
    assert band and band[0]["capture_step_moved_m"][1] > 0.03  # the swing lands further out (left)
    moved = band[0]["footsteps_after"][0]
    assert moved["foot"] == "right" and moved["y"] > band[0]["footsteps_before"][0]["y"] + 0.03
    # against the plan it tracked (the splice) its footsteps land where the replans put them
    tracked = replanned.metrics["against_tracked_plan"]
    assert tracked["replans_in_effect"] >= 2
    assert tracked["footstep_max_error_m"] < 0.5 * replanned.metrics["footstep_max_error_m"]


@pytest.mark.long  # two G1 replays of 6 s with the planner in the loop (about 40 s)
def test_a_push_in_mid_double_support_that_fells_the_stabilized_g1_is_recovered_by_replanning(g1_plan):
    """Measured (docs/replanning.md, in the loop): the G1 pushed 13 N s forward in mid double support
    (before footstep 2 lifts off) falls with the stabilizer alone. With replanning it stays up: the
    capture rule's replans include one whose warm start sent Newton's full step 20 m away (a warm
    solve that fails is made again from the pendulum); without that second solve the state was
    refused there and the robot fell at 5.3 s."""
    replanned = _falls_alone_walks_replanned(g1_plan, impulse=13.0, direction="forward",
                                             phase="mid_double_support", step=1)
    assert any(r["outcome"] == "replanned" and r["reason"] == "dcm_band" for r in replanned.replans)


def test_options_that_cannot_act_are_refused(default_plan, tmp_path, capsys):
    """Replanning without the stabilizer, a budget or state source without replanning, an unknown
    state source: refused by the options, the API, the command line (exit 2, one line) and sweep
    files, before any replay."""
    import walkgen

    with pytest.raises(ConfigError, match="needs the stabilizer"):
        ReplayOptions(replan=True)
    with pytest.raises(ConfigError, match="'replan_budget' = 0.2 acts only when the loop replans"):
        ReplayOptions(stabilizer=True, replan_budget=0.2)
    with pytest.raises(ConfigError, match="replan_state"):
        ReplayOptions(stabilizer=True, replan=True, replan_state="oracle")
    with pytest.raises(ConfigError, match="replan_budget"):
        ReplayOptions(stabilizer=True, replan=True, replan_budget=-0.1)
    with pytest.raises(ConfigError, match="needs the stabilizer"):
        walkgen.validate(default_plan[0], replan=True)
    assert main(["validate", str(default_plan[1]), "--replan", "-o", str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err
    assert "--replan needs --stabilizer" in err and len(err.strip().splitlines()) == 1  # (the flags named)
    assert not (tmp_path / "v").exists()
    assert main(["validate", str(default_plan[1]), "--replan-state", "simulation", "-o", str(tmp_path / "v")]) == 2
    assert "--replan-state acts only when the replay replans: give --replan too" in capsys.readouterr().err
    assert not (tmp_path / "v").exists()
    from walkgen.validation.sweep import load_sweep

    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'plans = ["{default_plan[1]}"]\nreplan = true\n')
    with pytest.raises(ConfigError, match="needs the stabilizer"):
        load_sweep(sweep)
    sweep.write_text(f'plans = ["{default_plan[1]}"]\nstabilizer = true\nreplan = "yes"\n')
    with pytest.raises(ConfigError, match="replan must be true, false"):
        load_sweep(sweep)


def test_a_plan_without_the_walk_it_follows_is_refused_for_replanning(default_plan, tmp_path, capsys):
    """A plan.csv made elsewhere, without its plan.json: it replays (with --robot), but replanning
    needs its footsteps and timing, so --replan is refused (exit 2, one line, no output folder)
    through the command line, the API, a ReplanningControl made directly and a sweep file, before
    any model is built or trial run; with its plan.json it replans (the rest of this file)."""
    import shutil

    import walkgen
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation.sweep import load_sweep

    bare = tmp_path / "bare" / "plan.csv"
    bare.parent.mkdir()
    shutil.copy(default_plan[1], bare)
    out = tmp_path / "v"
    assert main(["validate", str(bare), "--robot", "paper_biped", "--stabilizer", "--replan", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "has no plan.json beside it: replanning needs the walk it follows" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
    with pytest.raises(PlanFileError, match="no plan.json beside it"):
        walkgen.validate(str(bare), robot="paper_biped", stabilizer=True, replan=True)
    with pytest.raises(PlanFileError, match="no plan.json beside it"):
        ReplanningControl(read_plan_csv(bare), None)
    # a plan.json that names its robot but records no walk (another tool's, or an older version's)
    other = tmp_path / "other" / "plan.csv"
    other.parent.mkdir()
    shutil.copy(default_plan[1], other)
    meta = json.loads(default_plan[1].with_name("plan.json").read_text())
    del meta["walk"]
    other.with_name("plan.json").write_text(json.dumps(meta))
    assert main(["validate", str(other), "--stabilizer", "--replan", "-o", str(out)]) == 2
    assert "its plan.json records no walk" in capsys.readouterr().err and not out.exists()
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'plans = ["{other}"]\nstabilizer = true\nreplan = [false, true]\n')
    with pytest.raises(ConfigError, match="cannot be replanned .* records no walk"):
        load_sweep(sweep)
    sweep.write_text(f'plans = ["{other}"]\nstabilizer = true\n')
    assert load_sweep(sweep).trials  # without replanning it is a plan like any other


def test_a_sweep_runs_the_stabilized_trials_with_and_without_replanning(default_plan, tmp_path):
    """replan = [false, true]: open loop, stabilized and stabilized + replanning; the trials that do not
    replan keep their ids (a sweep's earlier results stay valid)."""
    from walkgen.validation.sweep import REPLANNED, STABILIZED, load_sweep

    head = f'plans = ["{default_plan[1]}"]\nstabilizer = [false, true]\n'
    push = '[[push]]\nimpulse = 4\ndirection = "forward"\n'
    (tmp_path / "a.toml").write_text(head + push)
    (tmp_path / "b.toml").write_text(head + "replan = [false, true]\n" + push)
    before, after = load_sweep(tmp_path / "a.toml"), load_sweep(tmp_path / "b.toml")
    labels = [t.label for t in after.trials]
    plan = next(iter(after.plans))
    assert labels == [plan] * 2 + [plan + STABILIZED] * 2 + [plan + STABILIZED + REPLANNED] * 2
    assert [t.id for t in after.trials[:4]] == [t.id for t in before.trials]
    assert len({t.id for t in after.trials}) == 6 and all(t.replan for t in after.trials[4:])


def test_a_swing_moved_by_a_replan_is_replanned_again_in_the_same_swing(g1_plan):
    """A replan that moves the swing under way, replanned again from its own state before touchdown,
    is its own solution (no Newton step): the bent swing keeps its path (it was straightened, and the
    state refused as off the walk's prescribed motions)."""
    from walkgen.planner.replan import pushed_state, replan_walk

    plan = g1_plan[0]
    first = replan_walk(plan, 2.95, pushed_state(plan, 2.95, [0.0, 0.15]), horizon=3)
    assert first.meta["replan"]["capture_step_moved_m"][1] > 0.05
    again = replan_walk(first, 3.1, horizon=3)
    assert again.meta["solver"]["newton_iterations"] == 0
    assert again.meta["replan"]["retargets"] == first.meta["replan"]["retargets"]
    k = int(round((3.1 - first.t[0]) / (first.t[1] - first.t[0])))
    assert np.max(np.abs(again.q - first.q[k:k + len(again.q)])) < 1e-9


def test_the_recording_draws_each_replans_footsteps(paper_runs, default_plan, tmp_path):
    """The Rerun recording of a replanned validation draws the replanned footsteps from the time each
    replan took effect, on the plan's time line."""
    from test_viz import _read_rrd

    from walkgen.viz.recording import record_plan

    _, _, replanned = paper_runs
    replanned.write(tmp_path / "v")
    _, times = _read_rrd(record_plan(default_plan[1], tmp_path / "v", tmp_path / "walk.rrd"))
    effect = [r["effect_t_s"] for r in replanned.replans if r["outcome"] == "replanned"]
    assert np.array_equal(times["/world/replans/footsteps"], np.round(np.array(effect) * 1e9).astype(np.int64))
    # and each one's horizon: its desired ZMP course from its junction to its plan's end
    assert np.array_equal(times["/world/replans/horizon"], times["/world/replans/footsteps"])
    for r in replanned.replans:
        course = np.array(r["horizon_zmp"])
        assert course[0, 0] == pytest.approx(r["t_s"], abs=1e-9) and course.shape[1] == 4
        assert np.all(np.diff(course[:, 0]) > 0) and np.max(np.diff(course[:, 0])) <= 0.05 + 1e-9


def test_a_band_replan_without_a_step_is_not_adopted_when_the_rule_says_so(default_plan, monkeypatch):
    """With ``STEPLESS_BAND_REPLANS = "none"``, the paper walk pushed 20 N s forward in mid single
    support: its first band replan captures with the desired ZMP alone (no step moved or retimed);
    it is recorded as not adopted, takes no effect, and the loop tracks only the plans it adopted.
    (With the default, "sagittal", that replan, along the planar robot's heading, is adopted and
    the walk stays up; the rule's trade-off on every robot is in docs/benchmarks.md.)"""
    import walkgen.validation.replanning as replanning
    from walkgen.planner.plan import read_plan_csv

    monkeypatch.setattr(replanning, "STEPLESS_BAND_REPLANS", "none")
    pushes = [Perturbation.make("push", impulse=20.0, direction="forward", phase="mid_single_support", step=2)]
    result = validate_plan_table(read_plan_csv(default_plan[1]), ReplayOptions(stabilizer=True, replan=True),
                                 perturbations=pushes)
    band = [r for r in result.replans if r["reason"] == "dcm_band"]
    assert band and band[0]["outcome"] == "not_adopted", band[:1]
    first = band[0]
    assert first["effect_t_s"] is None and first["capture_step_moved_m"] is None and first["capture_timing"] is None
    assert "STEPLESS_BAND_REPLANS = 'none'" in first["message"]
    adopted = [r for r in result.replans if r["outcome"] == "replanned"]
    assert all(r["outcome"] != "not_adopted" or r["reason"] == "dcm_band" for r in result.replans)
    assert result.metrics["against_tracked_plan"]["replans_in_effect"] == len(adopted)


def test_a_bad_stepless_setting_is_refused_before_the_replay(default_plan, monkeypatch):
    import walkgen.validation.replanning as replanning
    from walkgen.planner.plan import read_plan_csv

    monkeypatch.setattr(replanning, "STEPLESS_BAND_REPLANS", "lateral")
    steps = []
    monkeypatch.setattr(replanning.ReplanningControl, "command", lambda self, *a: steps.append(a))
    with pytest.raises(ConfigError, match="STEPLESS_BAND_REPLANS must be one of"):
        validate_plan_table(read_plan_csv(default_plan[1]), ReplayOptions(stabilizer=True, replan=True))
    assert not steps  # no simulation step was taken


@pytest.mark.parametrize("name, value, match", [
    ("STALE_BAND_REPLANS", "yes", "STALE_BAND_REPLANS must be True or False"),
    ("BAND_SETTLE_TIME_CONSTANTS", -1.0, "BAND_SETTLE_TIME_CONSTANTS must be a finite number >= 0"),
    ("BAND_SETTLE_TIME_CONSTANTS", float("nan"), "BAND_SETTLE_TIME_CONSTANTS must be a finite number >= 0"),
    ("BAND_SETTLE_TIME_CONSTANTS", "1/omega", "BAND_SETTLE_TIME_CONSTANTS must be a finite number >= 0"),
    ("BAND_SETTLE_DIRECTIONS", "lateral", "BAND_SETTLE_DIRECTIONS must be one of"),
    ("LOOP_JOINT_LIMIT_MARGIN", -0.01, "LOOP_JOINT_LIMIT_MARGIN must be a number in"),
    ("LOOP_JOINT_LIMIT_MARGIN", float("nan"), "LOOP_JOINT_LIMIT_MARGIN must be a number in"),
])
def test_bad_band_replan_timing_settings_are_refused_before_the_replay(default_plan, monkeypatch, name, value, match):
    import walkgen.validation.replanning as replanning
    from walkgen.planner.plan import read_plan_csv

    monkeypatch.setattr(replanning, name, value)
    steps = []
    monkeypatch.setattr(replanning.ReplanningControl, "command", lambda self, *a: steps.append(a))
    with pytest.raises(ConfigError, match=match):
        validate_plan_table(read_plan_csv(default_plan[1]), ReplayOptions(stabilizer=True, replan=True))
    assert not steps  # no simulation step was taken


def test_steps_differently_reads_the_capture_rules_record():
    from walkgen.validation.replanning import steps_differently

    assert not steps_differently({"capture_step_moved_m": None, "capture_timing": None})
    assert steps_differently({"capture_step_moved_m": [0.0, 0.05], "capture_timing": None})
    assert steps_differently({"capture_step_moved_m": None, "capture_timing": {"single_support_s": [0.6, 0.55]}})


def test_stepless_band_replans_are_adopted_by_the_direction_of_the_offset(monkeypatch):
    """"sagittal": adopted when the DCM offset lies more along the walk's heading (the next
    footstep's yaw, the last one's once all have landed) than across it; a planar robot's always;
    "all" and "none" whatever the offset; any other choice is refused."""
    import walkgen.validation.replanning as replanning
    from walkgen.validation.replanning import adopts_stepless, walk_heading

    assert replanning.STEPLESS_BAND_REPLANS == "sagittal"
    assert adopts_stepless(np.array([0.03, 0.01]), 0.0)  # mostly forward
    assert not adopts_stepless(np.array([0.01, -0.03]), 0.0)  # mostly sideways
    assert adopts_stepless(np.array([0.01, -0.03]), np.pi / 2)  # walking along +y: along the heading
    assert not adopts_stepless(np.array([0.03, 0.01]), np.pi / 2)
    assert adopts_stepless(np.array([0.05]), 0.0)  # planar: along the heading
    monkeypatch.setattr(replanning, "STEPLESS_BAND_REPLANS", "all")
    assert adopts_stepless(np.array([0.01, -0.03]), 0.0)
    monkeypatch.setattr(replanning, "STEPLESS_BAND_REPLANS", "none")
    assert not adopts_stepless(np.array([0.03, 0.0]), 0.0)
    monkeypatch.setattr(replanning, "STEPLESS_BAND_REPLANS", "lateral")
    with pytest.raises(ConfigError, match="STEPLESS_BAND_REPLANS"):
        adopts_stepless(np.array([0.03, 0.0]), 0.0)
    meta = {"footsteps": [{"step": 0, "yaw": 9.0}, {"step": 1, "yaw": 0.1, "touch_down_s": 1.0},
                          {"step": 2, "yaw": 0.4, "touch_down_s": 2.0}]}
    assert walk_heading(meta, 0.5) == 0.1 and walk_heading(meta, 1.5) == 0.4
    assert walk_heading(meta, 3.0) == 0.4  # every footstep landed: the last one's
    assert walk_heading({}, 1.0) == 0.0


@pytest.mark.long  # two Talos replays of 6 s pushed, with the planner in the loop (about 40 s)
def test_talos_pushed_towards_its_swing_foot_walks_when_the_lateral_stepless_replans_are_left_out(talos_plan,
                                                                                                  monkeypatch):
    """Measured (docs/benchmarks.md, "Band replans without a step"): Talos pushed 39 N s left (towards
    its swing foot) in mid single support of footstep 3 walks with the default rule, its first band
    replan (the push still on, no step moved) left to the stabilizer; adopting it ("all") it falls
    (and with the stabilizer alone too)."""
    import walkgen.validation.replanning as replanning
    from walkgen.planner.plan import read_plan_csv

    table = read_plan_csv(talos_plan[1])
    pushes = [Perturbation.make("push", impulse=39.0, direction="left", phase="mid_single_support", step=3)]
    options = ReplayOptions(stabilizer=True, replan=True)
    left_out = validate_plan_table(table, options, perturbations=pushes)
    assert left_out.walked, left_out.verdict
    assert any(r["outcome"] == "not_adopted" for r in left_out.replans)
    monkeypatch.setattr(replanning, "STEPLESS_BAND_REPLANS", "all")
    adopted = validate_plan_table(table, options, perturbations=pushes)
    assert not adopted.walked
    assert not any(r["outcome"] == "not_adopted" for r in adopted.replans)


def test_a_band_replan_is_stale_when_the_robot_is_nearer_the_last_plan(monkeypatch):
    """The rule on the two DCM offsets measured when the plan is due: the last plan is kept when the
    robot is nearer it than the new plan (a tie takes the new one); off, every band replan is taken."""
    import walkgen.validation.replanning as replanning
    from walkgen.validation.replanning import keeps_last_plan

    assert replanning.STALE_BAND_REPLANS is True
    assert keeps_last_plan(np.array([0.005, 0.0]), np.array([0.0, 0.012]))
    assert not keeps_last_plan(np.array([0.012, 0.0]), np.array([0.0, -0.005]))
    assert not keeps_last_plan(np.array([0.01]), np.array([-0.01]))  # a tie: the new plan
    assert keeps_last_plan(np.array([-0.004]), np.array([0.02]))  # planar
    monkeypatch.setattr(replanning, "STALE_BAND_REPLANS", False)
    assert not keeps_last_plan(np.array([0.005, 0.0]), np.array([0.0, 0.012]))


@pytest.fixture(scope="module")
def paper_pushed_forward(default_plan):
    """The paper walk stabilized and replanned, pushed 22 N s forward in mid single support of step 2."""
    from walkgen.planner.plan import read_plan_csv

    pushes = [Perturbation.make("push", impulse=22.0, direction="forward", phase="mid_single_support", step=2)]
    return validate_plan_table(read_plan_csv(default_plan[1]), ReplayOptions(stabilizer=True, replan=True),
                               perturbations=pushes)


def test_a_stale_band_replan_takes_no_effect(paper_pushed_forward):
    """The paper walk pushed 22 N s forward in mid single support: one of its band replans is due
    when the stabilizer has brought the robot back nearer the last plan's DCM; it is recorded
    ``stale`` with both distances, takes no effect, and the loop tracks only the plans it adopted."""
    result = paper_pushed_forward
    stale = [r for r in result.replans if r["outcome"] == "stale"]
    assert stale, [(r["t_s"], r["outcome"]) for r in result.replans]
    assert all(r["reason"] == "dcm_band" and r["effect_t_s"] is None for r in stale)
    distances = [float(x) for x in re.findall(r"DCM was ([0-9.]+) mm from the last plan's and ([0-9.]+) mm",
                                               stale[0]["message"])[0]]
    assert distances[0] < distances[1], stale[0]["message"]
    adopted = [r for r in result.replans if r["outcome"] == "replanned"]
    assert result.metrics["against_tracked_plan"]["replans_in_effect"] == len(adopted)


@pytest.mark.long  # three G1 replays of 8 s with sensor noise and the planner in the loop (about 40 s)
def test_the_g1_pushed_outward_at_its_sensor_noise_walks_with_either_timing_rule(g1_plan, monkeypatch):
    """Measured (docs/benchmarks.md, "Stale band replans"): the G1 pushed 3 N s outward in mid single
    support at its own sensor noise (seed 0) walks with replanning; with the settling off it still
    walks, its second band replan dropped as stale (the settling does not follow a band replan made
    across the heading anyway: BAND_SETTLE_DIRECTIONS); with both rules off its replans 0.1 s apart
    move the swing foot back and forth against an offset the stabilizer has meanwhile corrected, and
    it falls (with the stabilizer alone it walks)."""
    import walkgen.validation.replanning as replanning
    from walkgen.planner.plan import read_plan_csv

    table = read_plan_csv(g1_plan[1])
    pushes = [Perturbation.make("push", impulse=3.0, direction="left", phase="mid_single_support", step=2),
              Perturbation.make("sensor_noise", scale=1.0)]
    options = ReplayOptions(stabilizer=True, replan=True)
    both = validate_plan_table(table, options, perturbations=pushes, seed=0)
    assert both.walked, both.verdict
    monkeypatch.setattr(replanning, "BAND_SETTLE_TIME_CONSTANTS", 0.0)
    stale_only = validate_plan_table(table, options, perturbations=pushes, seed=0)
    assert stale_only.walked, stale_only.verdict
    assert any(r["outcome"] == "stale" for r in stale_only.replans)
    monkeypatch.setattr(replanning, "STALE_BAND_REPLANS", False)
    neither = validate_plan_table(table, options, perturbations=pushes, seed=0)
    assert not neither.walked
    assert not any(r["outcome"] == "stale" for r in neither.replans)


def test_the_settling_follows_the_band_replans_made_along_the_heading(monkeypatch):
    """settles_after: along the heading (forward, backward, a planar robot's offset) the settling
    follows a band replan; across it (the narrow sole, a step that cannot wait) it does not, unless
    BAND_SETTLE_DIRECTIONS = "all"."""
    import walkgen.validation.replanning as replanning

    assert replanning.settles_after([0.03, 0.01], 0.0) and replanning.settles_after([-0.03, 0.0], 0.0)
    assert not replanning.settles_after([0.01, 0.03], 0.0) and not replanning.settles_after([0.0, -0.03], 0.0)
    assert replanning.settles_after([0.01, 0.03], math.pi / 2)  # heading +y: that offset is along it
    assert replanning.settles_after([0.03], 0.0)  # planar
    monkeypatch.setattr(replanning, "BAND_SETTLE_DIRECTIONS", "all")
    assert replanning.settles_after([0.0, -0.03], 0.0)


@pytest.mark.long  # three G1 replays of 8 s with the planner in the loop (about 50 s)
def test_the_g1_pushed_10_ns_outward_walks_by_a_crossing_step_taken_at_once(g1_plan, monkeypatch):
    """Measured (docs/benchmarks.md, "Outward: the settling along the heading, the ankle's last
    hundredth"): the G1 pushed 10 N s outward (left, standing on its left foot) in mid single support
    of footstep 2 walks with replanning: the first band replan moves the swing foot 100 mm towards
    the stance foot, the next, 0.1 s after it took effect, a crossing step further. With the settling
    after every band replan, that second replan is not decided in time, and with the 0.01 rad joint
    margin of a plan from rest its crossing step is refused (the right ankle's roll 1 mrad inside its
    limit): it falls either way."""
    import walkgen.validation.replanning as replanning
    from walkgen.planner.plan import read_plan_csv

    table = read_plan_csv(g1_plan[1])
    pushes = [Perturbation.make("push", impulse=10.0, direction="left", phase="mid_single_support", step=2)]
    options = ReplayOptions(stabilizer=True, replan=True)
    now = validate_plan_table(table, options, perturbations=pushes)
    assert now.walked, now.verdict
    band = [r for r in now.replans if r["reason"] == "dcm_band" and r["outcome"] == "replanned"]
    assert len(band) >= 2 and band[1]["t_s"] - band[0]["t_s"] < 0.15
    assert band[1]["capture_step_moved_m"][1] > band[0]["capture_step_moved_m"][1] > 0.05  # towards +y
    monkeypatch.setattr(replanning, "BAND_SETTLE_DIRECTIONS", "all")
    settled = validate_plan_table(table, options, perturbations=pushes)
    assert not settled.walked
    monkeypatch.setattr(replanning, "BAND_SETTLE_DIRECTIONS", "sagittal")
    monkeypatch.setattr(replanning, "LOOP_JOINT_LIMIT_MARGIN", 0.01)
    margin = validate_plan_table(table, options, perturbations=pushes)
    assert not margin.walked
    assert any("past its limits" in (r["message"] or "") for r in margin.replans)


def test_no_band_replan_is_decided_while_the_last_one_settles(paper_pushed_forward, monkeypatch):
    """After a band replan takes effect, the next band replan comes one pendulum time constant 1/ω
    later at the earliest (the paper biped: ω about 4.5/s, 1/ω about 0.22 s; without the settling
    band replans come every budget, 0.1 s); touchdown replans are not held."""
    import walkgen.validation.replanning as replanning
    from walkgen.validation.replanning import settle_samples

    assert replanning.BAND_SETTLE_TIME_CONSTANTS == 1.0
    assert settle_samples(3.37, 0.005) == 60  # 1/ω = 0.297 s on 5 ms samples, rounded up
    records = paper_pushed_forward.replans
    taken = [r for r in records if r["reason"] == "dcm_band" and r["effect_t_s"] is not None]
    assert taken, [(r["t_s"], r["reason"], r["outcome"]) for r in records]
    for r in taken:
        later = [x for x in records if x["reason"] == "dcm_band" and x["t_s"] >= r["effect_t_s"] - 1e-9]
        if later:
            assert later[0]["t_s"] - r["effect_t_s"] >= 0.2 - 1e-9, (r["effect_t_s"], later[0]["t_s"])
    monkeypatch.setattr(replanning, "BAND_SETTLE_TIME_CONSTANTS", 0.0)
    assert settle_samples(3.37, 0.005) == 0


@pytest.mark.long  # two Talos replays of 6 s pushed, with the planner in the loop (about 55 s)
def test_talos_pushed_forward_walks_when_band_replans_settle(talos_plan, monkeypatch):
    """Measured (docs/benchmarks.md, "Settling after a band replan"): Talos pushed 34 N s forward in
    mid single support of footstep 3 walks with replanning; deciding band replans again as soon as
    the planner is free (no settling), it falls (the stabilizer alone holds 35 N s)."""
    import walkgen.validation.replanning as replanning
    from walkgen.planner.plan import read_plan_csv

    table = read_plan_csv(talos_plan[1])
    pushes = [Perturbation.make("push", impulse=34.0, direction="forward", phase="mid_single_support", step=3)]
    options = ReplayOptions(stabilizer=True, replan=True)
    settled = validate_plan_table(table, options, perturbations=pushes)
    assert settled.walked, settled.verdict
    monkeypatch.setattr(replanning, "BAND_SETTLE_TIME_CONSTANTS", 0.0)
    unsettled = validate_plan_table(table, options, perturbations=pushes)
    assert not unsettled.walked


def test_the_summary_table_counts_the_replans_as_validation_json_lists_them(paper_pushed_forward, paper_runs):
    """The replanning row of the printed summary: how many replans and why, what came of each, the
    largest step moved, their compute time, from the same records validation.json lists; a replay
    without replanning has no such row."""
    import io

    from walkgen.validation.result import print_validation_table

    result = paper_pushed_forward
    out = io.StringIO()
    print_validation_table(result, file=out)
    (row,) = [line for line in out.getvalue().splitlines() if line.strip().startswith("replanning")]
    r = result.replans
    band = sum(x["reason"] == "dcm_band" for x in r)
    assert f"{len(r)} ({len(r) - band} at touchdowns, {band} for the DCM band)" in row
    for outcome, name in (("replanned", "took effect"), ("stale", "stale")):
        n = sum(x["outcome"] == outcome for x in r)
        assert n and f"{n} {name}" in row, row
    moved = max(np.linalg.norm(x["capture_step_moved_m"]) for x in r
                if x["capture_step_moved_m"] is not None and x["outcome"] == "replanned")
    assert f"a step moved by up to {moved * 1e3:.0f} mm" in row
    assert f"{max(x['compute_s'] for x in r) * 1e3:.0f} ms (a 0.1 s budget" in row
    out = io.StringIO()
    print_validation_table(paper_runs[1], file=out)
    assert "replanning" not in out.getvalue()


def test_a_replanned_walk_s_tracked_plan_is_written_and_drawn_as_the_planned_robot(default_plan, tmp_path):
    """A pushed walk replanned in the loop: tracked.csv holds the plan the loop tracked (the given plan
    up to the first replan's effect, the replans after it), validation.json its SHA-256, and the
    recording draws it as the planned robot, ZMP and support areas (they stayed on the given plan,
    160 mm from where a moved step landed). A later run without replanning removes it; an edited
    one is refused."""
    from walkgen.errors import PlanFileError
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation.perturbations import Perturbation
    from walkgen.viz.recording import make_scene, tracked_table
    from walkgen.viz.trace import read_validation

    table = read_plan_csv(default_plan[1])
    push = Perturbation.make("push", impulse=12, direction="forward", phase="mid_single_support", step=2)
    result = validate_plan_table(table, ReplayOptions(stabilizer=True, replan=True), perturbations=(push,))
    assert result.walked and result.tracked is not None
    result.write(tmp_path)
    doc = json.loads((tmp_path / "validation.json").read_text())
    assert doc["files"]["tracked_csv"] == "tracked.csv" and doc["files"]["tracked_csv_sha256"]
    validation = read_validation(tmp_path, table.sha256)
    tracked = validation.tracked
    first = min(r["effect_t_s"] for r in result.replans if r["effect_t_s"] is not None)
    before = table.t < first - 1e-9
    np.testing.assert_allclose(tracked["base_x"][before], table.get("base_x")[before], atol=1e-9)
    assert np.max(np.abs(tracked["base_x"] - table.get("base_x"))) > 0.02  # the push's replans changed the walk
    scene = make_scene(tracked_table(table, validation), validation)
    drawn = make_scene(table, validation)
    assert np.max(np.abs(scene.pose.com[:, 0] - drawn.pose.com[:, 0])) > 0.02  # the tracked plan, not the given
    assert np.array_equal(scene.contact["left"], tracked["left_contact"] > 0.5)
    from rerun.chunk import RrdReader

    from walkgen.viz.recording import record_plan

    rrd = record_plan(default_plan[1], tmp_path, tmp_path / "walk.rrd")
    com = np.concatenate([np.array(c.to_record_batch().column("Points3D:positions").to_pylist())[:, 0]
                          for c in RrdReader(rrd).store().stream().collect().stream()
                          if str(c.entity_path) == "/world/planned/com" and not c.is_static])
    np.testing.assert_allclose(com, scene.pose.com[: len(com)], atol=1e-5)  # the recording's planned CoM: tracked
    summary = scene.summary_markdown()
    assert "- perturbation: push(impulse=12.0" in summary and "the plan the loop tracked (tracked.csv)" in summary
    assert f"- verdict: **{result.verdict}**" in summary
    import rerun.blueprint as rrb

    views = []

    def walk(node):
        views.append(node)
        for child in getattr(node, "contents", None) or []:
            if not isinstance(child, str):
                walk(child)

    walk(scene.blueprint().root_container)
    assert any(isinstance(v, rrb.TextLogView) and str(v.origin).strip("/") == "events" for v in views)
    above = next(v for v in views if isinstance(v, rrb.Spatial3DView) and "from above" in str(v.name))
    assert "+ $origin/replans/**" in str(above.contents) and "+ $origin/footsteps/**" in str(above.contents)
    (tmp_path / "tracked.csv").write_text((tmp_path / "tracked.csv").read_text().replace("1", "2", 1))
    with pytest.raises(PlanFileError, match="is not the tracked plan"):
        read_validation(tmp_path, table.sha256)
    plain = validate_plan_table(table, ReplayOptions(stabilizer=True))
    plain.write(tmp_path)
    assert not (tmp_path / "tracked.csv").exists() and read_validation(tmp_path, table.sha256).tracked is None


def test_a_fallen_robot_is_not_replanned(default_plan):
    """The paper biped pushed 30 N·s forward falls with replanning; no replan is decided after the fall
    (five were, in the 0.5 s the replay runs on after it, and counted in the summary)."""
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation.perturbations import Perturbation

    push = Perturbation.make("push", impulse=30, direction="forward", phase="mid_single_support", step=2)
    r = validate_plan_table(read_plan_csv(default_plan[1]), ReplayOptions(stabilizer=True, replan=True),
                            perturbations=(push,))
    assert not r.walked and r.replans
    assert all(x["t_s"] <= r.fall_time + 1e-9 for x in r.replans), (r.fall_time, [x["t_s"] for x in r.replans])
