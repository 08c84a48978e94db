"""Perturbations as classes: the registry is the classes, a kind checks its parameters, changes the
model and acts in the loop through the loop's parts; a new kind is one class. Their physical
effects are in ``test_sweep.py`` and ``test_stabilizer.py``."""

from __future__ import annotations

import numpy as np
import pytest

from walkgen.errors import ConfigError
from walkgen.validation.perturbations import KINDS, Perturbation, Push, SensorNoise


@pytest.fixture(scope="module")
def short_loop(default_plan):
    """A function making a fresh :class:`ReplayLoop` of the default walk (settling 0.1 s), and the
    plan's ``plan.json``."""
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation.options import ReplayOptions
    from walkgen.validation.reference import build_reference
    from walkgen.validation.replay import ReplayLoop
    from walkgen.validation.robots import replay_robot_for

    table = read_plan_csv(default_plan[1])
    rr = replay_robot_for(table)
    opts = ReplayOptions(settle=0.1, stabilizer=True).resolved(rr.robot)

    def load():
        return rr.load_model(opts.contact, timestep=table.dt / 5, armature=opts.armature)

    ref = build_reference(table, rr, load(), opts.contact_height)
    return (lambda: ReplayLoop(ref, load(), opts)), table.meta


def test_the_registry_is_the_classes_in_their_order():
    assert list(KINDS) == ["push", "mass", "com_offset", "friction", "joint_friction", "bump", "dip", "delay",
                           "sensor_noise", "floor_tilt", "torque_limit"]
    for kind, cls in KINDS.items():
        assert cls.kind == kind and issubclass(cls, Perturbation)
    p = Perturbation.make("push", impulse=3, direction="left")
    assert type(p) is Push and p.params["phase"] == "mid_single_support" and p.params["duration"] == 0.1
    assert Perturbation.make(**p.to_dict()) == p and p != Perturbation.make("push", impulse=4, direction="left")
    with pytest.raises(ConfigError, match="unknown perturbation 'shove'; the perturbations are push, mass"):
        Perturbation.make("shove")
    with pytest.raises(ConfigError, match="perturbation 'push' has no parameter 'force'"):
        Perturbation.make("push", impulse=3, direction="left", force=2)
    with pytest.raises(ConfigError, match="perturbation 'mass' needs 'scale'"):
        Perturbation.make("mass", group="trunk")


def test_a_new_kind_is_one_class():
    """Defining a subclass registers its kind: made by name, parameters checked, hooks called;
    a second class of the same kind is refused."""

    class Gravity(Perturbation):
        kind = "test_gravity"
        parameters = {"scale": (KINDS["mass"].parameters["scale"][0], 1.0)}

        def change_model(self, m, rr):
            m.opt.gravity[:] *= self.params["scale"]

    try:
        p = Perturbation.make("test_gravity", scale=0.5)
        assert isinstance(p, Gravity) and p.to_dict() == {"kind": "test_gravity", "scale": 0.5}
        with pytest.raises(ConfigError, match="perturbation 'test_gravity': scale must be > 0"):
            Perturbation.make("test_gravity", scale=0.0)
        with pytest.raises(TypeError, match="defined twice"):
            type("Again", (Perturbation,), {"kind": "test_gravity", "parameters": {}})
    finally:
        del KINDS["test_gravity"]


def test_a_push_joins_the_loop_as_an_external_force(short_loop):
    make, meta = short_loop
    loop = make()
    push = Perturbation.make("push", impulse=2, direction="forward", step=2)
    push.join(loop, meta)
    (force,) = loop.forces.forces
    assert (force.t0, force.t1) == push.window(meta)
    np.testing.assert_allclose(force.force, [2 / 0.1, 0.0, 0.0])


def test_a_push_that_is_not_a_whole_number_of_steps_is_refused(short_loop):
    make, meta = short_loop
    loop = make()
    h = float(loop.m.opt.timestep)
    with pytest.raises(ConfigError, match=r"push duration 0.1005 s is not a whole number of simulation steps"):
        Perturbation.make("push", impulse=2, direction="forward", duration=0.1005).join(loop, meta)
    Perturbation.make("push", impulse=2, direction="forward", duration=37 * h).join(loop, meta)  # 37 steps: fine


def test_delays_add_up_and_noises_take_the_largest(short_loop):
    make, meta = short_loop
    loop = make()
    for p in (Perturbation.make("delay", time=0.002), Perturbation.make("delay", time=0.003),
              Perturbation.make("sensor_noise", scale=3.0), Perturbation.make("sensor_noise", scale=1.0)):
        p.join(loop, meta)
    assert loop.command_delay == pytest.approx(0.005)
    assert loop.sensor_noise == 3.0  # the robot's sensors at the largest scale asked


def test_model_perturbations_do_nothing_in_the_loop_and_loop_ones_nothing_to_the_model(short_loop):
    make, meta = short_loop
    loop = make()
    for kind, params in [("mass", {"group": "legs", "scale": 1.1}), ("friction", {"mu": 0.5}),
                         ("floor_tilt", {"pitch": 1.0}), ("bump", {"height": 0.01, "step": 1})]:
        Perturbation.make(kind, **params).join(loop, meta)
    assert not loop.forces and loop.command_delay == 0.0 and loop.sensor_noise == 0.0
    m = loop.m
    fields = ("body_mass", "body_inertia", "body_ipos", "geom_friction", "geom_quat", "geom_pos", "dof_frictionloss",
              "actuator_forcerange")
    before = {f: getattr(m, f).copy() for f in fields}
    for p in (Perturbation.make("push", impulse=2, direction="forward"), Perturbation.make("delay", time=0.01),
              SensorNoise(scale=2.0)):
        p.change_model(m, loop.rr)
        assert p.unseen_ground(meta, 0) == []
    for f in fields:
        np.testing.assert_array_equal(getattr(m, f), before[f])


def test_one_replay_takes_perturbations_through_every_door(default_plan, tmp_path, capsys):
    """A push (and sensor noise, with a seed) for one replay: walkgen.validate with Perturbation
    objects or mappings, and `walkgen validate --perturb`, replay the same (the same CoP error, the
    same fall or none), record them in validation.json and print them; a push the plan cannot take
    (no footstep 9), an unknown kind, a malformed --perturb are refused with their cause (exit 2,
    nothing written)."""
    import json

    import walkgen
    from walkgen.cli import main

    plan, csv_path = default_plan
    push = {"kind": "push", "impulse": 22, "direction": "forward", "step": 2}
    noise = {"kind": "sensor_noise", "scale": 1}
    a = walkgen.validate(csv_path, stabilizer=True, perturbations=[push, noise], seed=3)
    b = walkgen.validate(plan, stabilizer=True, seed=3,
                         perturbations=[Perturbation.make("push", impulse=22, direction="forward", step=2),
                                        Perturbation.make("sensor_noise", scale=1)])
    plain = walkgen.validate(plan, stabilizer=True)
    assert a.metrics["cop_rms_error_m"] == b.metrics["cop_rms_error_m"] != plain.metrics["cop_rms_error_m"]
    assert main(["validate", str(csv_path), "--stabilizer", "--perturb", "push:impulse=22,direction=forward,step=2",
                 "--perturb", "sensor_noise:scale=1", "--seed", "3", "-o", str(tmp_path / "v")]) in (0, 1)
    printed = capsys.readouterr().out
    doc = json.loads((tmp_path / "v" / "validation.json").read_text())
    assert doc["metrics"]["cop_rms_error_m"] == a.metrics["cop_rms_error_m"] and doc["walked"] == a.walked
    assert [p["kind"] for p in doc["options"]["perturbations"]] == ["push", "sensor_noise"]
    assert "push(impulse=22.0, direction=forward" in printed and "(seed 3)" in printed
    with pytest.raises(ConfigError, match="push at footstep 9: the plan's footsteps are"):
        walkgen.validate(plan, perturbations=[{**push, "step": 9}])
    with pytest.raises(ConfigError, match="unknown perturbation 'shove'"):
        walkgen.validate(plan, perturbations=[{"kind": "shove"}])
    with pytest.raises(ConfigError, match="perturbation 1 is a Perturbation or a mapping with its 'kind'"):
        walkgen.validate(plan, perturbations=["push"])
    for bad, why in (("push:impulse", "expected KIND:KEY=VALUE"), ("push:impulse=lots,direction=forward", "impulse"),
                     ("shove:impulse=1", "unknown perturbation 'shove'")):
        assert main(["validate", str(csv_path), "--perturb", bad, "-o", str(tmp_path / "w")]) == 2
        err = capsys.readouterr().err
        assert why in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert not (tmp_path / "w").exists()


def test_a_perturbation_one_replay_would_not_feel_is_refused(default_plan, tmp_path, capsys):
    """Sensor noise on a replay without the stabilizer (nothing reads the sensors: the replay was the
    same as without it, and recorded the noise), a seed with nothing drawn at random: refused by
    walkgen.validate and `walkgen validate` before the plan is read, exit 2, nothing written."""
    import walkgen
    from walkgen.cli import main

    plan, csv_path = default_plan
    noise = {"kind": "sensor_noise", "scale": 3}
    push = {"kind": "push", "impulse": 10, "direction": "forward", "step": 2}
    with pytest.raises(ConfigError, match=r"sensor_noise\(scale=3.0\) acts on the sensors, .* add stabilizer=True"):
        walkgen.validate("no/such/plan.csv", perturbations=[noise])
    with pytest.raises(ConfigError, match="seed seeds what a perturbation draws at random .* leave seed out"):
        walkgen.validate("no/such/plan.csv", stabilizer=True, perturbations=[push], seed=1)
    zero = r"none of this replay's does \(sensor_noise\(scale=0.0\) draws nothing\): add one, or leave seed out"
    with pytest.raises(ConfigError, match=zero):  # a seed of zero-scale noise draws nothing: refused
        walkgen.validate("no/such/plan.csv", stabilizer=True, perturbations=[push, {**noise, "scale": 0}], seed=3)
    for argv, why in ((["--perturb", "sensor_noise:scale=3"], "add --stabilizer"),
                      (["--stabilizer", "--seed", "1"], "leave --seed out"),
                      (["--stabilizer", "--perturb", "sensor_noise:scale=0", "--seed", "3"],
                       "(sensor_noise(scale=0.0) draws nothing): add one, or leave --seed out")):
        assert main(["validate", str(csv_path), *argv, "-o", str(tmp_path / "w")]) == 2
        err = capsys.readouterr().err
        assert why in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert not (tmp_path / "w").exists()


def test_a_seed_is_a_non_negative_whole_number_through_every_door(default_plan, tmp_path, capsys):
    """A negative seed: the sweep file's rule ("seed must be a non-negative whole number") through
    `walkgen validate --seed` (a numpy traceback, exit 1, before) and walkgen.validate (a plain
    ValueError) too, before the plan is read; numpy's integers as a seed and numpy's floats as a
    perturbation's numbers are taken (they were refused as not whole numbers, not numbers)."""
    import walkgen
    from walkgen.cli import main
    from walkgen.errors import PlanFileError
    from walkgen.validation.api import validate_plan_table
    from walkgen.validation.sweep import load_sweep

    _, csv_path = default_plan
    noise = {"kind": "sensor_noise", "scale": 1}
    argv = ["validate", str(csv_path), "--stabilizer", "--perturb", "sensor_noise:scale=1", "--seed", "-1",
            "-o", str(tmp_path / "w")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.strip() == "walkgen validate: error: --seed must be a non-negative whole number, got -1"
    assert not (tmp_path / "w").exists()
    for bad in (-1, np.int64(-2), True, 1.0, "3"):
        with pytest.raises(ConfigError, match=r"walkgen.validate\(\): seed must be a non-negative whole number, got"):
            walkgen.validate("no/such/plan.csv", stabilizer=True, perturbations=[noise], seed=bad)
    with pytest.raises(ConfigError, match="seed must be a non-negative whole number, got -1"):
        validate_plan_table(walkgen.read_plan(csv_path), seed=-1)
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'seed = -1\nplans = ["{csv_path}"]\nstabilizer = true\nsensor_noise_scales = [1]\n')
    with pytest.raises(ConfigError, match=r"sweep file .*: seed must be a non-negative whole number, got -1"):
        load_sweep(sweep)
    # numpy's numbers: past the seed's and the perturbation's checks to the missing plan
    for seed in (np.int64(3), np.uint8(3)):
        with pytest.raises(PlanFileError):
            walkgen.validate("no/such/plan.csv", stabilizer=True, seed=seed,
                             perturbations=[{"kind": "sensor_noise", "scale": np.float32(2)}])
    p = Perturbation.make("push", impulse=np.float32(5), direction="forward", step=np.int64(2),
                          duration=np.float64(0.1))
    assert p.params == {"impulse": 5.0, "direction": "forward", "phase": "mid_single_support", "step": 2,
                        "duration": 0.1}
    assert type(p.params["impulse"]) is float and type(p.params["step"]) is int
    assert Perturbation.make("sensor_noise", scale=np.float32(2)) == Perturbation.make("sensor_noise", scale=2)


def test_a_key_given_twice_in_one_perturb_is_refused(default_plan, tmp_path, capsys):
    """`--perturb sensor_noise:scale=1,scale=2` ran scale 2 and `push:impulse=5,...,impulse=50` 50 N·s,
    the last value silently winning: refused naming the key, exit 2, nothing written."""
    from walkgen.cli import main

    _, csv_path = default_plan
    for text, key, values in (("sensor_noise:scale=1,scale=2", "scale", "(1 and 2)"),
                              ("push:impulse=5,direction=forward,step=2,impulse=50", "impulse", "(5 and 50)")):
        assert main(["validate", str(csv_path), "--stabilizer", "--perturb", text, "-o", str(tmp_path / "w")]) == 2
        err = capsys.readouterr().err
        assert err.strip() == (f"walkgen validate: error: --perturb {text!r}: key {key!r} is given twice {values}; "
                               f"give each key once")
        assert not (tmp_path / "w").exists()


def test_the_summary_names_the_seed_only_when_something_was_drawn(default_result):
    """The perturbations row of `walkgen validate`'s summary: "(seed 3)" after noise that drew, not
    after a push alone or noise at scale 0 (it printed "(seed 3)" though nothing was drawn)."""
    import io
    from dataclasses import replace

    from walkgen.validation import print_validation_table

    push = {"kind": "push", "impulse": 10.0, "direction": "forward", "phase": "mid_single_support", "step": 2,
            "duration": 0.1}

    def row(*perturbations):
        out = io.StringIO()
        options = {**default_result.options, "perturbations": list(perturbations), "seed": 3}
        print_validation_table(replace(default_result, options=options), file=out)
        return next(line for line in out.getvalue().splitlines() if line.strip().startswith("perturbations"))

    assert row(push, {"kind": "sensor_noise", "scale": 1.0}).endswith("sensor_noise(scale=1.0) (seed 3)")
    assert row(push, {"kind": "sensor_noise", "scale": 0.0}).endswith("sensor_noise(scale=0.0)")
    assert row(push).endswith("duration=0.1)")


def test_an_outward_push_is_to_the_stance_foot_s_side_and_an_inward_one_to_the_swing_foot_s():
    """"outward" and "inward" (the words of the robustness tables) are taken from the plan's single
    support of the footstep: standing on the left foot, outward is +y; on the right, -y. A planar robot
    refuses them as it refuses left and right."""
    from walkgen.errors import ConfigError
    from walkgen.validation.perturbations import Perturbation

    meta = {"phases": [{"kind": "single", "t0": 1.7, "t1": 2.4, "stance": ["right"], "step": 1},
                       {"kind": "single", "t0": 2.6, "t1": 3.3, "stance": ["left"], "step": 2}]}
    for step, outward in ((1, -1.0), (2, 1.0)):
        for direction, sign in (("outward", 1.0), ("inward", -1.0)):
            push = Perturbation.make("push", impulse=9.0, direction=direction, step=step)
            assert push.unit(meta) == (0.0, sign * outward)
            push.check_for(False, meta)
            with pytest.raises(ConfigError, match="on a planar robot"):
                push.check_for(True, meta)
    assert Perturbation.make("push", impulse=9.0, direction="left", step=1).unit(meta) == (0.0, 1.0)
