"""Every input a user can give gives success or a WalkgenError naming the cause (issue 19), for the
doors tests/test_inputs_property.py does not fuzz: walkgen.replan's arguments, pushed_state,
walkgen.plan's footsteps, commands, method, horizon and progress, walkgen.validate's options on a
real plan and walkgen.read_plan on any CSV text. Numpy's warnings are errors here (a ComplexWarning
was how a complex state got through). Nothing replays a walk: the doors that lead to a solve or a
replay are stopped where the long work starts (``_Reached``, raised by the progress callback at
the solve's first Newton step or the replay's start: the doors' own hook, no part replaced), and a
replan of the paper biped's default plan, which the checks let through now and then, takes tens of
milliseconds."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from helpers import JUNK
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

import walkgen
from walkgen.errors import WalkgenError
from walkgen.inputs import finite_number
from walkgen.planner import Footstep
from walkgen.planner.walk import FOOTSTEP_KEYS

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
WITH_FIXTURES = settings(max_examples=40, deadline=None,
                         suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


class _Reached(Exception):
    """The inputs got past every check, to where the solve or the replay starts."""


def _only_walkgen_errors(call):
    """``call()``'s value, or None for a WalkgenError with a message; numpy's warnings are errors."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            out = call()
        except WalkgenError as exc:
            assert str(exc), "an error without a message"
            event(type(exc).__name__)
            return None
        except _Reached:
            event("past the checks")
            return None
    event("success")
    return out


#: numbers of every kind a call can be given: numpy's scalars and 0-d arrays, complex, fractions,
#: an array where one number is expected
numpy_number = st.one_of(st.floats(-3, 3).map(np.float64), st.floats(-3, 3, width=32).map(np.float32),
                         st.integers(-3, 3).map(np.int64), st.sampled_from([np.float64("nan"), np.float64("inf")]),
                         st.floats(-3, 3).map(np.array), st.just(np.array([0.1, 0.2])), st.just(np.bool_(True)))
odd_number = st.one_of(st.complex_numbers(max_magnitude=3), st.fractions(max_denominator=10), st.just(-(10**400)),
                       st.just(1e308), st.just(-0.0), st.just(5e-324))
junk = st.one_of(JUNK, numpy_number, odd_number)


@pytest.fixture(scope="module")
def plan():
    """The paper biped's default plan (planar, 5.4 s at 5 ms)."""
    return walkgen.plan()


# ------------------------------------------------------------------------- walkgen.replan
footstep_value = st.one_of(junk, st.floats(-0.3, 0.8), st.sampled_from(["left", "right", 0.4, 0.6, 0.1, 0.2]))
footstep_key = st.one_of(st.sampled_from([*FOOTSTEP_KEYS, "heading"]), st.integers(0, 2), st.none())
footstep_object = st.builds(Footstep, foot=st.one_of(st.sampled_from(["left", "right"]), junk),
                            x=st.one_of(st.floats(-0.3, 0.8), junk), z=st.one_of(st.just(0.0), junk),
                            yaw=st.one_of(st.just(0.0), junk), single_support=st.one_of(st.none(), junk),
                            double_support=st.one_of(st.none(), junk))
bad_footstep = st.one_of(st.dictionaries(footstep_key, footstep_value, max_size=5), footstep_object, junk)
good_footstep = st.builds(lambda foot, x, z, as_object: (Footstep(foot, x, z=z) if as_object
                                                         else {"foot": foot, "x": x, "z": z}),
                          st.sampled_from(["left", "right"]), st.floats(0.2, 1.2), st.sampled_from([0.0, 0.0, 0.05]),
                          st.booleans())
#: the good values of each argument of walkgen.replan (the first: its default)
REPLAN_GOOD = {
    "t": st.one_of(st.floats(0.5, 4.0), st.sampled_from([1.0, 1.2, 1.5, 2.0, 2.4, 3.0])),
    "state": st.sampled_from([None, "pair", "mapping", "robot_state"]),
    "footsteps": st.one_of(st.none(), st.lists(good_footstep, min_size=1, max_size=3)),
    "horizon": st.sampled_from([None, 1, 2, 3]),
    "settle": st.sampled_from([None, 0.5, 1.0]),
    "latency": st.sampled_from([0.0, 0.05, 0.1]),
    "warm_start": st.booleans(),
    "capture_retries": st.sampled_from([None, 0, 2]),
    "joint_limit_margin": st.sampled_from([None, 0.0, 0.01]),
}
#: what a bad state is made of: the plan's own, cast or cut (or junk)
BAD_STATE = st.one_of(junk, st.tuples(st.sampled_from(["pair", "mapping", "robot_state"]),
                                      st.sampled_from(["complex", "nan", "short", "long", "object", "ints", "huge",
                                                       "bools", "text", "2d", "str", "list"])))


def _state(plan, t, drawn):
    """The state drawn: None, the plan's own at ``t`` in one of the forms a state takes, or
    ``(form, how)``: that state spoilt ``how``; anything else as it is."""
    if isinstance(drawn, str) and drawn in ("pair", "mapping", "robot_state"):
        drawn = (drawn, "as_is")
    if not (isinstance(drawn, tuple) and len(drawn) == 2 and drawn[0] in ("pair", "mapping", "robot_state")):
        return drawn
    kind, how = drawn
    k = int(np.clip(round(float(t) / 0.005), 0, len(plan.t) - 1)) if finite_number(t) and abs(t) < 100 else 400
    q, v = plan.q[k].copy(), plan.v[k].copy()
    q = {"as_is": lambda: q, "complex": lambda: q + 0j, "nan": lambda: np.where(np.arange(q.size) == 2, np.nan, q),
         "short": lambda: q[:-1], "long": lambda: np.append(q, 0.0), "object": lambda: q.astype(object),
         "ints": lambda: q.astype(int), "huge": lambda: [10**400] * q.size, "bools": lambda: q > 0,
         "text": lambda: q.astype(str), "2d": lambda: q[None, :], "str": lambda: "q", "list": lambda: q.tolist()}[how]()
    if kind == "pair":
        return (q, v)
    if kind == "mapping":
        return {"q": q, "v": v}
    return walkgen.RobotState(q, v)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(data=st.data(), bad=st.sampled_from([None, *REPLAN_GOOD]))
def test_any_replan_arguments_are_a_plan_or_a_walkgen_error(plan, data, bad):
    """walkgen.replan(plan, t, state, footsteps, horizon=, settle=, latency=, warm_start=,
    capture_retries=, joint_limit_margin=): a Plan or a WalkgenError naming the argument. One
    argument at a time is bad (any value; ``bad``), the others good, so that each gets as far as
    its check; with none bad the replan is solved (tens of milliseconds)."""
    args = {name: data.draw(good, label=name) for name, good in REPLAN_GOOD.items() if name != bad}
    if bad is not None:
        spoilt = {"state": BAD_STATE, "footsteps": st.one_of(junk, st.lists(st.one_of(bad_footstep, good_footstep),
                                                                             min_size=1, max_size=3))}
        args[bad] = data.draw(spoilt.get(bad, junk), label=bad)
    t, state, footsteps = args.pop("t"), args.pop("state"), args.pop("footsteps")
    _replan_or_refused(plan, t, _state(plan, t, state), footsteps, **args)


def _replan_or_refused(plan, t, state, footsteps, **kwargs):
    new = _only_walkgen_errors(lambda: walkgen.replan(plan, t, state, footsteps, **kwargs))
    if new is not None:
        assert new.t[0] >= plan.t[0] and np.all(np.isfinite(new.q))


@pytest.mark.parametrize("state, footsteps", [
    (None, [Footstep("left", 0.3, yaw=np.array([1.0, 2.0]))]),  # yaw == 0.0 of an array: ValueError
    (None, [{"foot": np.array(["left", "right"]), "x": 0.3}]),  # foot in ("left", "right"): ValueError
    (None, [{"foot": "left", "x": 0.3, 1: 2, "zz": 3}]),  # the unknown keys sorted: TypeError
    (("pair", "complex"), None),  # a complex q: numpy's ComplexWarning, its imaginary part dropped
    (("mapping", "text"), None),  # numbers as text: parsed by numpy and accepted
    (("robot_state", "bools"), None),  # bools: taken as 0 and 1
])
def test_the_replans_that_escaped_are_refused(plan, state, footsteps):
    """What the property test above found (a ValueError, a TypeError, a ComplexWarning, text and
    bools taken for numbers), pinned."""
    with pytest.raises(WalkgenError, match="replan: (footstep 1|state q)"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            walkgen.replan(plan, 2.0, _state(plan, 2.0, state), footsteps)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(t=st.one_of(REPLAN_GOOD["t"], junk),
       base_velocity=st.one_of(junk, st.lists(st.one_of(st.floats(-1, 1), junk), min_size=1, max_size=2),
                               st.floats(-1, 1).map(lambda x: np.array([x])),
                               st.sampled_from([np.array([0.1 + 1j]), np.array([True]), np.array(["0.1"]),
                                                np.array([0.1], dtype=object), np.array([[0.1]])])))
@example(t=2.0, base_velocity=np.array([0.1 + 1j]))  # ComplexWarning, the imaginary part dropped
@example(t=2.0, base_velocity=["0.1"])  # numbers as text: parsed by numpy and accepted
def test_a_push_of_any_velocity_is_a_state_or_a_walkgen_error(plan, t, base_velocity):
    """pushed_state(plan, t, base_velocity): a RobotState, or a WalkgenError naming the argument."""
    from walkgen.planner.replan import pushed_state

    state = _only_walkgen_errors(lambda: pushed_state(plan, t, base_velocity))
    if state is not None:
        assert np.all(np.isfinite(state.v))


# ------------------------------------------------------------------------- walkgen.plan
command = st.dictionaries(st.one_of(st.sampled_from(["t", "vx", "vy", "wz", "speed"]), st.integers(0, 1)),
                          st.one_of(junk, st.floats(-0.3, 3.0)), max_size=3)
good_command = st.fixed_dictionaries({"vx": st.floats(0.0, 0.2)}, optional={"wz": st.floats(-0.2, 0.2)})
PLAN_GOOD = {
    "robot": st.sampled_from(["paper_biped", "talos"]),
    "walk": st.sampled_from(["footsteps", "commands", "straight"]),
    "method": st.sampled_from(["bvp", "ivp", "preview"]),
    "horizon": st.sampled_from([None, 1, 2]),
    "duration": st.sampled_from([1.0, 2.0]),
}


def _stop_at_long_work(message: str) -> None:
    """A progress callback that stops the call where its long work starts: the solve's first Newton
    step (``newton 0``), a receding horizon's first (``horizon 1``), the replay (``replaying``)."""
    if message.lstrip().startswith(("newton", "horizon", "replaying")):
        raise _Reached


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), bad=st.sampled_from([None, "footsteps", "commands", "duration", "method", "horizon",
                                             "progress", "robot"]))
@example(data=None, bad="method=[]")  # `method in METHODS` of a list: TypeError (unhashable); progress=1
def test_any_plan_arguments_are_a_walk_or_a_walkgen_error(data, bad):
    """walkgen.plan(robot=, footsteps= or commands= and duration=, method=, horizon=, progress=):
    a WalkgenError naming the argument, or a walk that gets to the solver (stopped there). One
    argument at a time is bad, the others good."""
    if bad == "method=[]":
        with pytest.raises(WalkgenError, match="unknown method"):
            walkgen.plan(method=[], progress=_stop_at_long_work)
        for progress in (1, np.array([0.1, 0.2])):  # not callable: TypeError; no truth value: ValueError
            with pytest.raises(WalkgenError, match="progress is a function"):
                walkgen.plan(progress=progress)
        return
    good = {name: data.draw(s, label=name) for name, s in PLAN_GOOD.items()}
    kwargs = {k: good[k] for k in ("robot", "method", "horizon")}
    kwargs["progress"] = _stop_at_long_work  # (a bad progress below replaces it)
    if good["walk"] == "footsteps" or bad == "footsteps":
        kwargs["footsteps"] = data.draw(st.lists(good_footstep, min_size=1, max_size=3), label="footsteps")
    elif good["walk"] == "commands" or bad in ("commands", "duration"):
        kwargs["commands"] = data.draw(st.lists(good_command, min_size=1, max_size=2), label="commands")
        kwargs["duration"] = good["duration"]
    if bad == "footsteps":
        kwargs["footsteps"] = data.draw(st.one_of(junk, st.lists(st.one_of(bad_footstep, good_footstep), min_size=1,
                                                                 max_size=3)), label="bad footsteps")
    elif bad == "commands":
        kwargs["commands"] = data.draw(st.one_of(junk, command, st.lists(st.one_of(command, junk, good_command),
                                                                         min_size=1, max_size=2)),
                                       label="bad commands")
    elif bad is not None:
        kwargs[bad] = data.draw(junk, label=bad)
    _only_walkgen_errors(lambda: walkgen.plan(**kwargs))


# ------------------------------------------------------------------------- walkgen.validate
#: good values of each replay option for the paper biped's plan
VALIDATE_GOOD = {
    "feedforward": st.booleans(), "kp": st.sampled_from([None, 100.0, 2000]), "kd": st.sampled_from([None, 5.0]),
    "settle": st.sampled_from([None, 0.0, 0.5]), "timestep": st.sampled_from([0.001, 0.0005, 0.005]),
    "armature": st.sampled_from([None, 0.0, 0.01]), "robot": st.sampled_from([None, "paper_biped"]),
    "contact_height": st.sampled_from([1e-5, 1e-3]), "fall_drop": st.sampled_from([0.15, 0.3]),
    "fall_pitch": st.sampled_from([0.5, 1.0]), "after_fall": st.sampled_from([0.0, 0.5]),
    "cop_window": st.sampled_from([0.005, 0.02]),
    "stabilizer": st.sampled_from([None, False, True, {"dcm": 2.0}, {"step_limit": 0.05}]),
    "torque_limits": st.sampled_from([None, True, False]), "replan": st.booleans(),
    "replan_budget": st.sampled_from([None, 0.1, 0.3]), "replan_state": st.sampled_from([None, "estimator",
                                                                                          "simulation"]),
}
perturbation = st.fixed_dictionaries({"kind": st.sampled_from(["push", "sensor_noise", "friction", "bump"])},
                                     optional={"impulse": st.sampled_from([5, 30.0]), "direction": st.just("forward"),
                                               "step": st.sampled_from([1, 2]), "scale": st.sampled_from([0.5, 1]),
                                               "mu": st.sampled_from([0.5, 1.0]), "height": st.just(0.01),
                                               "x": st.just(0.2)})
bad_perturbation = st.dictionaries(st.sampled_from(["kind", "impulse", "direction", "step", "scale", "mu", "height",
                                                    "x", "phase", "duration", "junk"]),
                                   st.one_of(junk, st.sampled_from(["push", "sensor_noise", "friction", "bump",
                                                                    "forward", "mid_single_support", 2, 30.0])),
                                   max_size=4)




@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(data=st.data(), bad=st.sampled_from([None, "options", "perturbations", "seed", "progress", "commands",
                                             "options="]))
@example(data=None, bad="pinned")
def test_any_replay_options_on_a_plan_are_a_replay_or_a_walkgen_error(plan, data, bad):
    """walkgen.validate(plan, **options, perturbations=, seed=, progress=): on a real plan the
    options are checked against its robot and its walk as well; a WalkgenError, or a replay that
    starts (stopped where its reference is built, after the MuJoCo model is made). The options are
    good but for one (``bad``)."""
    if bad == "pinned":  # what escaped: perturbations=1.0 (TypeError, not iterable) or an array (ValueError, its
        # truth value), torque_limits or progress an array (ValueError), options a dict (AttributeError)
        for kwargs, named in (({"perturbations": 1.0}, "perturbations is a list"),
                              ({"perturbations": np.array([0.1, 0.2])}, "perturbations is a list"),
                              ({"torque_limits": np.array([0.1, 0.2])}, "'torque_limits' must be true, false"),
                              ({"progress": np.array([0.1, 0.2])}, "progress is a function"),
                              ({"progress": 1}, "progress is a function"),
                              ({"options": {"kp": 1}}, "options is a ReplayOptions"),
                              ({"stabilizer": True, "replan": True, "replan_state": np.array(["a", "b"])},
                               "'replan_state' must be")):
            with pytest.raises(WalkgenError, match=named):
                walkgen.validate(plan, **{"progress": _stop_at_long_work, **kwargs})
        return
    keys = data.draw(st.lists(st.sampled_from(sorted(VALIDATE_GOOD)), max_size=4, unique=True), label="keys")
    kwargs = {k: data.draw(VALIDATE_GOOD[k], label=k) for k in keys}
    kwargs["perturbations"] = data.draw(st.lists(perturbation, max_size=2), label="perturbations")
    kwargs["seed"] = data.draw(st.sampled_from([None, 0, 3]), label="seed")
    kwargs["progress"] = _stop_at_long_work  # (a bad progress below replaces it)
    if bad == "options":
        key = data.draw(st.sampled_from(sorted(VALIDATE_GOOD)), label="bad option")
        kwargs[key] = data.draw(st.one_of(junk, st.dictionaries(st.sampled_from(["dcm", "step_limit", "x"]), junk,
                                                                max_size=2)), label=key)
    elif bad == "perturbations":
        kwargs[bad] = data.draw(st.one_of(junk, st.lists(st.one_of(bad_perturbation, perturbation, junk), min_size=1,
                                                         max_size=2)), label=bad)
    elif bad == "commands":
        kwargs[bad] = data.draw(st.one_of(junk, st.lists(st.one_of(command, good_command), max_size=2)), label=bad)
    elif bad == "options=":
        kwargs["options"] = data.draw(st.one_of(junk, st.builds(walkgen.ReplayOptions)), label=bad)
    elif bad is not None:
        kwargs[bad] = data.draw(junk, label=bad)
    _only_walkgen_errors(lambda: walkgen.validate(plan, **kwargs))


# ------------------------------------------------------------------------- walkgen.read_plan
cell = st.one_of(st.floats(-2, 2).map(lambda x: f"{x:.4f}"), st.sampled_from(["", " ", "nan", "inf", "-inf", "1e999",
                                                                           "x", '"1"', "1,2", "0x10", "1_0",
                                                                           "\ufeff", "1e-400", "True", "--1"]),
                 st.text(max_size=4))
column = st.sampled_from(["t", "T", " t", "base_x", "base_z", "base_pitch", "zmp_x", "zmp_ref_x", "left_contact",
                          "com_x", "q1", "", "#t", "t;x", '"t"'])


@WITH_FIXTURES
@given(header=st.lists(column, min_size=0, max_size=5), rows=st.lists(st.lists(cell, max_size=6), max_size=6),
       times=st.booleans(), ending=st.sampled_from(["\n", "\r\n", "\r", ""]))
def test_any_csv_text_is_a_plan_table_or_a_walkgen_error(tmp_path_factory, header, rows, times, ending):
    """walkgen.read_plan on a plan.csv of any header and rows (a time column that increases, or
    not): a PlanTable or a PlanFileError naming the file, line and column."""
    if times:
        rows = [[f"{0.005 * i:.3f}", *r] for i, r in enumerate(rows)]
    text = ending.join(",".join(line) for line in [header, *rows]) + ending
    path = tmp_path_factory.mktemp("csv") / "plan.csv"
    path.write_text(text, newline="")
    table = _only_walkgen_errors(lambda: walkgen.read_plan(path))
    if table is not None:
        assert np.all(np.isfinite(table.t)) and len(table.t) >= 3
        assert math.isfinite(table.dt) and table.dt > 0



@pytest.mark.parametrize("call, named", [
    (lambda plan: walkgen.validate(plan, stabilizer=True, replan=True, commands="\x00"), "command file '\\\\x00'"),
    (lambda plan: walkgen.plan("a\x00.toml"), "walk description 'a\\\\x00.toml'"),
    (lambda plan: walkgen.plan(robot="a\x00.toml"), "robot file 'a\\\\x00.toml'"),
    (lambda plan: walkgen.dataset("a\x00.toml"), "dataset file 'a\\\\x00.toml'"),
    (lambda plan: plan.write("a\x00b"), "cannot write 'a\\\\x00b/plan.csv'"),
])
def test_a_path_with_a_nul_is_refused_by_its_name(plan, call, named):
    """A NUL in a path (found by the replay options' property test, a command file '\\x00'):
    numpy's and the os' ValueError "embedded null byte" escaped from every file the API reads or writes."""
    with pytest.raises(WalkgenError, match=f"{named}.*a path cannot hold a NUL character"):
        call(plan)


def test_an_output_folder_with_a_nul_is_refused_on_the_command_line(tmp_path, capsys):
    """`walkgen plan -o 'a\\x00b'` (main(argv) can be given one): exit 2, one line naming the folder,
    nothing written (the check said it could be written, the first write raised ValueError)."""
    from walkgen.cli import main

    assert main(["plan", "-q", "-o", str(tmp_path / "a\x00b")]) == 2
    err = capsys.readouterr().err
    assert "output folder" in err and "a path cannot hold a NUL character" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and not any(tmp_path.iterdir())
