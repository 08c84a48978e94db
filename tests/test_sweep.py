"""Robustness sweeps: perturbations with their physical effect, sweep files, the runner (resume,
determinism), the largest push survived. Real MuJoCo replays of a short (2-step) paper walk."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from walkgen.cli import main
from walkgen.errors import ConfigError
from walkgen.validation.perturbations import Perturbation, apply_to_model, base_body
from walkgen.validation.replay import ExternalForces
from walkgen.validation.sweep import largest_survived, load_sweep, read_trials


@pytest.fixture(scope="module")
def short_plan(tmp_path_factory):
    from walkgen.planner import WalkDescription, plan_walk

    out = tmp_path_factory.mktemp("short")
    plan_walk(WalkDescription(steps=2), "bvp").write(out)
    return out / "plan.csv"


@pytest.fixture(scope="module")
def replay_model(short_plan):
    """(table, replay robot, MuJoCo model) of the short walk, as the replay builds them."""
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation import ReplayOptions
    from walkgen.validation.robots import replay_robot_for

    table = read_plan_csv(short_plan)
    rr = replay_robot_for(table)
    opts = ReplayOptions().resolved(rr.robot)
    return table, rr, lambda: rr.load_model(opts.contact, timestep=0.001, armature=opts.armature)


def _sweep_file(tmp_path, plan, body: str) -> str:
    path = tmp_path / "sweep.toml"
    path.write_text(f'plans = ["{plan}"]\n' + body)  # seed 0, the default (a seed given with no noise is refused)
    return str(path)


# ---------------------------------------------------------------------- perturbations
def test_push_changes_momentum_by_the_impulse(replay_model):
    """Free-floating, no gravity, no contact: the loop's push changes the centre-of-mass velocity
    by impulse / total mass, along its direction, over its window only."""
    table, rr, load = replay_model
    m = load()
    m.opt.gravity[:] = 0.0
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    push = Perturbation.make("push", impulse=6.0, direction="backward")
    p = push.force_in(m, table.meta)
    assert p.body == base_body(m) and m.body(p.body).name == "trunk"
    assert p.t1 - p.t0 == pytest.approx(0.1)
    d = mujoco.MjData(m)
    d.time = p.t0 - 0.05
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)  # centre-of-mass velocities (not part of mj_forward)
    v0 = d.subtree_linvel[0].copy()
    while d.time < p.t1 + 0.05:
        ExternalForces([p]).before_step(d, d.time)
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    dv = d.subtree_linvel[0] - v0
    total = mujoco.mj_getTotalmass(m)
    assert dv[0] == pytest.approx(-6.0 / total, rel=1e-3)
    assert abs(dv[2]) < 0.01 * abs(dv[0])  # the joints' armature couples the axes a little


def test_push_times_come_from_the_plan_phases(replay_model):
    table, _, load = replay_model
    m = load()
    single = next(ph for ph in table.meta["phases"] if ph["kind"] == "single" and ph["step"] == 1)
    mid = Perturbation.make("push", impulse=1, direction="forward", step=1).force_in(m, table.meta)
    assert 0.5 * (mid.t0 + mid.t1) == pytest.approx(0.5 * (single["t0"] + single["t1"]))
    ds = Perturbation.make("push", impulse=1, direction="forward", phase="start_double_support").force_in(m, table.meta)
    assert ds.t0 == pytest.approx(single["t1"])
    double = next(ph for ph in table.meta["phases"]
                  if ph["kind"] == "double" and ph["t0"] == pytest.approx(single["t1"]))
    mid_ds = Perturbation.make("push", impulse=1, direction="forward",
                               phase="mid_double_support").force_in(m, table.meta)
    assert 0.5 * (mid_ds.t0 + mid_ds.t1) == pytest.approx(0.5 * (double["t0"] + double["t1"]))
    assert mid_ds.t1 - mid_ds.t0 == pytest.approx(0.1) and double["t0"] < mid_ds.t0 < mid_ds.t1 < double["t1"] + 1e-9
    no_double = {**table.meta, "phases": [ph for ph in table.meta["phases"] if ph is not double]}
    with pytest.raises(ConfigError, match="no double support starting at its touchdown"):
        Perturbation.make("push", impulse=1, direction="forward", phase="mid_double_support").force_in(m, no_double)
    with pytest.raises(ConfigError, match="footsteps are 1, 2"):
        Perturbation.make("push", impulse=1, direction="forward", step=7).force_in(m, table.meta)


def test_model_errors_change_the_model_only(replay_model):
    _, rr, load = replay_model
    nominal, m = load(), load()
    trunk = base_body(m)
    apply_to_model(m, [Perturbation.make("mass", group="trunk", scale=1.2),
                       Perturbation.make("mass", group="legs", scale=0.9),
                       Perturbation.make("com_offset", x=0.02),
                       Perturbation.make("friction", mu=0.4),
                       Perturbation.make("joint_friction", torque=0.5)], rr)
    trunk_mass = nominal.body_mass[trunk]
    legs_mass = mujoco.mj_getTotalmass(nominal) - trunk_mass
    assert mujoco.mj_getTotalmass(m) == pytest.approx(1.2 * trunk_mass + 0.9 * legs_mass)
    np.testing.assert_allclose(m.body_inertia[trunk], 1.2 * nominal.body_inertia[trunk])
    assert m.body_ipos[trunk][0] == pytest.approx(nominal.body_ipos[trunk][0] + 0.02)
    assert np.all(m.geom_friction[:, 0] == 0.4)
    assert np.all(m.dof_frictionloss[rr.actuated_dofs(m)] == 0.5)
    limited = load()  # the paper biped's drives have effort limits too (walkgen.models.paper_biped)
    apply_to_model(limited, [Perturbation.make("torque_limit", scale=0.5)], rr)
    act = rr.actuator_ids(limited)
    np.testing.assert_allclose(limited.actuator_forcerange[act, 1], 0.5 * np.array([150, 200, 50, 150, 200, 50]))


@pytest.mark.parametrize("pitch, roll", [(3.0, 0.0), (0.0, 2.0), (-1.5, 1.0)])
def test_floor_tilt_turns_the_floor_plane(replay_model, pitch, roll):
    _, rr, load = replay_model
    m = load()
    apply_to_model(m, [Perturbation.make("floor_tilt", pitch=pitch, roll=roll)], rr)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    normal = d.geom_xmat[m.geom(rr.floor_geom).id].reshape(3, 3)[:, 2]
    # the plane z = x tan(pitch) + y tan(roll) has the normal (-tan(pitch), -tan(roll), 1), normalised
    expected = np.array([-np.tan(np.radians(pitch)), -np.tan(np.radians(roll)) / np.cos(np.radians(pitch)), 1.0])
    expected /= np.linalg.norm(expected)
    if roll == 0.0:
        np.testing.assert_allclose(normal, expected, atol=1e-12)
    assert np.sign(normal[0]) == -np.sign(pitch) or pitch == 0.0
    assert np.sign(normal[1]) == -np.sign(roll) or roll == 0.0
    assert np.degrees(np.arccos(normal[2])) == pytest.approx(np.degrees(np.arccos(
        np.cos(np.radians(pitch)) * np.cos(np.radians(roll)))), abs=1e-9)


def test_a_bump_under_a_footstep_is_where_the_foot_lands(short_plan):
    """A 1 cm box under footstep 1, in the MuJoCo model only: that foot comes to rest on top of it."""
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation import validate_plan_table
    from walkgen.validation.robots import SIDE_ORDER

    table = read_plan_csv(short_plan)
    step = next(f for f in table.meta["footsteps"] if f["step"] == 1)
    side = SIDE_ORDER.index(step["foot"])
    result = validate_plan_table(table, perturbations=[Perturbation.make("bump", height=0.01, step=1)])
    k = int(np.searchsorted(result.sim.t, step["touch_down_s"] + 0.1))
    assert result.sim.foot_contact[k, side]
    assert result.sim.sole[k, side, 0] == pytest.approx(step["x"], abs=0.02)
    assert 0.008 < result.sim.sole[k, side, 2] < 0.016  # on the bump, not on the floor
    with pytest.raises(ConfigError, match="footsteps are 1, 2"):
        validate_plan_table(table, perturbations=[Perturbation.make("bump", height=0.01, step=3)])


def test_torque_limit_saturates_the_actuators_at_the_urdf_effort_limits():
    from walkgen.models import load_robot
    from walkgen.validation import ReplayOptions
    from walkgen.validation.robots import replay_robot

    rr = replay_robot(load_robot("talos"))
    opts = ReplayOptions().resolved(rr.robot)
    m = rr.load_model(opts.contact, timestep=0.001, armature=opts.armature)
    apply_to_model(m, [Perturbation.make("torque_limit", scale=0.5)], rr)
    act = rr.actuator_ids(m)
    assert np.all(m.actuator_forcelimited[act] == 1)
    np.testing.assert_allclose(m.actuator_forcerange[act, 1], 0.5 * rr.effort_limits)
    d = mujoco.MjData(m)
    d.ctrl[act] = 1e5  # far beyond any limit: the force is clamped
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force[act], 0.5 * rr.effort_limits)


def test_a_big_push_fells_the_paper_biped_and_none_walks(short_plan):
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation import validate_plan_table

    table = read_plan_csv(short_plan)
    nominal = validate_plan_table(table)
    assert nominal.followed_plan
    pushed = validate_plan_table(table, perturbations=[Perturbation.make("push", impulse=40, direction="backward")])
    assert not pushed.walked and pushed.fall_reason in ("trunk_pitched_over", "link_touched_ground")
    assert pushed.options["perturbations"][0]["impulse"] == 40


def test_largest_push_is_below_the_first_fall_not_a_bisection_bound():
    r = largest_survived([(0, False), (4, False), (8, True), (12, False), (16, True)])
    assert r["largest_survived_Ns"] == 4 and r["first_fall_Ns"] == 8 and r["survived_above_first_fall_Ns"] == [12]
    assert largest_survived([(0, False), (5, False)])["no_fall_on_grid"]
    assert largest_survived([(2, True)])["largest_survived_Ns"] is None
    # a trial that ended in an error (None) has no result: the largest survived stops below it, and
    # a grid with one is not "no fall on the grid"
    r = largest_survived([(0, False), (4, None), (8, False), (12, True)])
    assert r["largest_survived_Ns"] == 0 and r["first_fall_Ns"] == 12 and r["errors_Ns"] == [4]
    r = largest_survived([(0, False), (4, False), (8, None)])
    assert r["largest_survived_Ns"] == 4 and r["first_fall_Ns"] is None and not r["no_fall_on_grid"]
    # a sweep stopped early (--max-trials): the impulses not run yet stop the scan, and the grid is not
    # "no fall on the grid" (it said so with 16 N s not run)
    r = largest_survived([(0, False), (8, False)], pending=(4, 16))
    assert r["largest_survived_Ns"] == 0 and not r["no_fall_on_grid"] and r["pending_Ns"] == [4, 16]
    assert r["errors_Ns"] == [] and r["grid_Ns"] == [0, 8]
    r = largest_survived([(0, False), (8, False)], pending=(16,))
    assert r["largest_survived_Ns"] == 8 and not r["no_fall_on_grid"]


# ---------------------------------------------------------------------- bad sweep files
@pytest.mark.parametrize("body, cause", [
    ("[[shove]]\nimpulse = 1\n", "unknown key 'shove'"),
    ("[[push]]\nimpulse = 1\ndirection = 'forward'\nangle = 3\n", "no parameter 'angle'"),
    ("[[push]]\nimpulse = 1\ndirection = 'up'\n", "direction must be one of forward, backward, left, right"),
    ("[[push]]\nimpulse = [1, -2]\ndirection = 'forward'\n", "impulse must be >= 0"),
    ("[[push]]\nimpulse = 1\ndirection = 'left'\n", "planar robot"),
    ("[[friction]]\nmu = -0.5\n", "mu must be > 0"),
    ("[[mass]]\ngroup = 'trunk'\nscale = 0\n", "scale must be > 0"),
    ("[[mass]]\ngroup = 'arms'\nscale = 1.1\n", "group must be one of trunk, legs"),
    ("[[mass]]\nscale = 1.1\n", "needs 'group'"),
    ("[[floor_tilt]]\nroll = 2\n", "planar robot"),
    ("[[floor_tilt]]\npitch = 45\n", "pitch must be <= 10"),
    ("[[bump]]\nheight = 0.01\nstep = 5\n", "footsteps are 1, 2"),
    ("[[dip]]\ndepth = 0\n", "depth must be > 0"),
    ("[[delay]]\ntime = -0.002\n", "time must be >= 0"),
    ("stabilizer = true\n[[sensor_noise]]\nscale = [-1]\n", "perturbation 'sensor_noise': scale must be >= 0, "
                                                            "got -1"),
    ("stabilizer = true\n[[sensor_noise]]\nscale = [101]\n", "scale must be <= 100, got 101"),
    ("[[push]]\nimpulse = []\ndirection = 'forward'\n", "[[push]] impulse is an empty list"),
    ("push = 3\n", "[[push]] must be a table of parameters"),
    ("stabilizer = 'yes'\n", "stabilizer must be true, false or [false, true]"),
    ("stabilizer = true\n[stabilizer_gains]\ngain = 2\n", "unknown stabilizer gain 'gain'"),
    ("stabilizer = true\n[stabilizer_gains]\ndcm = 0.5\n", "'dcm' must be at least 1"),
    ("sensor_noise_scales = [0, 1]\n", "without the stabilizer would change nothing"),
    ("stabilizer = true\nsensor_noise_scales = [1, 1]\n", "must be a list of distinct scales"),
    ("stabilizer = true\nsensor_noise_scales = [-1]\n", "must be a list of distinct scales"),
    ("stabilizer = true\nsensor_noise_scales = 1\n", "sensor_noise_scales must be a list of distinct scales of the "
                                                      "robots' sensor noise between 0 and 100 (0: perfect sensors, "
                                                      "1: their own), got 1"),
    ("[[sensor_noise]]\nencoder = 0.001\n", "no parameter 'encoder'; its parameters are scale"),
    # options that cannot act: noise no trial reads, a seed of nothing drawn at random
    ("stabilizer = [false]\n[[sensor_noise]]\nscale = [1]\n", "[[sensor_noise]] acts on the sensors, which only "
                                                               "the stabilizer reads"),
    ("[[sensor_noise]]\nscale = 0\n", "add stabilizer = [true] (or [false, true]: then it runs on the stabilized"),
    ("seed = 3\n[[push]]\nimpulse = 1\ndirection = 'forward'\n", "seed = 3 seeds what a trial draws at random"),
    ("seed = 0\nstabilizer = [false, true]\n", "and none of this sweep's trials does: add one, or leave seed out"),
    ("seed = 3\nstabilizer = true\nsensor_noise_scales = [0]\n[[sensor_noise]]\nscale = [0]\n",
     "none of this sweep's trials does"),
])
def test_bad_sweep_files_exit_2_before_any_trial(tmp_path, short_plan, capsys, body, cause):
    sweep = _sweep_file(tmp_path, short_plan, body)
    assert main(["sweep", sweep, "-o", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err
    assert cause in err and len(err.strip().splitlines()) == 1
    assert err.startswith(f"walkgen sweep: error: sweep file {sweep!r}")  # every one names the file
    assert not (tmp_path / "out").exists()


def test_a_plan_that_does_not_exist_exits_2(tmp_path, capsys):
    sweep = _sweep_file(tmp_path, tmp_path / "nowhere" / "plan.csv", "")
    assert main(["sweep", sweep, "-o", str(tmp_path / "out"), "-q"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "missing.toml"), "-q"]) == 2


# ---------------------------------------------------------------------- running, resuming
SMALL = "[[push]]\nimpulse = [0, 40]\ndirection = 'backward'\n"


def _records(out):
    return sorted(({k: v for k, v in r.items() if k != "wall_s"} for r in read_trials(out)), key=lambda r: r["id"])


@pytest.fixture(scope="module")
def small_sweep_at_once(tmp_path_factory, short_plan):
    """(sweep file, output folder) of the small sweep run at once, in one process."""
    from walkgen.validation.sweep import run_sweep

    tmp = tmp_path_factory.mktemp("small_sweep")
    sweep = _sweep_file(tmp, short_plan, SMALL)
    run_sweep(load_sweep(sweep), tmp / "fresh", jobs=1, show_progress=False)
    return sweep, tmp / "fresh"


@pytest.mark.xdist_group("small_sweep")
def test_small_sweep_resumes_and_is_deterministic(tmp_path, short_plan, small_sweep_at_once, capsys):
    sweep = _sweep_file(tmp_path, short_plan, SMALL)
    assert len(load_sweep(sweep).trials) == 3  # nominal + 2 pushes
    part = tmp_path / "part"
    assert main(["sweep", sweep, "-o", str(part), "--jobs", "2", "--max-trials", "1", "-q"]) == 0
    assert "2 trials not run yet" in capsys.readouterr().out
    first = read_trials(part)
    assert len(first) == 1
    with (part / "trials.jsonl").open("a") as f:  # an interruption in the middle of a line
        f.write('{"id": "cut sh')
    assert main(["sweep", sweep, "-o", str(part), "--jobs", "2", "-q"]) == 0
    assert "2 trials run, 1 already in" in capsys.readouterr().out
    records = read_trials(part)
    assert len(records) == 3 and records[0] == first[0]  # the finished trial was not redone
    assert len({r["id"] for r in records}) == 3

    by_class = {(r["class"], (r["perturbation"] or {}).get("impulse")): r for r in records}
    assert by_class[("nominal", None)]["verdict"] == "walked"
    assert by_class[("push", 40.0)]["verdict"] == "fell"
    assert by_class[("push", 0.0)]["walked"]
    for r in records:
        assert r["plan_sha256"] and "cop_rms_error_m" in r and "final_base_error_m" in r

    summary = json.loads((part / "robustness.json").read_text())
    (plan,) = summary["plans"].values()
    push = plan["largest_push"]["backward"]["mid_single_support, step 1"]
    assert push["largest_survived_Ns"] == 0 and push["first_fall_Ns"] == 40
    assert plan["pass_rate"]["push"]["pass_rate"] == 0.5 and plan["pass_rate"]["nominal"]["pass_rate"] == 1.0
    assert (part / "robustness.png").stat().st_size > 0

    _, fresh = small_sweep_at_once  # the same sweep at once, in one process: the same records
    assert _records(fresh) == _records(part)
    assert json.loads((fresh / "robustness.json").read_text())["plans"] == summary["plans"]


@pytest.mark.long  # starts a Ray instance (make test-long)
@pytest.mark.xdist_group("small_sweep")
def test_a_sweep_on_a_local_ray_instance_gives_the_local_records(tmp_path, small_sweep_at_once):
    """A real Ray instance started here, the trial as its task: the record of the same sweep run
    locally. Small on purpose (Ray's start and its worker's imports are most of the cost): one CPU,
    one worker, and one trial, the nominal replay (the full walk, every metric compared); the other
    two records are the local run's, so that the Ray run also resumes a sweep."""
    ray = pytest.importorskip("ray")
    from walkgen.validation.sweep import run_sweep

    sweep_file, local = small_sweep_at_once
    sweep = load_sweep(sweep_file)
    remote = tmp_path / "ray"
    remote.mkdir()
    lines = (local / "trials.jsonl").read_text().splitlines(keepends=True)
    kept = [ln for ln in lines if json.loads(ln)["class"] != "nominal"]
    assert len(kept) == 2
    (remote / "trials.jsonl").write_text("".join(kept))
    ray.init(address="local", num_cpus=1, include_dashboard=False, log_to_driver=False)  # its own, whatever runs
    try:
        done = run_sweep(sweep, remote, show_progress=False, ray_address="auto")
    finally:
        ray.shutdown()
    assert (done["done"], done["skipped"]) == (1, 2)
    assert len(_records(remote)) == 3
    assert _records(remote) == _records(local)


def test_a_sweep_with_and_without_the_stabilizer(tmp_path, short_plan):
    """Every trial twice, open loop and stabilized: a 12 N s backward push in mid single support
    fells the open loop and not the stabilized replay; the summary has both, side by side."""
    from walkgen.validation.sweep import run_sweep

    sweep = load_sweep(_sweep_file(tmp_path, short_plan, "stabilizer = [false, true]\n"
                                   "[[push]]\nimpulse = 12\ndirection = 'backward'\n"))
    assert len(sweep.trials) == 4 and len({t.id for t in sweep.trials}) == 4
    out = run_sweep(sweep, tmp_path / "out", jobs=2, show_progress=False)
    records = {(r["stabilizer"] is not None, r["class"]): r for r in read_trials(tmp_path / "out")}
    assert records[(False, "push")]["verdict"] == "fell" and records[(True, "push")]["walked"]
    assert records[(False, "nominal")]["followed_plan"] and records[(True, "nominal")]["followed_plan"]
    assert records[(True, "push")]["stabilizer"]["step_adjustment"] == 0.0  # the paper biped's own gains
    plans = out["robustness"]["plans"]
    label = next(iter(sweep.plans))
    assert set(plans) == {label, label + " + stabilizer"} and plans[label + " + stabilizer"]["stabilizer"]
    push = plans[label + " + stabilizer"]["largest_push"]["backward"]["mid_single_support, step 1"]
    assert push["largest_survived_Ns"] == 12 and plans[label]["pass_rate"]["push"]["pass_rate"] == 0.0


def test_a_sweep_runs_stabilized_trials_once_per_sensor_noise(tmp_path, short_plan):
    """``sensor_noise_scales = [0, 1]``: the open-loop trials once, the stabilized ones on perfect and on
    the robot's own sensors, with their own ids and labels; the noisy replay is recorded as such."""
    from walkgen.validation.sweep import run_trial

    sweep = load_sweep(_sweep_file(tmp_path, short_plan, "stabilizer = [false, true]\nsensor_noise_scales = [0, 1]\n"
                                   "[[push]]\nimpulse = 4\ndirection = 'backward'\n"))
    labels = [t.label for t in sweep.trials]
    base = next(iter(sweep.plans))
    assert labels == [base] * 2 + [base + " + stabilizer"] * 2 + [base + " + stabilizer, sensors x1"] * 2
    assert len({t.id for t in sweep.trials}) == 6
    noisy = next(t for t in sweep.trials if t.sensor_noise == 1 and t.perturbation is None)
    record = run_trial(noisy)
    assert record["sensor_noise"] == 1 and record["walked"] and record["followed_plan"]


def test_sensor_noise_in_a_sweep_runs_on_its_stabilized_trials_only(tmp_path, short_plan):
    """``stabilizer = [false, true]`` with a ``[[sensor_noise]]`` table: the noise runs on the
    stabilized trials only (its open-loop trial ran, recorded as noisy, and repeated the nominal
    one); a seed is taken when some trial draws (a grid of scales [0, 1], or sensor_noise_scales),
    and it is the trials' seed."""
    sweep = load_sweep(_sweep_file(tmp_path, short_plan, "seed = 3\nstabilizer = [false, true]\n"
                                   "[[sensor_noise]]\nscale = [0, 1]\n"))
    base = next(iter(sweep.plans))
    assert [(t.label, t.kind) for t in sweep.trials] == [
        (base, "nominal"), (base + " + stabilizer", "nominal"), (base + " + stabilizer", "sensor_noise"),
        (base + " + stabilizer", "sensor_noise")]
    assert {t.seed for t in sweep.trials} == {3} and sweep.seed == 3
    scales = load_sweep(_sweep_file(tmp_path, short_plan,
                                    "seed = 2\nstabilizer = true\nsensor_noise_scales = [0, 1]\n"))
    assert [t.sensor_noise for t in scales.trials] == [0, 1] and {t.seed for t in scales.trials} == {2}


def test_the_example_sweep_files_are_valid():
    """Every examples/sweeps/*.toml has known keys and perturbations in range (their plans are made by
    the commands in their comments, not here)."""
    from pathlib import Path

    from walkgen.inputs import read_toml
    from walkgen.validation.perturbations import KINDS
    from walkgen.validation.sweep import TOP_KEYS, grid

    files = sorted((Path(__file__).resolve().parents[1] / "examples" / "sweeps").glob("*.toml"))
    assert len(files) >= 3
    for path in files:
        data = read_toml(path, "sweep file")
        assert set(data) <= set(TOP_KEYS), path.name
        assert data["stabilizer"] == [False, True], path.name  # each compares open loop and stabilized
        assert data["sensor_noise_scales"] == [0, 1], path.name  # and perfect with the robots' own sensors
        n = sum(len(grid(kind, t)) for kind in KINDS for t in data.get(kind, []))
        assert n > 10, path.name
