"""Replanning from a state (walkgen.planner.replan, walkgen.replan): continuity at the junction,
the multibody ZMP exact after it (recomputed by planner/evaluate.py), the unperturbed walk
reproduced, pushed states replanned and brought to rest inside the support polygon, uncapturable
states and bad requests refused."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import JUNK
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import walkgen
from walkgen.errors import NotCapturableError, PlanFileError, ReplanError, WalkgenError
from walkgen.models import load_robot
from walkgen.planner.evaluate import evaluate
from walkgen.planner.replan import RobotState, pushed_state, replan_walk, splice

#: Paper biped, default walk: stand 0-1.0 s, DS 1.0-1.2, SS 1.2-1.8 (left swings), DS 1.8-2.0 ...
PAPER_TIMES = {"standing": 0.5, "single support": 1.5, "double support": 1.9}
#: Talos, default walk: stand 0-1.5 s, DS 1.5-1.7, SS 1.7-2.5 (left swings), DS 2.5-2.7 ...
TALOS_SS = 2.2


@pytest.fixture(scope="session")
def talos():
    return load_robot("talos")


def check_junction(new, state: RobotState, robot, zmp_tol=1e-10):
    """The new plan starts at the state (q exactly, the central-difference velocity to 1e-9), its
    multibody ZMP recomputed from its samples alone equals its desired ZMP after the junction, the
    constraints hold after it, and it ends at rest."""
    assert np.array_equal(new.q[0], state.q)
    assert np.max(np.abs(new.v[0] - state.v)) <= 1e-9
    ev = evaluate(new.to_table(), robot)
    # Row 0 has no sample before it in the file (evaluate mirrors it: rest); every later row is exact.
    assert np.max(np.abs(ev.error[1:])) <= zmp_tol
    assert np.max(new.constraint_residual[1:]) <= 1e-9
    assert np.max(np.abs(new.v[-1])) <= 1e-12  # the last sample at rest (mirrored end)
    return ev


def sole_margin(plan, robot) -> np.ndarray:
    """Signed distance [m] of the plan's desired ZMP to the edge of its stance sole (from forward
    kinematics of the plan's samples and the sole's size), at every single-support sample."""
    model, data = robot.model, robot.model.createData()
    out = []
    for k in np.flatnonzero(plan.contact.sum(axis=1) == 1):
        side = "left" if plan.contact[k, 0] else "right"
        pin.framesForwardKinematics(model, data, plan.q[k])
        sole = data.oMf[robot.frame_id(robot.sole_frames[side])]
        local = sole.rotation[:2, :2].T @ (plan.zmp_ref[k, :2] - sole.translation[:2])
        half = np.array([robot.sole_length, robot.sole_width]) / 2
        out.append(np.min(half - np.abs(local)) if not robot.planar else half[0] - abs(local[0]))
    return np.array(out)


@pytest.mark.parametrize("phase", PAPER_TIMES)
def test_unperturbed_replan_reproduces_the_plan(default_plan, paper_robot, phase):
    """From the plan's own state with its own footsteps, cold (Newton from the pendulum, not from
    the plan), the rest of the plan comes back, with the desired ZMP's amplitude ~0."""
    plan, _ = default_plan
    t = PAPER_TIMES[phase]
    new = replan_walk(plan, t, warm_start=False)
    k = int(round(t / 0.005))
    assert new.meta["replan"]["start"] == "cold" and new.meta["solver"]["newton_iterations"] >= 3
    assert len(new.t) == len(plan.t) - k and new.t[0] == pytest.approx(t)
    assert np.max(np.abs(new.q - plan.q[k:])) <= 1e-6  # achieved 1e-13 rad
    assert np.max(np.abs(new.meta["replan"]["zmp_amplitude_m"])) <= 1e-9
    check_junction(new, RobotState(plan.q[k], plan.v[k]), paper_robot)


def test_warm_replan_of_the_unperturbed_walk_needs_no_newton_step(talos_plan, talos):
    plan, _ = talos_plan
    new = replan_walk(plan, TALOS_SS)
    k = int(round(TALOS_SS / 0.005))
    assert new.meta["replan"]["start"] == "warm" and new.meta["solver"]["newton_iterations"] == 0
    assert np.max(np.abs(new.q - plan.q[k:])) <= 1e-12


def test_warm_start_error_is_the_push_not_the_projection(talos_plan, talos):
    """The warm start is projected onto the constraints tightly enough (WARM_START_TOL) that its
    first ZMP error is the push's (2.6 mm measured), not the projection's sampling noise (37 mm
    at the plans-from-rest tolerance of 1e-5, which then took 3 Newton steps)."""
    plan, _ = talos_plan
    state = pushed_state(plan, TALOS_SS, (0.1, 0.0))
    new = replan_walk(plan, TALOS_SS, state)
    check_junction(new, state, talos)
    solver = new.meta["solver"]
    assert new.meta["replan"]["start"] == "warm"
    assert solver["residual_history_m"][0] <= 5e-3 and solver["newton_iterations"] <= 2


@pytest.mark.parametrize("push", [(0.1, 0.0), (0.0, 0.1)], ids=["forward", "outward"])
def test_pushed_talos_is_replanned_exactly_and_brought_to_rest(talos_plan, talos, push):
    """0.1 m/s added to the base in mid single support (the left foot in the air, the robot on its
    right foot; +y is outward for the left swing), over the next two footsteps."""
    plan, _ = talos_plan
    state = pushed_state(plan, TALOS_SS, push)
    new = replan_walk(plan, TALOS_SS, state, horizon=2)
    check_junction(new, state, talos)
    record = new.meta["replan"]
    assert record["start"] == "warm" and new.meta["solver"]["newton_iterations"] <= 4
    # the push moves the legs only: the held joints (torso, arms, head) solved as rigid bodies
    assert new.meta["solver"]["rigid_joints"] == len(talos.posture_joints) == 20
    # The push shows as a DCM offset along it, absorbed by a ZMP shift along it.
    axis = int(np.argmax(push))
    assert record["dcm_offset_m"][axis] > 0.01
    assert record["zmp_amplitude_m"][axis] > 0.02
    margin = sole_margin(new, talos)
    assert np.min(margin) >= 0.005  # inside the stance sole, the capture rule's margin (half of 10 mm) kept
    assert len(new.meta["footsteps"]) == 2 + 2  # the standing feet, then footsteps 1 and 2: then rest
    if axis == 1:  # the ankle alone cannot hold it: the swing lands further out
        assert record["capture_step_moved_m"][1] > 0.01
        landed = new.meta["footsteps"][2]
        assert landed["step"] == 1 and landed["y"] > plan.meta["footsteps"][2]["y"] + 0.01
    else:
        assert record["capture_step_moved_m"] is None


def test_a_state_with_a_held_joint_off_its_posture_is_solved_with_every_body(talos_plan, talos):
    """An estimated state has the arms off their posture (here by 5e-5 rad, within the state's
    tolerance): the held joints are not rigid at the junction, so the replan does not lump them
    (JunctionSolver._make_held_joints_rigid), and is exact from that state, arm and all (lumped,
    the ZMP of the junction's sample would be 1.6 mm off)."""
    plan, _ = talos_plan
    k = int(round(TALOS_SS / 0.005))
    q = plan.q[k].copy()
    joint = talos.model.joints[talos.model.getJointId("arm_left_4_joint")]
    q[joint.idx_q] += 5e-5
    state = RobotState(q, plan.v[k].copy())
    new = replan_walk(plan, TALOS_SS, state, horizon=2)
    assert new.meta["solver"]["rigid_joints"] == 0
    check_junction(new, state, talos)


def test_a_state_pushed_naively_is_replanned_from_exactly(default_plan, paper_robot):
    """The base's velocity changed and nothing else (the stance foot then moves too): the plan
    still starts at exactly that state, and is exact after it."""
    plan, _ = default_plan
    k = int(round(PAPER_TIMES["single support"] / 0.005))
    v = plan.v[k].copy()
    v[0] += 0.05
    state = RobotState(plan.q[k].copy(), v)
    new = walkgen.replan(plan, PAPER_TIMES["single support"], state)
    check_junction(new, state, paper_robot)
    assert np.min(sole_margin(new, paper_robot)) >= 0.005


@pytest.mark.parametrize("push, why", [((0.0, -0.3), "brings the legs together"), ((0.8, 0.0), "out of reach")])
def test_uncapturable_state_is_refused(talos_plan, push, why):
    """Pushed inward (towards the stance foot) the swing would have to land across it, and the
    crossing step (the capture rule's last choice) brings the knees together; pushed hard forward,
    further than the leg reaches."""
    plan, _ = talos_plan
    with pytest.raises(NotCapturableError, match=why) as info:
        replan_walk(plan, TALOS_SS, pushed_state(plan, TALOS_SS, push), horizon=2)
    axis = int(np.argmax(np.abs(push)))
    assert np.sign(info.value.dcm_offset[axis]) == np.sign(push[axis]) and abs(info.value.dcm_offset[axis]) > 0.05
    assert np.sign(info.value.needed_step[axis]) == np.sign(push[axis])
    assert "DCM" in str(info.value) and "mm" in str(info.value)
    assert info.value.exit_code == 1
    if axis == 1:  # every other choice crossed the feet; the crossing step was chosen and its knees' hulls meet
        message = str(info.value)
        assert "crossing (ok)" in message and "leg_left_4_link" in message and "leg_right_4_link" in message


def test_the_capture_rule_retimes_the_swing_when_no_place_captures(talos_plan, talos):
    """Pushed 0.2 m/s inward (towards the stance foot) in mid single support, the swing landing as
    planned would have to cross the feet; landing later (the timing rule, least change of timing
    first) lets the ankle hold the rest: the swing stays in the air past its planned touch-down,
    lands at the new time, the plan is exact, and a later replan rebuilds the retimed swing from
    its record."""
    plan, _ = talos_plan
    state = pushed_state(plan, TALOS_SS, [0.0, -0.2])
    new = replan_walk(plan, TALOS_SS, state, horizon=2)
    check_junction(new, state, talos)
    timing = new.meta["replan"]["capture_timing"]
    assert timing["touch_down_from_s"] == pytest.approx(2.5) and timing["touch_down_s"] > 2.5 + 0.04
    model, data = talos.model, talos.model.createData()

    def left_height(t):
        pin.framesForwardKinematics(model, data, new.q[int(round((t - new.t[0]) / 0.005))])
        return data.oMf[talos.frame_id(talos.sole_frames["left"])].translation[2]

    assert left_height(2.5) > 0.005  # still in the air at the planned touch-down
    assert abs(left_height(timing["touch_down_s"])) < 1e-6  # down at the new one
    assert np.min(sole_margin(new, talos)) >= 0.005
    # with a latency (the loop's budget) the swing follows the old plan until the new one takes effect
    late = replan_walk(plan, TALOS_SS, state, horizon=2, latency=0.1)
    assert late.meta["replan"]["retargets"][-1]["t_s"] == pytest.approx(TALOS_SS + 0.1)
    k0 = int(round(TALOS_SS / 0.005))

    def left_sole(q):
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[talos.frame_id(talos.sole_frames["left"])].translation.copy()

    for k in (10, 20):  # 50 and 100 ms after the junction: on the old path; 150 ms: bent
        assert np.max(np.abs(left_sole(late.q[k]) - left_sole(plan.q[k0 + k]))) < 1e-8
    assert np.max(np.abs(left_sole(late.q[30]) - left_sole(plan.q[k0 + 30]))) > 1e-4
    # a later replan rebuilds the retimed swing from the record: the same references as the plan's soles
    from walkgen.planner.replan import PlanSource

    rebuilt = PlanSource.of(new, talos).gait().sole("left", new.t[::10]).pos
    for k, row in zip(range(0, len(new.t), 10), rebuilt):
        pin.framesForwardKinematics(model, data, new.q[k])
        assert np.max(np.abs(data.oMf[talos.frame_id(talos.sole_frames["left"])].translation - row)) < 1e-8


def test_a_push_after_the_last_footstep_is_refused_as_uncapturable(default_plan):
    """In the final double support no footstep remains: a push the ankle cannot hold is refused."""
    plan, _ = default_plan
    t = 4.3  # the double support after the last footstep (4.2-4.4 s)
    with pytest.raises(NotCapturableError, match="no footstep remains") as info:
        replan_walk(plan, t, pushed_state(plan, t, [0.8]))
    assert info.value.needed_step is None and info.value.dcm_offset[0] > 0.1


def warm_history(plan) -> list:
    """The Newton residual history [m] of a warm replan (checked warm)."""
    assert plan.meta["replan"]["start"] == "warm"
    return plan.meta["solver"]["residual_history_m"]


def test_a_push_in_double_support_is_captured_by_the_next_swing_landing_sooner(g1_plan, monkeypatch):
    """The G1 pushed 0.1 m/s forward in mid double support (2.5 s, before its right foot lifts off
    at 2.6 s). Landing as planned (3.3 s), the pendulum's DCM would run so far ahead that the step
    moves about 0.28 m and the rear leg cannot follow the base before lift-off: the exact solve
    finds that choice blocked, and the next ones by least change of timing, until the right foot
    lands sooner, 0.6 s after lift-off instead of 0.7 s, with a shorter move. Exact and continuous;
    the right sole in the air 0.1 s before the new touch-down, down at it. Taking effect 0.2 s
    later, after lift-off, the swing then under way is the one bent (its old path kept up to
    2.7 s, and recorded for later replans). With no blocked choice allowed, the state is refused,
    naming the DCM offset, the leg and the choice."""
    from walkgen.planner import replan as replan_module

    plan, _ = g1_plan
    robot = load_robot("g1")
    t = 2.5
    state = pushed_state(plan, t, [0.1, 0.0])
    new = replan_walk(plan, t, state, horizon=2)
    check_junction(new, state, robot)
    record = new.meta["replan"]
    timing = record["capture_timing"]
    assert timing["touch_down_from_s"] == pytest.approx(3.3) and timing["touch_down_s"] < 3.3 - 0.04
    assert "(blocked)" in record["capture_tried"][-1] and record["capture_tried"][-1].endswith("(ok)")
    assert 0.0 < record["capture_step_moved_m"][0] < 0.2
    model, data = robot.model, robot.model.createData()

    def right_sole(plan_, t_s):
        pin.framesForwardKinematics(model, data, plan_.q[int(round((t_s - plan_.t[0]) / 0.005))])
        return data.oMf[robot.frame_id(robot.sole_frames["right"])].translation.copy()

    assert right_sole(new, timing["touch_down_s"] - 0.1)[2] > 0.005
    assert abs(right_sole(new, timing["touch_down_s"])[2]) < 1e-6
    late = replan_walk(plan, t, state, horizon=2, latency=0.2)
    check_junction(late, state, robot)
    assert late.meta["replan"]["retargets"][-1]["t_s"] == pytest.approx(2.7)
    for t_s in (2.65, 2.7):  # lifted off at 2.6 s: on the old path until the new plan takes effect
        assert np.max(np.abs(right_sole(late, t_s) - right_sole(plan, t_s))) < 1e-8
    assert np.max(np.abs(right_sole(late, 2.9) - right_sole(plan, 2.9))) > 1e-3
    monkeypatch.setattr(replan_module, "MAX_BLOCKED_CHOICES", 0)
    with pytest.raises(NotCapturableError, match="where a leg cannot follow") as info:
        replan_walk(plan, t, state, horizon=2)
    message = str(info.value)
    assert "leg is out of reach" in message and "0.70 s moving one footstep" in message
    assert info.value.dcm_offset[0] > 0.01 and info.value.needed_step[0] > 0.1


def test_receding_horizon_ends_at_rest_and_the_next_replan_walks_on(talos_plan, talos):
    """Also the warm start of a changed motion (docs/replanning.md, "Speed"): the horizon stops where
    the full plan walks on, and the next one, chained, takes a step its source does not make. The
    warm start is within 0.8 / 1.3 mm of the exact ZMP (33 / 31 mm with χ_old + the linear
    pendulum's Δχ), and Newton converges in 2 steps (3 before)."""
    plan, _ = talos_plan
    first = walkgen.replan(plan, TALOS_SS, horizon=2)
    assert len(warm_history(first)) == 3 and warm_history(first)[0] <= 1.5e-3
    check_junction(first, RobotState(*(x[int(round(TALOS_SS / 0.005))] for x in (plan.q, plan.v))), talos)
    assert len(first.meta["replan"]["footsteps_after_horizon"]) == 4  # 6 steps: 1, 2 planned, 3-6 kept
    assert first.t[-1] < plan.t[-1] - 3.0
    # At the next touchdown, from the horizon plan: footsteps 2 and 3 (3 from the kept ones).
    t = 2.5
    second = walkgen.replan(first, t, horizon=2)
    k = int(round((t - first.t[0]) / 0.005))
    check_junction(second, RobotState(first.q[k], first.v[k]), talos)
    assert len(warm_history(second)) == 3 and warm_history(second)[0] <= 2.5e-3
    assert [fs["step"] for fs in second.meta["footsteps"]][-2:] == [2, 3]
    assert second.meta["footsteps"][-1]["x"] == pytest.approx(plan.meta["footsteps"][4]["x"])
    # The horizon's spliced motion continues the first plan exactly up to the junction.
    q = splice(first, second)
    assert np.array_equal(q[:k], first.q[:k]) and np.array_equal(q[k:], second.q)


def test_horizons_of_one_footstep_chained_at_touchdowns_walk_the_plan_s_footsteps(default_plan):
    """The paper's walk in horizons of one footstep, each replanned from the last at the next
    touchdown: the step a horizon adds only to close it (the rear foot alongside) is dropped by the
    next replan in the double support before it, so the chain makes the plan's own footsteps
    (L 0.36, R 0.72, L 1.08, R 1.08) and closes only at the end. Kept there, as before, the feet
    were brought together at 0.36 m and the right foot then stepped twice in a row."""
    plan, _ = default_plan
    made = walkgen.replan(plan, 1.5, horizon=1)
    assert made.meta["replan"]["closing_step"]
    for t in (1.8, 2.6, 3.4):  # the touchdowns of footsteps 1-3
        made = walkgen.replan(made, t, horizon=1)
    steps = [(fs["foot"], round(fs["x"], 6)) for fs in made.meta["footsteps"][2:]]
    assert steps == [(fs["foot"], round(fs["x"], 6)) for fs in plan.meta["footsteps"][2:]]


def test_a_step_that_lands_after_the_capture_window_is_not_moved_by_metres():
    """The paper biped up its stairs in a horizon of one footstep standing 0.3 s, replanned at the
    next touchdown: in that double support the next footstep's place hardly moves the desired ZMP the
    capture weighs (0.6 % of what the amplitude does), so the rule does not move it; the state is
    refused saying so (the formula's move was -10.5 m, "out of reach by 9.5 m")."""
    from pathlib import Path

    plan = walkgen.plan(str(Path(__file__).resolve().parents[1] / "examples" / "walks" / "planar_stairs_up.toml"))
    horizon = walkgen.replan(plan, 1.65, horizon=1, settle=0.3)
    with pytest.raises(NotCapturableError, match=r"moving the next footstep \(right foot\) hardly moves the "
                                                 r"desired ZMP where the capture is weighed \(by 0.6%"):
        walkgen.replan(horizon, 2.0, horizon=1, settle=0.3)


def test_paper_biped_warm_horizon_starts_from_its_own_pendulum_where_it_parts(default_plan, paper_robot):
    """The horizon from standing stops (a closing step, then rest) where the plan walks on: there the
    warm start's target is the new walk's own pendulum carried by the soles (3.4 cm off the exact ZMP,
    then 3 Newton steps; from χ_old + the linear pendulum's Δχ 17 cm and 4 steps)."""
    plan, _ = default_plan
    t = PAPER_TIMES["standing"]
    new = replan_walk(plan, t, horizon=2)
    check_junction(new, RobotState(*(x[int(round(t / 0.005))] for x in (plan.q, plan.v))), paper_robot)
    assert len(warm_history(new)) == 4 and warm_history(new)[0] <= 4e-2


def test_new_footsteps_in_single_support_bend_the_swing_smoothly(default_plan, paper_robot):
    """The swing under way lands 3 cm shorter, and every later footstep with it: the swinging
    sole's path is continuous at the junction (velocity and acceleration) and ends on the new spot."""
    plan, _ = default_plan
    t = PAPER_TIMES["single support"]
    old = plan.meta["footsteps"]
    steps = [{"foot": fs["foot"], "x": fs["x"] - 0.03} for fs in old[2:]]
    new = walkgen.replan(plan, t, footsteps=steps)
    k = int(round(t / 0.005))
    check_junction(new, RobotState(plan.q[k], plan.v[k]), paper_robot)
    model, data = paper_robot.model, paper_robot.model.createData()
    fid = paper_robot.frame_id(paper_robot.sole_frames["left"])

    def sole_x(q):
        out = []
        for qk in q:
            pin.framesForwardKinematics(model, data, qk)
            out.append(data.oMf[fid].translation[0])
        return np.array(out)

    path = np.r_[sole_x(plan.q[k - 4:k]), sole_x(new.q[:5])]  # the junction is sample 4
    jerk = np.abs(np.diff(path, 3))
    # Across the junction the sole's third difference stays that of the swing before it (septic
    # blend: velocity, acceleration and jerk of the change vanish at the junction).
    assert np.max(jerk[2:]) <= 1.5 * np.max(jerk[:2])
    touchdown = int(round((1.8 - t) / 0.005))
    assert sole_x(new.q[touchdown:touchdown + 1])[0] == pytest.approx(old[2]["x"] - 0.03, abs=1e-9)


def test_round_trips_through_the_api_doors(default_plan, tmp_path):
    """A Plan, a plan.csv path and a table read back give the same replan; a replanned plan written
    and read back can be replanned again."""
    plan, csv_path = default_plan
    t = PAPER_TIMES["double support"]
    state = pushed_state(plan, t, [0.05])
    a = walkgen.replan(plan, t, state, warm_start=False)
    b = walkgen.replan(csv_path, t, state)
    c = walkgen.replan(walkgen.read_plan(csv_path), t, (state.q, state.v))
    assert np.max(np.abs(a.q - b.q)) <= 1e-9 and np.max(np.abs(a.q - c.q)) <= 1e-9
    # Replanned again from its own state inside its window: the shift it gave the desired ZMP is
    # kept (the new amplitude adds to it), so nothing changes.
    inside = walkgen.replan(a, 1.95)
    assert inside.meta["solver"]["newton_iterations"] == 0 and inside.meta["replan"]["zmp_carried_m"] > 1e-3
    assert np.max(np.abs(inside.q - a.q[10:])) <= 1e-12
    # a latency reaches the planner: the step the push moves is bent from t + 0.1 s on, as replan_walk's
    shoved = pushed_state(plan, PAPER_TIMES["single support"], [0.4])
    late = walkgen.replan(plan, PAPER_TIMES["single support"], shoved, horizon=2, latency=0.1)
    assert late.meta["replan"]["retargets"][-1]["t_s"] == pytest.approx(PAPER_TIMES["single support"] + 0.1)
    assert np.array_equal(late.q, replan_walk(plan, PAPER_TIMES["single support"], shoved, horizon=2, latency=0.1).q)
    a.write(tmp_path)
    again = walkgen.replan(tmp_path / "plan.csv", 2.3)
    k = int(round((2.3 - t) / 0.005))
    assert np.max(np.abs(again.q - a.q[k:])) <= 1e-6


def test_a_replan_of_a_walk_under_way_is_replayed_under_way(default_plan, tmp_path):
    """The paper's walk replanned from its own state in mid single support and in mid double support
    (the base moving forward at 0.05 and 1.0 m/s), replayed on its own, in memory and from its
    written plan.csv and plan.json: it starts moving as the plan does (its first velocity the
    state's, from the node before it that plan.json records) and walks with the CoP within 10 mm
    RMS of the plan (the whole walk: about 5 mm). Started from rest, as before, it left the plan
    (CoP 40 mm RMS; in double support the base ended 69 mm off)."""
    from walkgen.validation import validate_plan_file

    plan, _ = default_plan
    for t in (PAPER_TIMES["single support"], PAPER_TIMES["double support"]):
        new = walkgen.replan(plan, t)
        assert plan.v[int(round(t / 0.005)), 0] > 0.05  # under way
        new.write(tmp_path / f"{t}")
        for result in (walkgen.validate(new), validate_plan_file(tmp_path / f"{t}" / "plan.csv")):
            assert result.verdict == "walked", (t, result.verdict)
            assert result.metrics["cop_rms_error_m"] <= 0.010
    import json

    from walkgen.errors import PlanFileError

    meta = json.loads((tmp_path / f"{t}" / "plan.json").read_text())
    meta["replan"]["previous_node"][next(iter(meta["replan"]["previous_node"]))] = "fast"
    (tmp_path / f"{t}" / "plan.json").write_text(json.dumps(meta))
    with pytest.raises(PlanFileError, match="replan.previous_node is not a number"):
        validate_plan_file(tmp_path / f"{t}" / "plan.csv")


def test_a_replan_on_treads_with_turned_footsteps_is_its_own_solution(talos):
    """Talos up its two treads, replanned in the double support before footstep 2 with the
    remaining footsteps turned 0.1 rad: replanned again from its own state (in that double support,
    in footstep 2's swing, in footstep 3's), the plan is itself, no Newton step. Its gait is rebuilt
    on the treads the replan kept (plan.json's terrain); rebuilt on treads made from its own turned
    footsteps, as before, the swings took other shapes and the knee and ankle differed by up to
    0.1 rad."""
    from pathlib import Path

    plan = walkgen.plan(str(Path(__file__).resolve().parents[1] / "examples" / "walks" / "talos_stairs.toml"))
    new = walkgen.replan(plan, 2.6, None, [dict(foot="right", x=0.28, z=0.08, yaw=0.1),
                                           dict(foot="left", x=0.56, z=0.16, yaw=0.1),
                                           dict(foot="right", x=0.56, z=0.16, yaw=0.1)])
    for t in (2.65, 2.9, 3.6):
        again = walkgen.replan(new, t)
        k = int(round((t - 2.6) / 0.005))
        assert np.max(np.abs(again.q - new.q[k:k + len(again.q)])) <= 1e-12
        assert again.meta["solver"]["newton_iterations"] == 0


def test_bad_requests_are_refused_with_their_cause(default_plan, paper_robot):
    plan, csv_path = default_plan
    q, v = plan.q[300], plan.v[300]
    for t in (-0.5, plan.t[-1], 99.0, float("nan"), 1e308, -1e308, 10**400, None, "1.5"):  # (1e308 s overflowed)
        with pytest.raises(ReplanError, match="outside the plan|not a finite"):
            replan_walk(plan, t)
    with pytest.raises(ReplanError, match=r"state q has shape \(8,\).*needs \(9,\)"):
        replan_walk(plan, 1.5, (q[:-1], v))
    with pytest.raises(ReplanError, match=r"state v has shape"):
        replan_walk(plan, 1.5, {"q": q, "v": np.r_[v, 0.0]})
    with pytest.raises(ReplanError, match="non-finite"):
        replan_walk(plan, 1.5, (q, np.r_[np.nan, v[1:]]))
    with pytest.raises(ReplanError, match="state q is not an array of real numbers"):  # (an int past the floats)
        replan_walk(plan, 1.5, ([10**400, *q[1:].tolist()], v))
    with pytest.raises(ReplanError, match=r"off the walk.s prescribed motions .* \(row"):
        replan_walk(plan, 1.5, (q + 0.01, v))
    steps = plan.meta["footsteps"]
    made = {"foot": steps[2]["foot"], "x": steps[2]["x"]}  # footstep 1, landed at 1.8 s
    with pytest.raises(ReplanError, match="footstep 1 of the plan, already made"):
        replan_walk(plan, 2.1, footsteps=[made, *({"foot": fs["foot"], "x": fs["x"]} for fs in steps[3:])])
    with pytest.raises(ReplanError, match="moves the right foot, but at t = 1.500 s the left foot is in the air"):
        replan_walk(plan, 1.5, footsteps=[{"foot": "right", "x": 0.4}])
    with pytest.raises(ReplanError, match="changes the swing under way"):
        replan_walk(plan, 1.5, footsteps=[{"foot": "left", "x": 0.36, "single_support": 0.5}])
    with pytest.raises(ReplanError, match="no footsteps given"):
        replan_walk(plan, 1.5, footsteps=[])
    with pytest.raises(ReplanError, match="horizon"):
        replan_walk(plan, 1.5, horizon=0)
    with pytest.raises(ReplanError, match="give horizon too"):
        replan_walk(plan, 1.5, settle=0.5)
    for settle in (0.0123, 1e308, float("inf"), float("nan"), 10**400):  # 1e308 / h overflows: not an OverflowError
        with pytest.raises(ReplanError, match="not a whole number"):
            replan_walk(plan, 1.5, horizon=2, settle=settle)
    with pytest.raises(WalkgenError, match="unknown key 'length'"):
        replan_walk(plan, 1.9, footsteps=[{"foot": "left", "x": 0.4, "length": 1}])
    with pytest.raises(WalkgenError, match="warm_start"):
        walkgen.replan(plan, 1.5, warm_start="yes")
    for bad in (-1, 1.5, True, "2"):
        for door in (replan_walk, walkgen.replan):  # the planner's and the public API's
            with pytest.raises(ReplanError, match="capture_retries is a number of choices >= 0"):
                door(plan, 1.5, capture_retries=bad)
    for bad in (-0.1, True, "0.1", float("nan"), float("inf")):
        for door in (replan_walk, walkgen.replan):
            with pytest.raises(ReplanError, match="latency is a time >= 0"):
                door(plan, 1.5, latency=bad)
    for bad in (-0.01, 1.0, True, "0", float("nan")):
        for door in (replan_walk, walkgen.replan):
            with pytest.raises(ReplanError, match="joint_limit_margin is how far inside its limits"):
                door(plan, 1.5, joint_limit_margin=bad)
    table = walkgen.read_plan(csv_path)
    from dataclasses import replace

    with pytest.raises(PlanFileError, match="no plan.json"):
        walkgen.replan(replace(table, meta=None), 1.5)


def test_pendulum_junction_problem_satisfies_its_rows():
    """The warm start's linear-inverted-pendulum solve (pendulum_change): every row
    Δχ - Δχ̈/ω² = Δp + Δα b holds, with Δχ given at the junction, the ghost carrying the junction's
    velocity change and the end's ghost the end's."""
    from walkgen.planner.replan import pendulum_change

    rng = np.random.default_rng(0)
    T, h, omega = 50, 0.005, 3.3
    dp = rng.normal(size=(T, 2))
    b = np.r_[0.0, np.linspace(1, 0, 20), np.zeros(T - 21)]
    rate, end_rate, offset = np.array([0.1, -0.2]), np.array([0.05, 0.01]), np.array([0.01, 0.02])
    x, alpha = pendulum_change(np.arange(T) * h, omega, dp, b, rate, end_rate, offset=offset)
    ghost_end = x[-2] + 2 * h * end_rate
    padded = np.vstack([x, ghost_end])
    rows = x[1:] - (padded[2:] - 2 * x[1:] + x[:-1]) / (omega * h) ** 2 - dp[1:] - alpha * b[1:, None]
    assert np.max(np.abs(rows)) < 1e-12
    assert np.array_equal(x[1], offset) and np.allclose((x[2] - x[0]) / (2 * h), rate, atol=1e-12)


def test_paper_biped_horizon_closes_with_the_rear_foot_alongside(default_plan, paper_robot):
    """The paper biped cannot stop in a 0.72 m stride (the pendulum says so, as plan_walk would):
    its receding horizon ends with the rear foot brought alongside, a step the next replan drops
    for the footsteps it kept."""
    plan, _ = default_plan
    t = PAPER_TIMES["single support"]
    first = walkgen.replan(plan, t, horizon=2, settle=0.3)
    k = int(round(t / 0.005))
    check_junction(first, RobotState(plan.q[k], plan.v[k]), paper_robot)
    record, steps = first.meta["replan"], first.meta["footsteps"]
    assert record["closing_step"] and len(steps) == 2 + 3
    assert first.t[-1] == pytest.approx(steps[-1]["double_support_end_s"] + 0.3)  # standing 0.3 s, at rest
    assert steps[-1]["foot"] == "left" and steps[-1]["x"] == pytest.approx(steps[-2]["x"])
    second = walkgen.replan(first, 2.0, horizon=2)  # lift-off of footstep 2
    assert [fs["x"] for fs in second.meta["footsteps"][3:5]] == pytest.approx([0.72, 1.08])
    assert second.meta["walk"]["stand_after"] == plan.meta["walk"]["stand_after"]  # settle was for the first only
    # Footsteps after the walk's end are refused while it stands.
    with pytest.raises(ReplanError, match="stands after its last footstep"):
        walkgen.replan(plan, 5.0, footsteps=[{"foot": "left", "x": 1.3}])


def test_the_second_step_that_brings_the_knees_together_is_refused(talos_plan):
    """Pushed 0.25 m/s inward, no place and no timing of the swing alone captures (it would cross the
    feet); the rule then moves the footsteps after it by the same amount (a second step), which
    lands the swinging foot in front of the stance foot: along that motion the knees' collision
    hulls (the URDF's) touch, so the state is refused, naming the links."""
    plan, _ = talos_plan
    with pytest.raises(NotCapturableError, match="brings the legs together") as info:
        replan_walk(plan, TALOS_SS, pushed_state(plan, TALOS_SS, [0.0, -0.25]), horizon=2)
    message = str(info.value)
    assert "leg_left_4_link" in message and "leg_right_4_link" in message
    assert "moving one footstep (refused)" in message and "moving every footstep (ok)" in message


def test_leg_clearance_sees_the_legs_touch():
    """The standing Talos is clear; with the left hip rolled 0.3 rad inward its leg meets the right."""
    from walkgen.errors import UnreachableStepError
    from walkgen.planner.feasibility import check_leg_clearance

    robot = load_robot("talos")
    q = robot.q_neutral.copy()
    check_leg_clearance(robot, np.array([0.0]), q[None, :])
    model = robot.model
    roll = model.joints[model.getJointId("leg_left_2_joint")].idx_q
    q[roll] -= 0.3
    with pytest.raises(UnreachableStepError, match="brings the legs together"):
        check_leg_clearance(robot, np.array([0.0]), q[None, :])


def test_footsteps_given_too_long_for_their_timing_are_named_as_a_plan_s_are():
    """Talos down its two treads, replanned at 5.6 s with its last tread skipped (the left foot from
    the 0.16 m tread straight to the floor at 1.12 m): the exact solve finds no start, and the replan
    is refused as a walk file with those footsteps is, naming the footstep and how much too long it
    is (it was a ConvergenceError, 'computation failed', naming no footstep)."""
    from pathlib import Path

    from walkgen.errors import UnreachableStepError

    plan = walkgen.plan(str(Path(__file__).resolve().parents[1] / "examples" / "walks" / "talos_stairs_down.toml"))
    with pytest.raises(UnreachableStepError, match=r"footstep 5 \(left foot to x = 1.120 m.* is too long for its "
                                                   r"timing by about"):
        walkgen.replan(plan, 5.6, None, [dict(foot="left", x=1.12, z=0.0), dict(foot="right", x=1.12, z=0.0)])


def test_collada_meshes_are_turned_to_z_up_for_the_leg_check(tmp_path):
    """A COLLADA mesh is in its file's up axis; the leg check reads it with coal, which keeps the
    file's coordinates, so a Y_UP or X_UP file is turned to the URDF's z up (the COLLADA spec's
    conversion): a point up in the file (0, 1, 0) or (1, 0, 0) is up, (0, 0, 1), on the link; a
    Z_UP file, a file without the element and any other mesh format are left as they are. (iCub's
    Y_UP feet were read across the robot, 41 mm apart standing instead of 75: an outward push of
    3 N s that its capture step survives was refused as bringing the legs together.)"""
    from walkgen.planner.feasibility import collada_up_rotation

    def dae(name, up):
        path = tmp_path / name
        element = f"<up_axis>{up}</up_axis>" if up else ""
        path.write_text(f'<?xml version="1.0"?><COLLADA><asset>{element}</asset></COLLADA>')
        return str(path)

    for up, axis in (("Y_UP", [0.0, 1.0, 0.0]), ("X_UP", [1.0, 0.0, 0.0])):
        turn = collada_up_rotation(dae(f"{up}.dae", up))
        assert turn @ np.array(axis) == pytest.approx([0.0, 0.0, 1.0])
        assert np.linalg.det(turn) == pytest.approx(1.0) and turn @ turn.T == pytest.approx(np.eye(3))
    assert collada_up_rotation(dae("z.dae", "Z_UP")) is None
    assert collada_up_rotation(dae("none.dae", None)) is None
    assert collada_up_rotation(str(tmp_path / "missing.dae")) is None
    stl = tmp_path / "mesh.stl"
    stl.write_text("<up_axis>Y_UP</up_axis>")
    assert collada_up_rotation(str(stl)) is None


def test_the_capture_rule_keeps_each_footstep_on_its_tread():
    """The paper's biped climbing stairs (examples/walks/planar_stairs_up.toml), pushed forward in mid
    single support of footstep 2 (onto the 0.10 m tread): the step the planned timing needs lands
    13 mm off the tread (a walk's treads are built from its footsteps: moved, it would carry its
    tread along), so it is not chosen; landing sooner, on the tread, is. Moved 50 mm, the footstep is
    refused by the tread check."""
    from pathlib import Path

    from walkgen.errors import UnreachableStepError
    from walkgen.planner.dae import DaeSystem
    from walkgen.planner.feasibility import check_treads
    from walkgen.planner.gait import GaitReference
    from walkgen.planner.walk import WalkDescription

    walk = Path(__file__).resolve().parents[1] / "examples" / "walks" / "planar_stairs_up.toml"
    plan = walkgen.plan(str(walk))
    t = 2.55  # footstep 2 swings 2.3-3.0 s
    new = replan_walk(plan, t, pushed_state(plan, t, [0.36]))
    record = new.meta["replan"]
    assert record["capture_tried"][0].startswith("0.70 s moving one footstep (refused)")
    assert record["capture_timing"]["touch_down_s"] < 3.0 - 0.05  # it lands sooner
    robot = load_robot("paper_biped")
    size = (robot.sole_length, robot.sole_width)
    old = GaitReference(WalkDescription.from_record(plan.meta["walk"], "plan"), robot.foot_lateral, size)
    new_walk = WalkDescription.from_record(new.meta["walk"], "replan")
    check_treads(DaeSystem(robot, GaitReference(new_walk, robot.foot_lateral, size)), old.boxes)
    ev = evaluate(new.to_table(), robot)
    assert np.max(np.abs(ev.error[1:])) <= 1e-10
    moved = old.walk.copy_with(footsteps=tuple(
        {**fs.to_dict(), "x": fs.x + (0.05 if k == 1 else 0.0)} for k, fs in enumerate(old.footsteps)))
    with pytest.raises(UnreachableStepError, match="footstep 2 .* off its 0.100 m tread by"):
        check_treads(DaeSystem(robot, GaitReference(moved, robot.foot_lateral, size)), old.boxes)


def test_footsteps_given_to_a_replan_stay_on_the_plan_s_terrain(default_plan):
    """A replan's footsteps given by the user are held to the plan's treads as the capture rule's
    moves are (both were accepted before: a plan onto a tread that is not there): up the paper
    biped's stairs, footstep 3 put half over its tread's edge, or at a lower tread's height on it,
    is refused; on the flat default walk a footstep 0.1 m up is refused. The footsteps as planned
    are taken."""
    from pathlib import Path

    from walkgen.errors import UnreachableStepError

    walk = Path(__file__).resolve().parents[1] / "examples" / "walks" / "planar_stairs_up.toml"
    stairs = walkgen.plan(str(walk))
    steps = [{k: fs[k] for k in ("foot", "x", "z")} for fs in stairs.meta["footsteps"][3:]]  # footsteps 2-4
    t = 2.55  # footstep 2 swings 2.3-3.0 s
    replan_walk(stairs, t, footsteps=steps)
    for change, why in (({"x": steps[1]["x"] - 0.12}, r"footstep 3 .* off its 0.150 m tread by"),
                        ({"z": 0.10}, r"footstep 3 .* off its 0.100 m tread by .* the ground there is 0.150 m"),
                        ({"z": 0.12}, r"footstep 3 .* off its 0.120 m tread \(no tread of that height\); the "
                                      r"ground there is 0.150 m high")):
        with pytest.raises(UnreachableStepError, match=why):
            replan_walk(stairs, t, footsteps=[steps[0], {**steps[1], **change}, steps[2]])
    plan, _ = default_plan
    flat = [{"foot": fs["foot"], "x": fs["x"]} for fs in plan.meta["footsteps"][3:]]
    replan_walk(plan, 2.1, footsteps=flat)
    with pytest.raises(UnreachableStepError, match=r"footstep 3 .* 0.100 m above the ground, but the plan was "
                                                   r"made on flat ground"):
        replan_walk(plan, 2.1, footsteps=[flat[0], {**flat[1], "z": 0.1}, *flat[2:]])


def test_a_moved_footstep_is_put_on_the_terrain_nearest_along_its_move():
    """onto_terrain on Talos's two treads (examples/walks/talos_stairs.toml: 0.155-0.405 m at 0.08 m,
    0.435-0.685 m at 0.16 m; a 0.21 x 0.13 m sole): a place on its tread stays; at the riser, moving
    forward, it goes on onto the next tread at that tread's height (not back onto its own); past the
    next tread's far edge it comes back onto it, by at most ``back``; across a tread's side it is
    brought in; moving back off the first tread it lands on the floor, clear of the tread. Every place
    given satisfies the tread rule; none is found when none lies within reach."""
    from pathlib import Path

    from walkgen.planner.feasibility import onto_terrain, tread_refusal
    from walkgen.planner.gait import GaitReference
    from walkgen.planner.terrain import EDGE_CLEARANCE
    from walkgen.planner.walk import Footstep, WalkDescription

    robot = load_robot("talos")
    size = (robot.sole_length, robot.sole_width)
    walk = WalkDescription.from_toml(Path(__file__).resolve().parents[1] / "examples" / "walks" / "talos_stairs.toml")
    boxes = GaitReference(walk, robot.foot_lateral, size).boxes
    lo2 = min(b.center[0] - b.half_size[0] for b in boxes if b.top == 0.16)
    hi2 = max(b.center[0] + b.half_size[0] for b in boxes if b.top == 0.16)
    lo1 = min(b.center[0] - b.half_size[0] for b in boxes if b.top == 0.08)
    right = min(b.center[1] - b.half_size[1] for b in boxes if b.top == 0.16)  # the tread's right side
    inset, half = 0.01, size[0] / 2
    forward, backward = np.array([1.0, 0.0]), np.array([-1.0, 0.0])

    def put(x, y=-0.085, z=0.08, direction=forward):
        return onto_terrain(Footstep("right", x, y, z), direction, boxes, size, 0.15, inset, 0.05)

    assert put(0.28) == Footstep("right", 0.28, -0.085, 0.08)
    up = put(0.42)
    assert (up.x, up.y, up.z) == pytest.approx((lo2 + half + inset, -0.085, 0.16), abs=1e-12)
    far = put(hi2 - half + 0.03, z=0.16)
    assert (far.x, far.z) == pytest.approx((hi2 - half - inset, 0.16), abs=1e-12)
    assert put(hi2 - half + 0.07, z=0.16) is None  # 0.08 m back is more than back; the floor beyond, out of reach
    wide = put(0.5, y=right + 0.02)
    assert (wide.y, wide.z) == pytest.approx((right + size[1] / 2 + inset, 0.16), abs=1e-12)
    floor = put(0.17, direction=backward)
    assert floor.z == 0.0 and floor.x <= lo1 - half - EDGE_CLEARANCE + 1e-12
    assert floor.x > lo1 - half - EDGE_CLEARANCE - 0.005  # the nearest, on the search's 5 mm grid
    for placed in (up, far, wide, floor):
        assert tread_refusal(placed, boxes, size) is None


def test_the_swing_under_way_is_bent_onto_the_next_tread_clear_of_its_edge(talos):
    """Talos up its two treads (step-to), replanned in mid single support of footstep 2 with that
    footstep put on the second tread instead (x 0.28 -> 0.56 m, z 0.08 -> 0.16 m): the plan is exact
    after the junction and continuous at it, the sole lands on the new spot, and it crosses the second
    tread's near edge (x = 0.435 m) at least EDGE_CLEARANCE above it: the bent swing rises to the new
    apex over the first half of the rest of the swing (with the old swing's shape moved by s7, as a
    move on one tread is, it passed 0.000 m from the edge and was refused). Replanned again from its
    own state, the plan reproduces itself."""
    import dataclasses
    from pathlib import Path

    from walkgen.planner.replan import PlanSource
    from walkgen.planner.terrain import EDGE_CLEARANCE

    plan = walkgen.plan(str(Path(__file__).resolve().parents[1] / "examples" / "walks" / "talos_stairs.toml"))
    steps = list(PlanSource.of(plan, talos).gait().footsteps)
    t = 3.0  # footstep 2 (right) swings 2.7-3.5 s from the floor at x = 0 to the first tread
    new = walkgen.replan(plan, t, footsteps=[dataclasses.replace(steps[1], x=0.56, z=0.16), steps[2]])
    k = int(round(t / 0.005))
    check_junction(new, RobotState(plan.q[k], plan.v[k]), talos)
    record = new.meta["replan"]["retargets"][0]
    assert record["from"][2] == 0.08 and record["apex_change_m"] == pytest.approx(0.08)
    model, data = talos.model, talos.model.createData()
    fid = talos.frame_id(talos.sole_frames["right"])
    sole = []
    for q in new.q:
        pin.framesForwardKinematics(model, data, q)
        sole.append(data.oMf[fid].translation.copy())
    sole = np.array(sole)
    landed = int(round((3.5 - t) / 0.005))
    assert sole[landed] == pytest.approx([0.56, steps[1].y, 0.16], abs=1e-6)
    front = sole[:landed, 0] + talos.sole_length / 2
    crossing = np.flatnonzero((front[:-1] < 0.435) & (front[1:] >= 0.435))
    assert len(crossing) == 1
    assert sole[crossing[0] + 1, 2] - 0.16 >= EDGE_CLEARANCE
    # the plan records the bent swing (its apex change too): replanned from its own state, it is itself
    again = walkgen.replan(new, 3.2)
    k = int(round((3.2 - t) / 0.005))
    assert np.max(np.abs(again.q - new.q[k:k + len(again.q)])) <= 1e-6


def test_a_push_up_the_stairs_is_captured_by_a_step_onto_the_next_tread(talos):
    """Talos up its two treads, pushed 0.3 m/s forward at 2.94 s (footstep 2, the right foot, swings
    from the floor to the first tread, 0.28 m): the step the pendulum asks lands at the riser, under
    the second tread, and every choice of the rule is refused there; tried again with the moved
    footstep put on along its move onto the terrain, the swing lands on the second tread (0.16 m),
    inside it, and the motion to rest is exact."""
    from pathlib import Path

    from walkgen.planner.gait import GaitReference

    plan = walkgen.plan(str(Path(__file__).resolve().parents[1] / "examples" / "walks" / "talos_stairs.toml"))
    t = 2.94
    new = walkgen.replan(plan, t, pushed_state(plan, t, [0.3, 0.0]))
    step = new.meta["footsteps"][3]  # footstep 2 (after the two standing feet and footstep 1)
    assert step["foot"] == "right" and step["z"] == 0.16
    boxes = GaitReference(walkgen.planner.WalkDescription.from_record(plan.meta["walk"], "plan"),
                          talos.foot_lateral, (talos.sole_length, talos.sole_width)).boxes
    (tread,) = [b for b in boxes if b.top == 0.16]
    lo, hi = tread.center[0] - tread.half_size[0], tread.center[0] + tread.half_size[0]
    assert lo + talos.sole_length / 2 <= step["x"] <= hi - talos.sole_length / 2
    ev = evaluate(new.to_table(), talos)
    assert np.max(np.abs(ev.error[1:])) <= 1e-10


def test_the_swing_speed_is_measured_on_each_leg_of_any_root(default_plan, paper_robot):
    """The timing rule's joint-speed share of a swing, on the paper biped (a planar root of three
    joints): each leg's own joints, the base's shared ones left out (a crash before)."""
    from walkgen.planner.replan import PlanSource, leg_velocity_indices, swing_speed_share

    left, right = (set(leg_velocity_indices(paper_robot, s)) for s in ("left", "right"))
    assert len(left) == len(right) == 3 and not left & right and min(left | right) >= 3
    plan, _ = default_plan
    source = PlanSource.of(plan, paper_robot)
    t = PAPER_TIMES["single support"]
    state = source.state(int(round(t / source.h)))
    share = swing_speed_share(source.gait(), paper_robot, state, "left", t, 1.8, source.h)
    assert 0.0 < share < 1.0


def test_a_replan_past_a_joint_limit_is_refused_as_a_plan_is(talos_plan, talos):
    """A replan is held to the robot's joint limits as a plan from rest is: the same walk replanned
    on a Talos whose left knee may bend 0.01 rad less than the rest of the walk asks is refused,
    naming the knee; on the real Talos it is not."""
    import dataclasses

    from walkgen.errors import JointLimitError
    from walkgen.planner.feasibility import JOINT_LIMIT_MARGIN

    plan, _ = talos_plan
    k = int(round(TALOS_SS / 0.005))
    model = talos.model.copy()
    i = model.joints[model.getJointId("leg_left_4_joint")].idx_q
    model.upperPositionLimit[i] = float(np.max(plan.q[k + 1:, i])) - 0.01 + JOINT_LIMIT_MARGIN
    tight = dataclasses.replace(talos, model=model)
    with pytest.raises(JointLimitError, match="leg_left_4_joint"):
        replan_walk(plan, TALOS_SS, robot=tight)
    replan_walk(plan, TALOS_SS, robot=talos)
    # the knee 0.01 - margin/2 inside the tight limit: refused at the plan's margin, taken at half of it
    # (the loop's replans keep none: walkgen.validation.replanning.LOOP_JOINT_LIMIT_MARGIN)
    model.upperPositionLimit[i] = float(np.max(plan.q[k + 1:, i])) + JOINT_LIMIT_MARGIN / 2
    with pytest.raises(JointLimitError, match=r"leg_left_4_joint.*\(0.01 rad margin\)"):
        replan_walk(plan, TALOS_SS, robot=tight)
    replan_walk(plan, TALOS_SS, robot=tight, joint_limit_margin=JOINT_LIMIT_MARGIN / 4)
    with pytest.raises(JointLimitError, match="leg_left_4_joint"):
        replan_walk(plan, TALOS_SS, robot=tight, joint_limit_margin=JOINT_LIMIT_MARGIN * 0.75)


#: G1, default walk: footstep 2 (the right foot) swings 2.6-3.3 s, the robot on its left foot
G1_SS = 2.95


def test_a_push_past_the_crossed_feet_refusal_is_captured_by_a_crossing_step(g1_plan):
    """Pushed 0.24 m/s towards its stance foot (left) in mid single support, no place and no timing of
    the swing alone or with the footsteps after it captures the G1 without crossing the feet; the
    crossing step does: the right foot lands ahead of the left sole and across it, having moved
    forward first (its sideways move waits for CROSSING_FORWARD_SHARE of the rest of the swing), the
    left foot steps out behind it, then forward, and the walk ends uncrossed. Exact, continuous, and
    the legs' hulls stay LEG_CLEARANCE apart at every sample."""
    from walkgen.planner.feasibility import FOOT_GAP, LEG_CLEARANCE, check_leg_clearance
    from walkgen.planner.replan import CROSSING_FORWARD_SHARE, UNCROSSING_ALONG

    plan, _ = g1_plan
    robot = load_robot("g1")
    state = pushed_state(plan, G1_SS, [0.0, 0.24])
    new = replan_walk(plan, G1_SS, state, horizon=3, latency=0.1)
    check_junction(new, state, robot)
    record = new.meta["replan"]
    assert record["capture_crossing"] and record["capture_tried"][-1].endswith("crossing (ok)")
    assert "every footstep (refused)" in record["capture_tried"][-1]  # tried only after the other choices
    steps = {fs["step"]: fs for fs in new.meta["footsteps"] if fs["step"] >= 1}
    left1, right2, left3 = steps[1], steps[2], steps[3]
    assert right2["y"] > left1["y"] + 0.01  # landed across the stance foot
    assert right2["x"] - left1["x"] >= robot.sole_length + FOOT_GAP - 1e-9  # its sole ahead of the stance sole
    assert left3["y"] > right2["y"] + 0.1  # the next footstep uncrosses the feet
    last = {fs["foot"]: fs for fs in new.meta["footsteps"]}  # the last pose of each foot
    assert last["left"]["y"] > last["right"]["y"] + 0.1
    # the footsteps beyond the horizon go on from where the displaced walk's feet are
    given = {fs["step"]: fs for fs in plan.meta["footsteps"] if fs["step"] >= 1}
    shift = np.array([steps[4]["x"] - given[4]["x"], steps[4]["y"] - given[4]["y"]])
    assert np.linalg.norm(shift) > 0.1
    for k, fs in enumerate(record["footsteps_after_horizon"], start=5):
        assert [fs["x"] - given[k]["x"], fs["y"] - given[k]["y"]] == pytest.approx(list(shift), abs=1e-12)
    check_leg_clearance(robot, new.t, new.q)  # raises if a pair of the legs' hulls is closer than LEG_CLEARANCE
    assert LEG_CLEARANCE == 0.002
    model, data = robot.model, robot.model.createData()

    def sole(side, t):
        k = int(round((t - new.t[0]) / 0.005))
        pin.framesForwardKinematics(model, data, new.q[k])
        return data.oMf[robot.frame_id(robot.sole_frames[side])].translation.copy()

    # forward first: until t_c the right sole is on its old line (y), then it moves across
    t_bend, t_down = record["retargets"][-1]["t_s"], right2["touch_down_s"]
    t_c = t_bend + CROSSING_FORWARD_SHARE * (t_down - t_bend)
    y_old = plan.meta["footsteps"][3]["y"]
    before = sole("right", t_c - 0.005)
    assert abs(before[1] - y_old) < 1e-6 and before[0] > sole("right", t_bend)[0] + 0.01
    assert sole("right", t_down)[1] == pytest.approx(right2["y"], abs=1e-6)
    # the uncrossing swing: across first, its forward move only over the last UNCROSSING_ALONG of it
    t0, t1 = left3["lift_off_s"], left3["touch_down_s"]
    t_f = t1 - UNCROSSING_ALONG * (t1 - t0)
    assert abs(sole("left", t_f)[0] - left1["x"]) < 1e-6 and sole("left", t_f)[1] > right2["y"]
    # a later replan rebuilds the crossing and the uncrossing swings from the record: the plan's own soles
    from walkgen.planner.replan import PlanSource

    gait = PlanSource.of(new, robot).gait()
    for side in ("left", "right"):
        rebuilt = gait.sole(side, new.t[::10]).pos
        for k, row in zip(range(0, len(new.t), 10), rebuilt):
            assert np.max(np.abs(sole(side, new.t[k]) - row)) < 1e-8


def test_only_the_capture_rule_may_cross_the_feet(talos_plan, talos):
    """The placement check lets only the capture rule's crossing footstep cross the feet, refuses a walk
    that would end crossed, and a replan over crossed footsteps a user gives is refused as a plan is."""
    import types

    from walkgen.errors import UnreachableStepError
    from walkgen.planner.feasibility import check_placement
    from walkgen.planner.gait import GaitReference
    from walkgen.planner.walk import Footstep, WalkDescription

    def placement(steps, crossing=0):
        walk = WalkDescription.for_robot("talos").copy_with(footsteps=tuple(steps))
        gait = GaitReference(walk, talos.foot_lateral, (talos.sole_length, talos.sole_width))
        check_placement(types.SimpleNamespace(robot=talos, gait=gait), crossing)

    crossed = Footstep("left", 0.25, -0.15)  # ahead of the right sole and across it
    out = Footstep("right", 0.45, -0.32)  # the right foot steps out again
    with pytest.raises(UnreachableStepError, match="footstep 1 .* crosses the feet"):
        placement([crossed, out])
    placement([crossed, out], crossing=1)
    with pytest.raises(UnreachableStepError, match="footstep 2 .* crosses the feet"):
        placement([crossed, Footstep("right", 0.45, -0.085)], crossing=1)  # the next footstep does not uncross
    with pytest.raises(UnreachableStepError, match="no footstep after it uncrosses them"):
        placement([crossed], crossing=1)
    plan, _ = talos_plan
    with pytest.raises(UnreachableStepError, match="crosses the feet"):
        walkgen.replan(plan, TALOS_SS, footsteps=[{"foot": "left", "x": 0.25, "y": -0.15},
                                                             {"foot": "right", "x": 0.45, "y": -0.32}])


#: what a user may pass walkgen.replan: junk (with lists of floats and tables of a state's or a
#: footstep's keys), and values some of which get past the first checks
_JUNK = st.one_of(JUNK, st.lists(st.floats(-1, 1), max_size=3),
                  st.dictionaries(st.sampled_from(["q", "v", "foot", "x"]), st.integers(-2, 2), max_size=2))
_PLAUSIBLE = st.one_of(st.integers(0, 4), st.sampled_from([0.0, 0.05, 0.1, 0.5, 1.0]),
                       st.just([{"foot": "right", "x": 0.8}]))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_replan_request_is_a_plan_or_a_walkgen_error(default_plan, data):
    """walkgen.replan(plan, t, **keywords) with any time and keywords (state, footsteps, horizon,
    settle, warm_start, latency, capture_retries, joint_limit_margin): a plan starting at t, or a
    WalkgenError naming the cause, never another exception. Times near the walk's end, where a
    replan is cheap."""
    plan, _ = default_plan
    keys = st.sampled_from(["state", "footsteps", "horizon", "settle", "warm_start", "latency", "capture_retries",
                            "joint_limit_margin"])
    kwargs = data.draw(st.dictionaries(keys, st.one_of(_JUNK, _PLAUSIBLE), max_size=3))
    t = data.draw(st.one_of(st.sampled_from([4.4, 4.9]), _JUNK))
    try:
        new = walkgen.replan(plan, t, **kwargs)
    except WalkgenError as exc:
        assert str(exc)
        return
    assert new.t[0] == pytest.approx(float(t), abs=0.0026) and np.max(np.abs(new.v[-1])) <= 1e-12


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(t=st.one_of(st.floats(0.0, 5.0), _JUNK), push=st.one_of(_JUNK, st.lists(_JUNK, min_size=1, max_size=2)))
@example(t=1.5, push="x")
@example(t=1e308, push=[0.1])  # the count of periods to t overflowed
def test_any_push_is_a_state_or_a_walkgen_error(default_plan, t, push):
    """pushed_state(plan, t, base_velocity), the documented way to make a pushed state: a state of
    the robot's size, finite, or a WalkgenError."""
    try:
        state = pushed_state(default_plan[0], t, push)
    except WalkgenError as exc:
        assert str(exc)
        return
    assert state.q.shape == (9,) and np.all(np.isfinite(state.v))


@pytest.mark.parametrize("fault", ["negative lag", "singular"])
def test_a_warm_start_with_no_pendulum_at_the_state_starts_cold(default_plan, paper_robot, monkeypatch, fault):
    """The warm start of a horizon that stops where the plan walks on moves χ by the sampled
    motion's own pendulum at the state (``_pendulum_response``); a state where that response is
    no pendulum's (a negative lag: seen on the G1 pushed 16 N·s backward, at its sensor noise, in
    the loop, where numpy's NaN rate then reached the banded solve as a ValueError) starts Newton
    from the pendulum instead, and the replan is made, exact; so does a warm start whose linear
    algebra fails."""
    from walkgen.planner.replan import JunctionSolver

    plan, _ = default_plan
    t = PAPER_TIMES["single support"]
    assert replan_walk(plan, t, horizon=2).meta["replan"]["start"] == "warm"
    response = JunctionSolver._pendulum_response

    def negative_lag(self, q, eps=1e-4):
        if fault == "singular":  # (as a singular solve in the warm start raises it)
            raise np.linalg.LinAlgError("Singular matrix")
        alpha, beta = response(self, q, eps)
        return alpha, -beta

    monkeypatch.setattr(JunctionSolver, "_pendulum_response", negative_lag)
    new = replan_walk(plan, t, horizon=2)
    assert new.meta["replan"]["start"] == "cold (the warm start failed)"
    k = int(round(t / 0.005))
    check_junction(new, RobotState(plan.q[k], plan.v[k]), paper_robot)


def test_footstep_objects_mean_what_the_same_mappings_mean(default_plan, g1_plan):
    """A Footstep leaves out what a [[footstep]] table leaves out, with the same meaning (y: the foot's
    standing offset; yaw 0; the timings: the walk's), through the plan's door and the replan's. Before,
    a planar walk of Footstep objects was refused for a y and a yaw it was never given, a replan took an
    object's None timings as given ("single_support = None s"), and an object's missing y was 0."""
    from walkgen.planner import Footstep, WalkDescription

    planar = [{"foot": "right", "x": 0.3}, {"foot": "left", "x": 0.6}, {"foot": "right", "x": 0.6}]
    by_objects = walkgen.plan(WalkDescription(robot="paper_biped", footsteps=tuple(Footstep(**f) for f in planar)))
    by_tables = walkgen.plan(WalkDescription(robot="paper_biped", footsteps=tuple(planar)))
    np.testing.assert_array_equal(by_objects.q, by_tables.q)
    with pytest.raises(walkgen.ConfigError, match="key 'yaw' is for 3D robots"):  # a yaw given is still refused
        WalkDescription(robot="paper_biped", footsteps=(Footstep("right", 0.3, yaw=0.1),))

    plan, _ = g1_plan
    tables = [{"foot": fs["foot"], "x": fs["x"]} for fs in plan.meta["footsteps"][2:]]  # no y, no timings
    mine = replan_walk(plan, 2.1, footsteps=[Footstep(**f) for f in tables])
    theirs = replan_walk(plan, 2.1, footsteps=tables)
    np.testing.assert_array_equal(mine.q, theirs.q)
    lateral = load_robot("g1").foot_lateral
    assert [fs["y"] for fs in mine.meta["footsteps"] if fs["step"] > 0][-len(tables):] == \
        [lateral[f["foot"]] for f in tables]  # the feet's standing offsets, not 0
    with pytest.raises(walkgen.ConfigError, match=r"replan: footstep 2: 'foot' must be 'left' or 'right'"):
        replan_walk(plan, 2.1, footsteps=[tables[0], {**tables[1], "foot": "up"}])  # numbered once, rightly


def test_a_replanned_plan_file_is_replanned_at_its_first_sample_from_its_recorded_previous_node(default_plan,
                                                                                               tmp_path):
    """A replanned plan.csv starts moving; its plan.json records the node before its first sample, which
    gives the velocity there: a replan at that first sample reproduces the plan (it was refused: "whose
    velocity there the file does not hold"). Without that record it is still refused."""
    import json

    plan, _ = default_plan
    replanned = walkgen.replan(plan, 2.1)
    replanned.write(tmp_path)
    again = walkgen.replan(tmp_path / "plan.csv", 2.1)
    assert again.meta["solver"]["newton_iterations"] == 0
    np.testing.assert_allclose(again.q, replanned.q, atol=1e-12)
    np.testing.assert_allclose(again.v[0], replanned.v[0], atol=1e-9)
    meta = json.loads((tmp_path / "plan.json").read_text())
    del meta["replan"]["previous_node"]
    (tmp_path / "plan.json").write_text(json.dumps(meta))
    with pytest.raises(ReplanError, match="is the first sample of a replanned plan.csv"):
        walkgen.replan(tmp_path / "plan.csv", 2.1)


def test_a_pushed_state_of_a_plan_csv_path_is_the_plans(default_plan):
    """pushed_state takes what walkgen.replan takes: a plan.csv path (a str or a Path) too; it said "a plan
    is a Plan, a PlanTable or a plan.csv path, not str"."""
    plan, path = default_plan
    t = float(plan.t[len(plan.t) // 2])
    from_plan = pushed_state(plan, t, [0.1])
    for source in (path, str(path)):
        state = pushed_state(source, t, [0.1])
        assert np.allclose(state.q, from_plan.q, atol=1e-8) and np.allclose(state.v, from_plan.v, atol=1e-6)
    with pytest.raises(walkgen.PlanFileError, match="does not exist"):
        pushed_state("no/such/plan.csv", t, [0.1])


def test_the_replan_door_refuses_what_it_cannot_do_as_walkgen_errors(default_plan, talos_plan):
    """What a new user tried: each is a WalkgenError naming the cause (they were a TypeError, a
    MemoryError, a NaN warning then a stalled solve, a footstep-range ConfigError, or accepted)."""
    plan = default_plan[0]
    with pytest.raises(walkgen.ConfigError, match="unknown option 'horzion'; the options are .*horizon"):
        walkgen.replan(plan, 2.6, horzion=2)
    with pytest.raises(walkgen.ReplanError, match="progress is a function of one message"):
        walkgen.replan(plan, 2.6, progress=5)
    with pytest.raises(walkgen.ResourceError, match=r"settle = 1e\+09 s stands 2e\+11 samples, which need about .* GB"):
        walkgen.replan(plan, 2.6, horizon=2, settle=1e9)  # before its grid (1.5 TiB) is made
    k = int(round(2.1 / (plan.t[1] - plan.t[0])))
    with pytest.raises(walkgen.ReplanError, match="the keys 'q' and 'v' \\(and no other\\), got \\['a', 'q', 'v'\\]"):
        walkgen.replan(plan, 2.1, {"q": plan.q[k], "v": plan.v[k], "a": plan.v[k]})
    with pytest.raises(walkgen.NotCapturableError, match="DCM .* off the plan's by x \\+\\d+ mm"):
        walkgen.replan(plan, 2.1, pushed_state(plan, 2.1, [1e6]))  # a step past any place a footstep can be
    talos = talos_plan[0]
    k = int(round(2.1 / (talos.t[1] - talos.t[0])))
    q = talos.q[k].copy()
    q[3:7] = 0.0  # a base quaternion of zeros
    with pytest.raises(walkgen.ReplanError, match="not a unit quaternion"):
        walkgen.replan(talos, 2.1, (q, talos.v[k]))
    with pytest.raises(walkgen.NotCapturableError, match="footsteps = \\[\\] ends the walk in the support it is in"):
        walkgen.replan(talos, 2.55, footsteps=[])  # mid double support: the walk cannot stop there


def test_a_replanned_plan_in_memory_is_replanned_at_its_first_sample_and_records_its_latency(default_plan):
    """A replanned Plan holds the state's velocity at its first sample: replanned there from its own
    state it reproduces itself with no Newton step, as its written plan.csv does (it was refused,
    naming a file the user never wrote); meta["replan"] records the latency it was made with."""
    plan = default_plan[0]
    new = walkgen.replan(plan, 2.1, pushed_state(plan, 2.1, [0.1]), latency=0.05)
    assert new.meta["replan"]["latency_s"] == 0.05 and new.meta["replan"]["takes_effect_s"] == pytest.approx(2.15)
    again = walkgen.replan(new, 2.1)
    assert again.meta["solver"]["newton_iterations"] == 0
    assert np.array_equal(again.q, new.q) and np.array_equal(again.v, new.v)
