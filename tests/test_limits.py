"""A robot's limits: drives saturate at their effort limits in the replay, the plan's feed-forward
is reported against them, and a plan beyond a joint's limits is refused."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from walkgen.errors import ConfigError, JointLimitError
from walkgen.models import load_robot
from walkgen.planner.effort import feedforward_torques
from walkgen.validation import ReplayOptions, validate_plan_table
from walkgen.validation.api import effort_limits_in_force
from walkgen.validation.reference import build_reference
from walkgen.validation.result import SATURATION_LIMIT
from walkgen.validation.robots import replay_robot, replay_robot_for

ROMEO = Path(__file__).resolve().parent / "robots" / "romeo.toml"


def _with_effort(robot, **effort):
    """``robot`` with the effort limit of its gain groups ``effort`` (group name -> N m) changed."""
    groups = tuple(dataclasses.replace(g, effort=effort.get(g.name, g.effort)) for g in robot.replay.groups)
    return dataclasses.replace(robot, replay=dataclasses.replace(robot.replay, groups=groups))


@pytest.mark.parametrize("fixture", ["default_plan", "talos_plan"])
def test_the_plans_feedforward_is_the_replays(fixture, request):
    """plan.json's feed-forward (Pinocchio's inverse dynamics with the planned ground reaction) is
    the torque the replay feeds forward (MuJoCo's, from plan.csv alone), to the file's digits."""
    plan, path = request.getfixturevalue(fixture)
    table = plan.to_table()
    rr = replay_robot_for(table)
    opts = ReplayOptions().resolved(rr.robot)
    ref = build_reference(table, rr, rr.load_model(opts.contact, 0.001, opts.armature), opts.contact_height)
    ff = feedforward_torques(rr.robot, plan.q, plan.v, plan.a, plan.zmp, (), opts.armature)
    scale = np.max(np.abs(ref.tau_ff))
    assert np.max(np.abs(ff - ref.tau_ff)) < 1e-8 * scale
    effort = json.loads(path.with_name("plan.json").read_text())["feedforward_effort"]
    peak = np.max(np.abs(ref.tau_ff), axis=0)
    for j, p, e in zip(rr.actuated, peak, rr.effort_limits):
        assert effort["peak_Nm"][j] == pytest.approx(p, rel=1e-6, abs=1e-9)
        assert effort["peak_over_limit_x"][j] == pytest.approx(p / e, rel=1e-6, abs=1e-9)
    assert effort["joints_over_limit"] == []
    assert 0.5 < max(effort["peak_over_limit_x"].values()) < 0.8  # paper biped 0.74 (hip), Talos 0.54


@pytest.mark.parametrize("name", ["paper_biped", "talos"])
def test_the_replays_actuators_saturate_at_the_effort_limits(name):
    """Every actuator with a limit saturates there by default: a command far beyond it gives the
    limit. torque_limits=False lifts them; True refuses a robot with an unlimited joint."""
    rr = replay_robot(load_robot(name))
    opts = ReplayOptions().resolved(rr.robot)
    limits = effort_limits_in_force(rr, None)
    assert list(limits) == list(rr.actuated)  # every drive of both robots has a limit
    if name == "paper_biped":
        assert limits == {f"{s}_{j}": e for s in "lr" for j, e in (("hip", 150.0), ("knee", 200.0),
                                                                    ("ankle", 50.0))}
    for torque_limits, expected in ((None, np.array(list(limits.values()))), (False, None)):
        m = rr.load_model(opts.contact, 0.001, opts.armature,
                          effort_limits=effort_limits_in_force(rr, torque_limits))
        d = mujoco.MjData(m)
        act = rr.actuator_ids(m)
        d.ctrl[act] = 1e5
        mujoco.mj_forward(m, d)
        if expected is None:
            assert np.all(m.actuator_forcelimited[act] == 0) and np.all(d.actuator_force[act] > 1e3)
        else:
            np.testing.assert_allclose(d.actuator_force[act], expected)
    unlimited = _with_effort(rr.robot, **{rr.robot.replay.groups[0].name: float("inf")})
    with pytest.raises(ConfigError, match="no effort limit for"):
        effort_limits_in_force(replay_robot(unlimited), True)
    assert len(effort_limits_in_force(replay_robot(unlimited), None)) < len(rr.actuated)


def test_a_drive_at_its_limit_is_in_the_verdict(default_plan):
    """The paper walk with its hip drives weakened: at 100 N m (the plan's feed-forward asks 110)
    the hips saturate briefly, the verdict says where, validation.json how long; at 80 N m long
    enough to be off the plan. Unlimited, nothing saturates."""
    plan, _ = default_plan
    table = plan.to_table()
    said = []
    weak = validate_plan_table(table, ReplayOptions(robot=_with_effort(load_robot(), hip=100.0)), said.append)
    assert any(s.startswith("warning: the plan's feed-forward torque exceeds the effort limit of l_hip (1.10x)")
               for s in said[:2])  # flagged before the replay
    m = weak.metrics
    assert set(m["saturation_s"]) <= {"l_hip", "r_hip"} and 0 < m["saturation_max_s"] <= SATURATION_LIMIT
    assert max(m["peak_torque_Nm"]["l_hip"], m["peak_torque_Nm"]["r_hip"]) == pytest.approx(100.0, rel=1e-9)
    assert weak.followed_plan and weak.verdict.startswith("walked, but saturated: l_hip for 0.0")
    assert m["feedforward_over_effort_limit_x"]["l_hip"] == pytest.approx(1.10, abs=0.01)
    assert weak.to_json()["saturation"] == weak.saturation_note
    # a few control steps read in ms; past the first five joints the verdict counts the rest
    from dataclasses import replace

    times = {f"j{i}": 0.5 - 0.1 * i for i in range(5)} | {"brief": 0.003, "blip": 0.001}
    many = replace(weak, metrics={**m, "saturation_s": times, "saturation_start_s": dict.fromkeys(times, 2.0)})
    assert many.saturation_note == ("j0 for 0.50 s from t = 2.00 s; j1 for 0.40 s from t = 2.00 s; j2 for 0.30 s "
                                    "from t = 2.00 s; j3 for 0.20 s from t = 2.00 s; j4 for 0.10 s from t = 2.00 s; "
                                    "and 2 more joints (validation.json)")
    few = replace(weak, metrics={**m, "saturation_s": {"brief": 0.003}, "saturation_start_s": {"brief": 1.0}})
    assert few.saturation_note == "brief for 3 ms from t = 1.00 s"
    weaker = validate_plan_table(table, ReplayOptions(robot=_with_effort(load_robot(), hip=80.0)))
    assert weaker.walked and not weaker.followed_plan
    assert weaker.metrics["saturation_max_s"] > SATURATION_LIMIT
    assert "saturated: l_hip for" in weaker.tracking_issue
    free = validate_plan_table(table, ReplayOptions(robot=_with_effort(load_robot(), hip=80.0), torque_limits=False))
    assert free.metrics["saturation_s"] == {} and free.metrics["peak_torque_over_effort_limit_max_x"] > 1.2
    assert free.options["effort_limits_Nm"] == {} and free.verdict == "walked"


def test_a_plan_whose_feedforward_exceeds_a_limit_is_flagged_at_plan_time():
    from walkgen.planner import WalkDescription, plan_walk

    said = []
    plan = plan_walk(WalkDescription(steps=2), robot=_with_effort(load_robot(), hip=90.0, knee=40.0),
                     progress=said.append)
    effort = plan.meta["feedforward_effort"]
    assert effort["joints_over_limit"] == ["l_hip", "l_knee", "r_hip", "r_knee"]
    assert effort["peak_over_limit_x"]["l_knee"] == pytest.approx(effort["peak_Nm"]["l_knee"] / 40.0)
    assert said[-1].startswith("warning: the plan's feed-forward torque exceeds the effort limit of l_hip (1.")


def test_the_cli_replays_with_limits_and_without(default_plan, tmp_path, capsys):
    from walkgen.cli import main

    _, path = default_plan
    assert main(["validate", str(path), "-o", str(tmp_path / "a"), "-q"]) == 0
    doc = json.loads((tmp_path / "a" / "validation.json").read_text())
    assert doc["options"]["effort_limits_Nm"]["l_hip"] == 150.0 and doc["saturation"] is None
    assert "none (6 actuators limited" in capsys.readouterr().out
    assert main(["validate", str(path), "-o", str(tmp_path / "b"), "-q", "--no-torque-limits"]) == 0
    doc = json.loads((tmp_path / "b" / "validation.json").read_text())
    assert doc["options"]["torque_limits"] is False and doc["options"]["effort_limits_Nm"] == {}
    assert "off (unlimited actuators)" in capsys.readouterr().out


@pytest.mark.xdist_group("romeo")
def test_a_plan_beyond_a_joint_limit_is_refused(tmp_path, capsys, romeo_plan):
    """Romeo at a 0.84 m base: the stance ankle goes 0.05 rad past its limit; the plan is refused,
    exit 2, one line naming the joint, the time and the amount, no file written. At its file's
    0.86 m it plans, with every joint inside its limits."""
    from walkgen.cli import main
    from walkgen.planner import WalkDescription, plan_walk

    with pytest.raises(JointLimitError) as info:
        plan_walk(WalkDescription(robot=str(ROMEO), steps=3, base_height=0.84))
    e = info.value
    assert e.joint in ("LAnklePitch", "RAnklePitch") and e.excess == pytest.approx(0.06, abs=0.005)
    assert f"t = {e.time:.2f} s" in str(e) and "lower limit -0.524 rad" in str(e)
    out, planned = romeo_plan  # walkgen plan --robot ROMEO --steps 3
    assert planned.returncode == 0, planned.stderr
    assert json.loads((out / "plan.json").read_text())["joints_beyond_limits"] == {}
    walk = tmp_path / "low.toml"
    walk.write_text(f'robot = "{ROMEO}"\nsteps = 3\nbase_height = 0.84\n')
    assert main(["plan", str(walk), "-o", str(tmp_path / "low"), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "AnklePitch' beyond its limit by 0.06" in err and "Traceback" not in err
    assert not (tmp_path / "low" / "plan.csv").exists()


def test_joint_speeds_beyond_the_urdf_velocity_limit_are_refused(talos_plan):
    """The check on Talos's plan: a knee made 10 % faster than its URDF velocity limit at one
    sample is named with that sample's time; a held joint at its position limit (the grippers at
    half_sitting) is not refused, a planned one that close is."""
    from walkgen.planner.feasibility import JOINT_LIMIT_MARGIN, check_joint_limits

    plan, _ = talos_plan
    robot = load_robot("talos")
    check_joint_limits(robot, plan.t, plan.q, plan.v)  # the plan itself is inside every limit
    model = robot.model
    knee = model.joints[model.getJointId("leg_left_4_joint")]
    v = plan.v.copy()
    v[700, knee.idx_v] = -1.1 * model.velocityLimit[knee.idx_v]
    with pytest.raises(JointLimitError, match=rf"leg_left_4_joint.*t = {plan.t[700]:.2f} s.*velocity limit 7.00"):
        check_joint_limits(robot, plan.t, plan.q, v)
    q = plan.q.copy()
    q[300, knee.idx_q] = model.lowerPositionLimit[knee.idx_q] + JOINT_LIMIT_MARGIN / 2
    with pytest.raises(JointLimitError, match=r"leg_left_4_joint.*by 0.005.*lower limit"):
        check_joint_limits(robot, plan.t, q, plan.v)


# ---------------------------------------------------------------------- touchdowns
def test_a_swing_foot_that_takes_weight_before_its_touchdown_is_off_the_plan():
    """The paper walk's touchdowns are early by at most 15 ms, lightly (the replay lowers the robot
    by the soft contact's static penetration, 0.05 mm, and the plan sets the foot down with zero
    speed: its last 0.05 mm take that long); the foot carries weight for one or two samples only.
    A 3 mm bump the plan does not know under footstep 1: the foot lands on it 40 ms early and takes
    83 % of the weight before its planned touchdown. The CoP stays within its 20 mm RMS; the
    touchdown rule alone sees the run is off the plan."""
    from walkgen.planner import WalkDescription, plan_walk
    from walkgen.validation.metrics import SWING_LOAD
    from walkgen.validation.perturbations import Perturbation
    from walkgen.validation.result import SCUFF_LIMIT

    table = plan_walk(WalkDescription(steps=2)).to_table()
    nominal = validate_plan_table(table)
    steps = nominal.metrics["touchdowns"]
    assert [d["foot"] for d in steps] == ["left", "right"]
    # the plan's touchdowns at 1.80 and 2.60 s: its soles are within 10 um of the floor from 10 ms before
    assert [d["planned_s"] for d in steps] == pytest.approx([1.79, 2.59], abs=1e-9)
    assert all(-0.02 <= d["timing_s"] <= 0.0 and d["loaded_before_s"] <= 0.01 for d in steps)
    assert nominal.followed_plan
    bumped = validate_plan_table(table, perturbations=[Perturbation.make("bump", height=0.003, step=1)])
    first = bumped.metrics["touchdowns"][0]
    assert first["timing_s"] <= -0.03 and first["loaded_before_s"] > SCUFF_LIMIT
    assert first["peak_load_x"] > 10 * SWING_LOAD
    assert bumped.metrics["cop_rms_error_m"] < 0.02
    assert not bumped.followed_plan
    assert "the left swing foot carried more than 5% of the weight for 30 ms before its planned touchdown at " \
           "t = 1.79 s" in bumped.verdict


def test_torque_limits_is_refused_unless_true_false_or_none(default_plan):
    import walkgen

    plan, _ = default_plan
    with pytest.raises(ConfigError, match="'torque_limits' must be true, false or None"):
        walkgen.validate(plan, torque_limits="off")
