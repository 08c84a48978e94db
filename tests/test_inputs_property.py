"""Every input a user can give gives success or a WalkgenError naming the cause (issue 19):
property-based tests (Hypothesis) over walk descriptions, footstep lists, robot files, sweep
files, replay options and the API's keywords. Nothing here plans or replays a walk: each input is
taken as far as the checks made before the long work (the walk's feasibility checks included),
so the example counts stay small and the tests fast."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import JUNK
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from robot_variants import REPLAY_ALL_JOINTS

import walkgen
from walkgen.errors import WalkgenError
from walkgen.planner import WalkDescription
from walkgen.planner.walk import FOOTSTEP_KEYS

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

junk = JUNK
#: plausible values, so that some inputs get past the first checks
plausible = st.one_of(st.integers(-2, 12), st.floats(-1.0, 2.0), st.sampled_from(["left", "right", "talos", "g1"]))
value = st.one_of(junk, plausible)
walk_key = st.sampled_from([*WalkDescription.keys(), "walk", "footsteps", "stride"])


def _only_walkgen_errors(call):
    try:
        return call()
    except WalkgenError as exc:
        assert str(exc), "an error without a message"
        return None


def _feasible(walk: WalkDescription) -> None:
    """The checks made before solving (reach, timing, crossing feet, turns, tread edges)."""
    from walkgen.planner.api import make_dae
    from walkgen.planner.feasibility import check_walk

    dae = make_dae(walk)
    check_walk(dae, dae.gait.times())


@FAST
@given(st.dictionaries(walk_key, value, max_size=6))
@example({"sample_period": 2.225073858507e-311})  # the phases' counts of periods overflowed to inf
@example({"single_support": 10**400})  # an int past the floats: its count of periods overflowed
def test_any_walk_mapping_is_a_walk_or_a_walkgen_error(data):
    walk = _only_walkgen_errors(lambda: WalkDescription.from_mapping(data))
    if walk is not None:
        assert WalkDescription.from_mapping(walk.to_dict()).record() == walk.record()


footstep = st.dictionaries(st.sampled_from([*FOOTSTEP_KEYS, "heading"]),
                           st.one_of(junk, st.floats(-0.5, 0.8), st.sampled_from(["left", "right"])), max_size=7)
good_footstep = st.fixed_dictionaries(
    {"foot": st.sampled_from(["left", "right"]), "x": st.floats(-0.3, 0.6)},
    optional={"y": st.floats(-0.4, 0.4), "z": st.floats(0.0, 0.2), "yaw": st.floats(-math.pi, math.pi),
              "single_support": st.sampled_from([0.4, 0.6, 0.8]), "double_support": st.sampled_from([0.1, 0.2])})


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["paper_biped", "talos"]), st.lists(st.one_of(footstep, good_footstep), min_size=0, max_size=4))
def test_any_footstep_list_is_a_feasible_walk_or_a_walkgen_error(robot, steps):
    walk = _only_walkgen_errors(lambda: WalkDescription.from_mapping({"robot": robot, "footstep": steps}))
    if walk is not None:
        _only_walkgen_errors(lambda: _feasible(walk))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(good_footstep, min_size=1, max_size=3))
def test_footsteps_given_directly_are_checked_as_a_files_are(steps):
    _only_walkgen_errors(lambda: _feasible(WalkDescription(robot="talos", footsteps=steps)))


@pytest.fixture(scope="module")
def g1_text():
    from walkgen.models.registry import builtin_files

    return builtin_files()["g1"].read_text()


WITH_FIXTURES = [HealthCheck.too_slow, HealthCheck.function_scoped_fixture]


@settings(max_examples=15, deadline=None, suppress_health_check=WITH_FIXTURES)
@given(data=st.data())
def test_any_robot_file_loads_or_is_a_walkgen_error(g1_text, tmp_path_factory, data):
    from walkgen.models.registry import load_robot

    lines = [ln for ln in g1_text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    k = data.draw(st.integers(0, len(lines) - 1))
    how = data.draw(st.sampled_from(["drop", "value", "key"]))
    line = lines[k]
    if how == "drop":
        lines.pop(k)
    elif "=" in line:
        key = line.split("=")[0].strip()
        new = data.draw(st.sampled_from(['"x"', "-1", "0", "1e9", "[]", "{}", "true", '"left_knee_joint"', "nan"]))
        lines[k] = f"{key if how == 'value' else key + '_x'} = {new}"
    path = tmp_path_factory.mktemp("robot") / "my_g1.toml"
    path.write_text("\n".join(lines).replace('name = "g1"', 'name = "my_g1"') + "\n")
    _only_walkgen_errors(lambda: load_robot(str(path)))


@pytest.fixture(scope="module")
def short_plan(tmp_path_factory):
    from walkgen.planner import plan_walk

    out = tmp_path_factory.mktemp("short")
    plan_walk(WalkDescription(steps=2), "bvp").write(out)
    return out / "plan.csv"


toml_value = st.sampled_from(["1", "-1", "0", "0.0015", "0.05", "1e9", '"forward"', '"left"', '"x"', "true",
                              "[true]", "[false, true]", "[]", "[0, 2]", '["forward", "backward"]', "{}",
                              '"mid_single_support"', '"trunk"', "nan", "inf"])


@settings(max_examples=40, deadline=None, suppress_health_check=WITH_FIXTURES)
@given(data=st.data())
def test_any_sweep_file_loads_or_is_a_walkgen_error(short_plan, tmp_path_factory, data):
    from walkgen.validation.perturbations import KINDS
    from walkgen.validation.sweep import load_sweep

    top = data.draw(st.dictionaries(st.sampled_from(["seed", "stabilizer", "plans", "sensor_noise_scales", "junk"]),
                                    toml_value, max_size=3))
    text = "".join(f"{k} = {v}\n" for k, v in top.items() if k != "plans")
    text += f'plans = ["{short_plan}"]\n' if "plans" not in top else f"plans = {top['plans']}\n"
    if data.draw(st.booleans()):
        gains = data.draw(st.dictionaries(st.sampled_from(["dcm", "step_limit", "com_leak", "x"]), toml_value,
                                          max_size=2))
        text += "[stabilizer_gains]\n" + "".join(f"{k} = {v}\n" for k, v in gains.items())
    for _ in range(data.draw(st.integers(0, 2))):
        kind = data.draw(st.sampled_from([*KINDS, "shove"]))
        params = list(KINDS[kind].parameters if kind in KINDS else {"impulse": None}) + ["junk"]
        text += f"[[{kind}]]\n" + "".join(f"{k} = {v}\n" for k, v in data.draw(
            st.dictionaries(st.sampled_from(params), toml_value, max_size=4)).items())
    path = tmp_path_factory.mktemp("sweep") / "sweep.toml"
    path.write_text(text)
    _only_walkgen_errors(lambda: load_sweep(path))


option_key = st.sampled_from(["feedforward", "kp", "kd", "settle", "timestep", "armature", "contact", "robot",
                              "contact_height", "fall_drop", "fall_pitch", "fall_roll", "after_fall", "cop_window",
                              "stabilizer", "torque_limits", "replan", "replan_budget", "replan_state", "commands",
                              "kpp"])


@FAST
@given(st.dictionaries(option_key, st.one_of(value, st.dictionaries(st.sampled_from(["dcm", "step_limit", "x"]),
                                                                     value, max_size=2)), max_size=3))
def test_any_replay_keywords_are_options_or_a_walkgen_error(tmp_path_factory, kwargs):
    """walkgen.validate(PLAN, **kwargs): the options are checked before the plan is read (a plan
    that does not exist: a PlanFileError when they are good), and resolved for the robot as the
    replay would."""
    from walkgen.models.registry import load_robot
    from walkgen.validation import ReplayOptions

    _only_walkgen_errors(lambda: walkgen.validate("no/such/plan.csv", **kwargs))
    opts = _only_walkgen_errors(lambda: ReplayOptions(**{k: v for k, v in kwargs.items() if k != "kpp"}))
    if opts is not None:
        _only_walkgen_errors(lambda: opts.resolved(load_robot("paper_biped")))


perturbation_key = st.sampled_from(["kind", "impulse", "direction", "phase", "step", "duration", "scale", "mu",
                                     "height", "x", "group", "junk"])
perturbation_value = st.one_of(value, st.sampled_from(["push", "sensor_noise", "friction", "bump", "forward",
                                                       "mid_single_support", "legs"]))


@FAST
@given(st.lists(st.one_of(value, st.dictionaries(perturbation_key, perturbation_value, max_size=4)), max_size=2),
       st.one_of(st.integers(-3, 3), junk),
       st.lists(st.text(alphabet="push:sensor_noise=,.0123456789-impulsedirectionforwardstep", max_size=40),
                max_size=2))
@example([{"kind": ["push"]}], 0, [])
@example([{1: 2, "kind": "push"}], 0, [])
def test_any_perturbations_of_one_replay_are_taken_or_a_walkgen_error(perturbations, seed, flags):
    """walkgen.validate(PLAN, perturbations=..., seed=...) and --perturb texts: each is a
    perturbation or a WalkgenError, before the plan is read (a plan that does not exist: a
    PlanFileError when they are good)."""
    from walkgen.cli import _perturbation

    _only_walkgen_errors(lambda: walkgen.validate("no/such/plan.csv", perturbations=perturbations, seed=seed))
    for text in flags:
        _only_walkgen_errors(lambda text=text: _perturbation(text))


@settings(max_examples=40, deadline=None, suppress_health_check=WITH_FIXTURES)
@given(st.one_of(st.integers(-(2**63), 2**63 - 1), st.integers(-5, 5).map(np.int64),
                 junk.filter(lambda v: v is not None)))  # None: no seed given
@example(-1)
@example(np.int64(3))
def test_a_seed_means_the_same_through_every_door(short_plan, tmp_path_factory, capsys, seed):
    """A seed is a whole number >= 0 (an int or a numpy integer) for walkgen.validate, `walkgen
    validate --seed` and a sweep file alike: accepted by all three (their next error is the missing
    plan, or none) or refused by each as "seed must be a non-negative whole number" (a negative one
    was numpy's traceback on the command line, a ValueError through the API)."""
    from walkgen.cli import main
    from walkgen.errors import PlanFileError
    from walkgen.validation.sweep import load_sweep

    good = isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0
    noise = [{"kind": "sensor_noise", "scale": 1}]
    with pytest.raises(WalkgenError) as api:
        walkgen.validate("no/such/plan.csv", stabilizer=True, perturbations=noise, seed=seed)
    refused = "seed must be a non-negative whole number" in str(api.value)
    assert isinstance(api.value, PlanFileError) if good else refused
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):  # what a flag and TOML can hold
        assert main(["validate", "no/such/plan.csv", "--stabilizer", "--perturb", "sensor_noise:scale=1",
                     "--seed", str(seed)]) == 2
        err = capsys.readouterr().err
        assert ("--seed must be a non-negative whole number" in err) is not good and "Traceback" not in err
        path = tmp_path_factory.mktemp("seed") / "sweep.toml"
        path.write_text(f'seed = {int(seed)}\nplans = ["{short_plan}"]\nstabilizer = true\n'
                        f'sensor_noise_scales = [0, 1]\n')
        if good:
            assert {t.seed for t in load_sweep(path).trials} == {int(seed)}
        else:
            with pytest.raises(WalkgenError, match="seed must be a non-negative whole number"):
                load_sweep(path)


@FAST
@given(st.dictionaries(walk_key.filter(lambda k: k not in ("walk", "footsteps")), value, max_size=4))
def test_any_plan_keywords_are_a_walk_or_a_walkgen_error(kwargs):
    _only_walkgen_errors(lambda: walkgen.walk_description(None, **kwargs))


ROBOT_FILE_TAIL = """
[legs]
sole_length = 0.1
sole_width = 0.05

[legs.left]
sole_link = "{left}"
sole_offset = [0.0, 0.0, 0.0]
hip = "{lhip}"
knee = "{lknee}"
ankle = "{lankle}"

[legs.right]
sole_link = "{right}"
sole_offset = [0.0, 0.0, 0.0]
hip = "{rhip}"
knee = "{rknee}"
ankle = "{rankle}"
""" + REPLAY_ALL_JOINTS

NOT_BIPEDS = {
    "ur5": ('base_link = "base_link"\n[urdf]\npackage = "ur_description"\nfile = "urdf/ur5_robot.urdf"\n'
            '[posture]\nangles = { shoulder_lift_joint = 0.0 }\n',
            dict(left="wrist_3_link", lhip="shoulder_link", lknee="forearm_link", lankle="wrist_1_link",
                 right="ee_link", rhip="upper_arm_link", rknee="forearm_link", rankle="wrist_2_link"),
            "the left and right soles hang from the same joints (shoulder_pan_joint"),
    "solo12": ('base_link = "base_link"\n[urdf]\npackage = "solo_description"\nfile = "robots/solo12.urdf"\n'
               '[posture]\nangles = { FL_KFE = 0.0 }\n',
               dict(left="FL_FOOT", lhip="FL_UPPER_LEG", lknee="FL_LOWER_LEG", lankle="FL_FOOT",
                    right="FR_FOOT", rhip="FR_UPPER_LEG", rknee="FR_LOWER_LEG", rankle="FR_FOOT"),
               "the left leg has 3 joints between the base and its sole (FL_HAA, FL_HFE, FL_KFE)"),
}


@pytest.mark.parametrize("name", NOT_BIPEDS)
def test_an_arm_or_a_quadruped_is_refused_in_terms_of_its_robot_file(tmp_path, capsys, name):
    """example-robot-data's ur5 arm and solo12 quadruped described as bipeds: exit 2 naming the
    robot file and what is missing, from `robot check`, `plan` and the API (a ValueError
    traceback before)."""
    from walkgen.cli import main
    from walkgen.errors import RobotFileError

    head, legs, cause = NOT_BIPEDS[name]
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\n' + head + ROBOT_FILE_TAIL.format(**legs))
    for argv in (["robot", "check", str(path)], ["plan", "--robot", str(path), "-q", "-o", str(tmp_path / "o")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"robot file {str(path)!r}: {cause}" in err and "two legs" in err and "Traceback" not in err
    with pytest.raises(RobotFileError, match="is this a robot with two legs"):
        walkgen.plan(robot=str(path))
    assert not (tmp_path / "o").exists()


def test_a_keyword_of_the_wrong_type_is_named():
    with pytest.raises(WalkgenError, match="replay option 'kp' must be a number or None, got 'x'"):
        walkgen.validate("no/such/plan.csv", kp="x")
    with pytest.raises(WalkgenError, match="unknown replay option 'bogus'; the options are after_fall, .* stabilizer"):
        walkgen.validate("no/such/plan.csv", bogus=1)  # (it was Python's TypeError text, naming no option)


def test_a_number_is_finite_of_its_kinds_and_no_bool():
    """walkgen.inputs.finite_number, the check of every number a user gives: an int too large for a
    float (which a dict or a call can hold) is not finite; math.isfinite raised OverflowError on it."""
    import numpy as np

    from walkgen.inputs import finite_number

    assert finite_number(1) and finite_number(-2.5) and finite_number(10**300)
    for bad in (10**400, -(10**400), float("inf"), float("nan"), True, "1", None, [1.0]):
        assert not finite_number(bad), bad
    assert not finite_number(np.int64(3)) and finite_number(np.int64(3), (int, float, np.integer))


@pytest.mark.parametrize("keyword, value", [("timestep", float("inf")), ("cop_window", float("inf")),
                                            ("after_fall", float("inf")), ("timestep", 10**400), ("kp", 10**400),
                                            ("settle", 10**400), ("armature", float("inf"))])
def test_replay_options_a_replay_cannot_count_are_refused_before_the_plan_is_read(keyword, value):
    """A time the replay counts in simulation steps, or a gain it turns into a float, that is not a
    finite number: a ConfigError naming the option (an infinite timestep divided by zero, an infinite
    CoP window or an int past the floats overflowed), before the plan is read."""
    with pytest.raises(WalkgenError, match=f"replay option '{keyword}' must be"):
        walkgen.validate("no/such/plan.csv", **{keyword: value})
    with pytest.raises(WalkgenError, match="replay option 'replan_budget' must be a non-negative number"):
        walkgen.validate("no/such/plan.csv", stabilizer=True, replan=True, replan_budget=10**400)


def test_an_int_past_the_floats_is_refused_through_every_walk_door():
    """A phase of 10**400 s: a mapping's key is refused as not a finite number, a WalkDescription
    built directly as not a whole number of sample periods (the count of periods overflowed)."""
    from walkgen.errors import ConfigError

    with pytest.raises(ConfigError, match="key 'single_support' must be a finite number"):
        WalkDescription.from_mapping({"single_support": 10**400})
    with pytest.raises(ConfigError, match="'single_support' = .* is not a whole number of sample periods"):
        WalkDescription(single_support=10**400)
    with pytest.raises(ConfigError, match="must be a finite number"):
        walkgen.walk_description(None, single_support=10**400)


def test_inputs_that_cannot_mean_what_they_say_are_refused_with_their_cause(default_plan):
    """A footstep thousands of kilometres away (its numbers overflowed the gait and the message printed
    a 300-digit x), a replan's latency past the plan's end (accepted), perturbations given as one
    mapping instead of a list (refused as "not 'kind'", the mapping's first key)."""
    plan, _ = default_plan
    with pytest.raises(WalkgenError, match=r"footstep 1: x = 1e\+308 m is more than 10000 m from where the walk"):
        walkgen.plan({"robot": "talos", "footstep": [{"foot": "left", "x": 1e308}]})
    with pytest.raises(WalkgenError, match=r"latency 5 s takes the new plan.s effect to t = 7.000 s, past"):
        walkgen.replan(plan, 2.0, latency=5.0)
    with pytest.raises(WalkgenError, match="perturbations is a list of perturbations .* got one dict: put it in a"):
        walkgen.validate(plan, perturbations={"kind": "push", "impulse": 5, "direction": "forward", "step": 2})
