"""Walks on velocity commands (issue 22 item 1): the stepping model against the straight walk and
closed-form paths, the limits against the footstep checks they stand for, every door (TOML, dict,
WalkDescription, the API's keywords, the command line) and bad commands refused with their cause.
The MuJoCo replay of a command walk is the example ``talos_commands`` (tests/test_footsteps.py)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from helpers import run_main

import walkgen
from walkgen.errors import ConfigError, RobotFileError, UnreachableStepError
from walkgen.models.registry import load_robot
from walkgen.planner import WalkDescription, make_dae, plan_walk
from walkgen.planner.commands import Command, CommandSchedule, HolonomicStepper, StepLimits
from walkgen.planner.feasibility import check_placement, check_walk

TOL = 1e-12


def _walk(robot: str = "talos", commands=(), duration: float = 3.0, **kw) -> WalkDescription:
    return WalkDescription.from_mapping({"robot": robot, "command": list(commands), "duration": duration, **kw},
                                        source="test")


def _feet(walk: WalkDescription):
    return walk.footstep_list(load_robot(walk.robot).foot_lateral)


def _period(walk: WalkDescription) -> float:
    return walk.single_support + walk.double_support


def _final_path(walk: WalkDescription) -> tuple[np.ndarray, float]:
    """The point midway between the standing offsets of the two final feet, and their yaw."""
    feet = {fs.foot: fs for fs in _feet(walk)[-2:]}
    lateral = load_robot(walk.robot).foot_lateral
    yaw = feet["left"].yaw
    assert feet["right"].yaw == pytest.approx(yaw, abs=TOL)
    mid = np.array([feet["left"].x + feet["right"].x, feet["left"].y + feet["right"].y]) / 2
    offset = (lateral["left"] + lateral["right"]) / 2
    return mid - offset * np.array([-math.sin(yaw), math.cos(yaw)]), yaw


# ---------------------------------------------------------------------- the stepping model
@pytest.mark.parametrize("robot", ["paper_biped", "talos"])
def test_a_straight_command_gives_the_straight_walks_footsteps(robot):
    straight = WalkDescription(robot=robot)
    ts = _period(straight)
    walk = _walk(robot, [{"vx": straight.step_length / ts}], (straight.steps - 1) * ts)
    got, want = _feet(walk), _feet(straight)
    assert walk.n_steps == len(got) == len(want)
    for a, b in zip(got, want):
        assert (a.foot, a.z, a.single_support, a.double_support) == (b.foot, b.z, b.single_support, b.double_support)
        assert max(abs(a.x - b.x), abs(a.y - b.y), abs(a.yaw - b.yaw)) <= TOL


def test_the_paper_walk_on_a_command_is_the_paper_walk(default_plan):
    """The planned motion too: the footprints are the same, so is every sample (and the ZMP is exact)."""
    plan, _ = default_plan
    straight = WalkDescription()
    ts = _period(straight)
    commanded = plan_walk(_walk("paper_biped", [{"vx": straight.step_length / ts}], (straight.steps - 1) * ts))
    assert commanded.max_zmp_error() <= 1e-9
    assert np.max(np.abs(commanded.q - plan.q)) <= 1e-9
    assert commanded.meta["walk"]["commands"]["command"][0]["vx"] == pytest.approx(straight.step_length / ts)


@pytest.mark.parametrize("wz", [0.2, -0.2])
def test_a_turn_in_place_sums_to_the_commanded_yaw(wz):
    walk = _walk("talos", [{"wz": wz}], 3.0)
    feet = _feet(walk)
    ts = _period(walk)
    assert feet[0].foot == ("left" if wz > 0 else "right")  # the hip on the turning side opens first
    assert [fs.yaw for fs in feet[:-1]] == pytest.approx([wz * ts * k for k in range(1, len(feet))], abs=TOL)
    centre, yaw = _final_path(walk)
    assert yaw == pytest.approx(wz * 3.0, abs=TOL)
    assert np.abs(centre).max() <= TOL  # in place: the path's point never moved


@pytest.mark.parametrize("vy", [0.02, -0.02])
def test_side_steps_lead_with_the_foot_on_the_side_of_motion(vy):
    walk = _walk("talos", [{"vy": vy}], 4.0)
    feet = _feet(walk)
    robot = load_robot("talos")
    width = robot.foot_lateral["left"] - robot.foot_lateral["right"]
    assert feet[0].foot == ("left" if vy > 0 else "right")
    assert all(abs(fs.x) <= TOL and fs.yaw == 0.0 for fs in feet)
    centre, _ = _final_path(walk)
    assert centre == pytest.approx([0.0, vy * 4.0], abs=TOL)
    y = {"left": robot.foot_lateral["left"], "right": robot.foot_lateral["right"]}
    spreads = []
    for fs in feet:
        y[fs.foot] = fs.y
        spreads.append(y["left"] - y["right"])
    # the stance width, opened and closed by one step period's motion, then back to the stance width
    assert spreads[:-1] == pytest.approx([width + (-1) ** k * abs(vy) * _period(walk) for k in range(len(feet) - 1)],
                                         abs=TOL)
    assert spreads[-1] == pytest.approx(width, abs=TOL)


def test_a_schedule_walks_its_path():
    """Forward, turn in place, side steps, stop, forward, with changes inside step periods: the
    feet end side by side on the closed-form path (pieces of constant command)."""
    schedule = [{"t": 0.0, "vx": 0.15}, {"t": 1.5, "wz": 0.25}, {"t": 3.5, "vy": 0.02}, {"t": 5.0},
                {"t": 6.0, "vx": 0.1}]
    walk = _walk("talos", schedule, 8.0)
    x, y, yaw = 0.15 * 1.5, 0.0, 0.25 * 2.0  # forward 1.5 s, turn 2 s
    x, y = x - math.sin(yaw) * 0.02 * 1.5, y + math.cos(yaw) * 0.02 * 1.5  # sideways 1.5 s, stop 1 s
    x, y = x + math.cos(yaw) * 0.1 * 2.0, y + math.sin(yaw) * 0.1 * 2.0  # forward 2 s
    centre, final_yaw = _final_path(walk)
    assert final_yaw == pytest.approx(yaw, abs=TOL)
    assert centre == pytest.approx([x, y], abs=TOL)
    assert walk.n_steps == len(_feet(walk)) == 8 + 1
    feet = _feet(walk)  # the stop (t = 5..6 s) steps in place: footstep 6 comes beside footstep 5
    lateral = load_robot("talos").foot_lateral
    across = (lateral[feet[5].foot] - lateral[feet[4].foot]) * np.array([-math.sin(yaw), math.cos(yaw)])
    assert feet[5].yaw == feet[4].yaw == pytest.approx(yaw, abs=TOL)
    assert np.array([feet[5].x - feet[4].x, feet[5].y - feet[4].y]) == pytest.approx(across, abs=TOL)
    check_walk(dae := make_dae(walk), dae.gait.times())  # and every footstep passes the footstep checks


def test_a_duration_between_touchdowns_ends_the_path_there():
    walk = _walk("talos", [{"vx": 0.1}], 2.5)
    assert walk.n_steps == 3 + 1  # the third period is cut short: its footstep lands 0.05 m on
    assert [fs.x for fs in _feet(walk)] == pytest.approx([0.1, 0.2, 0.25, 0.25], abs=TOL)


def test_each_footstep_follows_from_the_stance_foot_alone():
    """What a replanner needs: from any touchdown, the stance foot and the schedule from then on
    give the same next footstep as the whole walk did."""
    walk = _walk("talos", [{"vx": 0.1, "wz": 0.1}, {"t": 2.5, "vy": -0.02}], 5.0)
    schedule = walk.commands
    stepper = HolonomicStepper(load_robot("talos").foot_lateral, _period(walk))
    steps = stepper.footsteps(schedule, walk.first_foot)
    for k in range(1, len(steps) - 1):
        stance = steps[k - 1]
        again = stepper.next_footstep(schedule, stance.foot, (stance.x, stance.y, stance.yaw), stance.t)
        assert again.foot == steps[k].foot and again.t == steps[k].t
        assert (again.x, again.y, again.yaw) == pytest.approx((steps[k].x, steps[k].y, steps[k].yaw), abs=TOL)


# ---------------------------------------------------------------------- limits
def test_the_forward_limit_is_the_reach_check_of_robot_check():
    """Two computations of the same reach: the annuli in closed form, and robot check's bisection
    over straight walks through the planner's reach check (1 mm)."""
    from walkgen.robot_check import step_reach

    for name in ("talos", "g1", "paper_biped"):
        robot, walk = load_robot(name), WalkDescription(robot=name)
        assert StepLimits.of(robot, walk).forward.value == pytest.approx(step_reach(robot, walk), abs=2e-3)


@pytest.mark.parametrize("axis", ["vy", "wz"])
def test_the_collision_limits_are_where_the_footstep_check_refuses(axis):
    """Talos's soles are 4 cm apart standing: a side step or a turn in place at 99 % of the limit
    passes the placement check; at 101 % the command is refused, and the same footsteps given
    as footsteps are refused by the placement check (the limit is the check's, not a guess)."""
    robot = load_robot("talos")
    limits = StepLimits.of(robot, WalkDescription(robot="talos"))
    limit = limits.sideways if axis == "vy" else limits.turn
    assert "apart" in limit.why  # the collision margin is what binds on Talos (hip yaw allows 0.6 rad)
    ts = 1.0
    ok = _walk("talos", [{axis: 0.99 * limit.value / ts}], 3.0)
    dae = make_dae(ok)
    check_walk(dae, dae.gait.times())
    with pytest.raises(ConfigError, match=rf"command 1 \(t = 0 s.*beyond the robot's {limit.name} "
                                          rf"{limit.value:.3f} .* by 0\.00[0-9]*[23]"):
        _walk("talos", [{axis: 1.01 * limit.value / ts}], 3.0)
    beyond = CommandSchedule((Command(**{axis: 1.01 * limit.value / ts}),), 3.0)
    steps = HolonomicStepper(robot.foot_lateral, ts).footsteps(beyond, "left")
    as_footsteps = WalkDescription(robot="talos", footsteps=tuple(
        {"foot": p.foot, "x": p.x, "y": p.y, "yaw": p.yaw} for p in steps))
    with pytest.raises(UnreachableStepError, match="apart|overlap"):
        check_placement(make_dae(as_footsteps))


def test_a_forward_command_beyond_the_reach_is_refused_with_the_amounts():
    walk = WalkDescription(robot="talos")
    reach = StepLimits.of(load_robot("talos"), walk).forward.value
    with pytest.raises(ConfigError) as exc:
        _walk("talos", [{"vx": 0.1}, {"t": 2.0, "vx": reach + 0.05}], 4.0)
    msg = str(exc.value)
    assert "command 2 (t = 2 s" in msg and "max_step_forward" in msg and f"{reach:.3f} m" in msg
    assert "by 0.05 m (0.05 m/s)" in msg


def test_the_hip_yaw_limit_is_where_the_turn_check_refuses(tmp_path):
    """With soles 5 cm long (a robot file of Talos's with shorter soles) the feet no longer collide
    when they splay, and the hip-yaw joints bound a turn: each foot turns half the step from the
    base, so the limit is twice the smaller hip margin; at 99 % the walk passes every footstep
    check, at 101 % the command is refused and the same footsteps fail the turn check."""
    from walkgen.models.registry import builtin_files
    from walkgen.planner.feasibility import check_turn

    path = tmp_path / "talos_short_soles.toml"
    path.write_text(builtin_files()["talos"].read_text().replace("sole_length = 0.21", "sole_length = 0.05", 1))
    robot, spec = load_robot(str(path)), str(path)
    limit = StepLimits.of(robot, WalkDescription(robot=spec)).turn
    assert "hip's yaw range" in limit.why and limit.value == pytest.approx(2 * (0.349066 - 0.05), abs=1e-5)
    ok = _walk(spec, [{"wz": 0.99 * limit.value}], 3.0)
    check_walk(dae := make_dae(ok), dae.gait.times())
    with pytest.raises(ConfigError, match="max_step_turn 0.598 rad"):
        _walk(spec, [{"wz": 1.01 * limit.value}], 3.0)
    beyond = CommandSchedule((Command(wz=1.01 * limit.value),), 3.0)
    steps = HolonomicStepper(robot.foot_lateral, 1.0).footsteps(beyond, "left")
    as_footsteps = WalkDescription(robot=spec, footsteps=tuple(
        {"foot": p.foot, "x": p.x, "y": p.y, "yaw": p.yaw} for p in steps))
    dae = make_dae(as_footsteps)
    with pytest.raises(UnreachableStepError, match="hip's yaw range"):
        check_turn(dae, dae.gait.times())


def test_a_combination_within_each_limit_is_refused_by_the_footstep_checks_naming_the_command(tmp_path):
    """Side steps and a turn, each within its limit, together bring the soles 8.8 mm close: the
    placement check refuses footstep 2, and the message names the command that made it."""
    data = {"robot": "talos", "command": [{"vx": 0.1}, {"t": 1.0, "vx": 0.1, "vy": 0.02, "wz": 0.2}],
            "duration": 3.0}
    with pytest.raises(UnreachableStepError, match=r"footstep 2 .* only [0-9.]+ mm apart.*; footstep 2 is made by "
                                                   r"command 2 \(t = 1 s: vx = 0.1 m/s, vy = 0.02 m/s, wz = 0.2 "
                                                   r"rad/s\) over command time 1-2 s"):
        walkgen.plan(data)
    r = run_main("plan", "--robot", "talos", "--velocity", "0.5,0,0", "--duration", "2", "-o", tmp_path / "o", "-q")
    assert r.returncode == 2 and "too long for its timing" in r.stderr and "made by command 1 (t = 0 s" in r.stderr


def test_limits_from_the_robot_file(tmp_path):
    from walkgen.models.registry import builtin_files

    text = builtin_files()["talos"].read_text()
    path = tmp_path / "talos_limited.toml"
    path.write_text(text.replace("[walk]\n", "[walk]\nmax_step_turn = 0.1\nmin_foot_gap = 0.02\n", 1))
    robot = load_robot(str(path))
    limits = StepLimits.of(robot, WalkDescription(robot=str(path)))
    assert limits.turn.value == 0.1 and limits.turn.why == "the robot file's [walk]"
    assert limits.sideways.value == pytest.approx(0.17 - 0.13 - 0.02, abs=1e-3)  # the wider gap
    with pytest.raises(ConfigError, match="max_step_turn 0.100 rad"):
        _walk(str(path), [{"wz": 0.15}], 2.0)
    for bad, match in (("max_step_turn = -1", "'max_step_turn' must be a positive number"),
                       ("max_step_forward = \"far\"", "'max_step_forward' must be a positive number")):
        path.write_text(text.replace("[walk]\n", f"[walk]\n{bad}\n", 1))
        with pytest.raises(RobotFileError, match=match):
            load_robot(str(path))
    # A gap below the footstep check's is the planner's to judge, when a command walk asks for the limits.
    path.write_text(text.replace("[walk]\n", "[walk]\nmin_foot_gap = 0.001\n", 1))
    with pytest.raises(ConfigError, match="talos_limited.toml.*'min_foot_gap' = 0.001 m is below"):
        StepLimits.of(load_robot(str(path)), WalkDescription(robot=str(path)))


# ---------------------------------------------------------------------- doors
def test_every_door_gives_the_same_walk(tmp_path):
    commands = [{"t": 0.0, "vx": 0.1}, {"t": 2.0, "wz": 0.2}]
    path = tmp_path / "walk.toml"
    path.write_text('robot = "talos"\nduration = 4.0\n[[command]]\nvx = 0.1\n[[command]]\nt = 2.0\nwz = 0.2\n')
    schedule = CommandSchedule((Command(vx=0.1), Command(t=2.0, wz=0.2)), 4.0)
    walks = [WalkDescription.from_toml(path),
             walkgen.walk_description({"robot": "talos", "command": commands, "duration": 4.0}),
             walkgen.walk_description(robot="talos", commands=commands, duration=4.0),
             walkgen.walk_description(robot="talos", commands=[Command(vx=0.1), Command(t=2.0, wz=0.2)],
                                      duration=4.0),
             walkgen.walk_description(WalkDescription(robot="talos", commands=schedule)),
             WalkDescription.from_mapping(WalkDescription(robot="talos", commands=schedule).to_dict())]
    assert all(w == walks[0] for w in walks)
    assert walks[0].commands == schedule
    # commands given to the API replace a file's; a description's timing changes the footsteps they make
    assert walkgen.walk_description(path, commands=[{"wz": 0.1}]).commands == CommandSchedule((Command(wz=0.1),), 4.0)
    assert walkgen.Command is Command
    slower = walkgen.walk_description(walks[0], single_support=1.0)
    assert slower.commands == schedule and _feet(slower)[0].x == pytest.approx(0.1 * 1.2)


def test_command_objects_check_their_numbers():
    with pytest.raises(ConfigError, match="Command key 'vx' must be a finite number, got 'fast'"):
        Command(vx="fast")
    with pytest.raises(ConfigError, match="'duration' must be positive"):
        CommandSchedule((Command(vx=0.1),), -1.0)
    with pytest.raises(ConfigError, match="a command schedule is a non-empty tuple of Command"):
        CommandSchedule([{"vx": 0.1}], 2.0)
    with pytest.raises(ConfigError, match="walk key 'commands' must be a CommandSchedule"):
        WalkDescription(robot="talos", commands=[{"vx": 0.1}])


def test_the_command_line_plans_a_velocity(tmp_path):
    r = run_main("plan", "--velocity", "0.45,0,0", "--duration", "2.4", "-o", tmp_path / "out", "-q")
    assert r.returncode == 0, r.stderr
    table = walkgen.read_plan(tmp_path / "out" / "plan.csv")
    assert table.meta["walk"]["commands"] == {"duration": 2.4, "command": [{"t": 0.0, "vx": 0.45, "vy": 0.0,
                                                                            "wz": 0.0}]}
    assert [round(f["x"], 12) for f in table.meta["footsteps"] if f["step"]] == [0.36, 0.72, 1.08, 1.08]
    assert re.search(r"^\s*steps\s+4$", r.stdout, flags=re.M)  # the summary counts the footsteps made


BAD = [
    ({"command": [{"vx": "fast"}], "duration": 2.0}, "command 1: key 'vx' must be a finite number, got 'fast'"),
    ({"command": [{"vx": 0.1}], "duration": -1.0}, "'duration' must be positive"),
    ({"command": [{"vx": 0.1}]}, "needs a 'duration'"),
    ({"duration": 2.0}, "'duration' = 2.0 is the length of a command schedule"),
    ({"command": [{"vx": 0.1}, {"t": 2.0}, {"t": 1.0}], "duration": 3.0},
     r"command 3 \(t = 1 s.*command times must increase; t = 1 s is not after command 2's t = 2 s"),
    ({"command": [{"vx": 0.1}, {"t": 2.0}, {"t": 2.0}], "duration": 3.0}, "command times must increase"),
    ({"command": [{"t": 1.0, "vx": 0.1}], "duration": 3.0}, "the first command must start at t = 0"),
    ({"command": [{"vx": 0.1}, {"vx": 0.2}], "duration": 3.0}, "command 2: missing key 't'"),
    ({"command": [{"vx": 0.1}, {"t": 2.0}], "duration": 2.0}, "'duration' = 2 s must be after the last command"),
    ({"command": [{"v": 0.1}], "duration": 2.0}, "command 1: unknown key 'v'; valid keys: t, vx, vy, wz"),
    ({"command": [{"vx": 0.1}], "duration": 2.0, "steps": 4}, "'steps' belongs to a straight walk"),
    ({"command": [{"vx": 0.1}], "duration": 2.0, "footstep": [{"foot": "left", "x": 0.1}]},
     "either \\[\\[footstep\\]\\] tables or \\[\\[command\\]\\] tables"),
    ({"command": [{"vx": 0.1, "vy": 0.1}], "duration": 2.0, "robot": "paper_biped"},
     "robot 'paper_biped' is planar .* neither side-step nor turn"),
    ({"command": [{"vx": 0.1}, {"t": 1.0, "wz": 0.3}], "duration": 2.0, "robot": "paper_biped"},
     r"command 2 \(t = 1 s.*is planar"),
    ({"command": [{"wz": 0.5}], "duration": 2.0, "robot": "talos"},
     r"command 1 \(t = 0 s.*0\.5 rad per step period .* max_step_turn 0\.283 rad .* by 0\.217 rad"),
]


@pytest.mark.parametrize("data, match", BAD)
def test_bad_commands_are_refused_through_the_api(data, match):
    with pytest.raises(ConfigError, match=match):
        walkgen.plan({"robot": "talos", **data})


@pytest.mark.parametrize("data, match", BAD)
def test_bad_commands_exit_2_from_a_walk_file(data, match, tmp_path):
    import re

    lines = [f"robot = {data.get('robot', 'talos')!r}".replace("'", '"')]
    if "duration" in data:
        lines.append(f"duration = {data['duration']}")
    if "steps" in data:
        lines.append(f"steps = {data['steps']}")
    for table in ("command", "footstep"):
        for item in data.get(table, []):
            lines.append(f"[[{table}]]")
            lines += [f"{k} = {v!r}".replace("'", '"') for k, v in item.items()]
    path = tmp_path / "walk.toml"
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    r = run_main("plan", path, "-o", out, "-q")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert re.search(match, r.stderr), r.stderr
    assert not out.exists()


@pytest.mark.parametrize("args, match", [
    (["--velocity", "0.1,0"], "--velocity '0.1,0': expected three numbers VX,VY,WZ"),
    (["--velocity", "a,b,c", "--duration", "2"], "expected three numbers"),
    (["--velocity", "0.1,0,0"], "--velocity needs --duration"),
    (["--duration", "2"], "--duration is the length of a command schedule"),
    (["--velocity", "0.1,0.1,0", "--duration", "2"], "robot 'paper_biped' is planar"),
    (["--velocity", "0.1,0,0", "--duration", "-2"], "'duration' must be positive"),
    (["--velocity", "0.1,0,0", "--duration", "2", "--steps", "3"], "'steps' belongs to a straight walk"),
    (["--velocity", "0.1,0,0.6", "--duration", "2", "--robot", "talos"], r"command 1 \(t = 0 s.*max_step_turn"),
])
def test_bad_velocity_flags_exit_2(args, match, tmp_path):
    import re

    out = tmp_path / "out"
    r = run_main("plan", *args, "-o", out, "-q")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert re.search(match, r.stderr), r.stderr
    assert not out.exists()


# ---------------------------------------------------------------------- any schedule
_SPEEDS = {"vx": (-0.3, 0.3), "vy": (-0.035, 0.035), "wz": (-0.32, 0.32)}  # Talos: 0.030 m/s, 0.283 rad/s


def _schedules():
    from hypothesis import strategies as st

    command = st.fixed_dictionaries({k: st.floats(*bounds, allow_nan=False) for k, bounds in _SPEEDS.items()})
    gaps = st.lists(st.floats(0.05, 2.0), min_size=0, max_size=3)
    return st.tuples(st.lists(command, min_size=4, max_size=4), gaps, st.floats(0.05, 3.0))


def test_any_schedule_is_planned_or_refused_with_its_cause():
    """Random schedules on Talos (speeds within and beyond the limits, changes at any time): either
    a ConfigError naming a command, or footsteps that turn by the integral of wz, end side by side
    one stance width apart, and re-read from any stance foot give the same next footstep."""
    from hypothesis import HealthCheck, given, settings

    robot = load_robot("talos")
    lateral = robot.foot_lateral
    seen = {"refused": 0, "walked": 0}

    @settings(max_examples=40, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(_schedules())
    def check(case):
        speeds, gaps, tail = case
        times = np.cumsum([0.0, *gaps])
        commands = [{"t": float(t), **speeds[i]} for i, t in enumerate(times)]
        duration = float(times[-1] + tail)
        try:
            walk = _walk("talos", commands, duration)
        except ConfigError as exc:
            assert re.match(r"test: |command \d+ \(t = ", str(exc)), str(exc)
            seen["refused"] += 1
            return
        seen["walked"] += 1
        feet = _feet(walk)
        assert len(feet) == walk.n_steps
        turned = sum(c["wz"] * (min(e, duration) - c["t"])
                     for c, e in zip(commands, [*times[1:], duration]))
        last = {fs.foot: fs for fs in feet[-2:]}
        assert last["left"].yaw == last["right"].yaw == pytest.approx(turned, abs=1e-9)
        apart = np.array([last["left"].x - last["right"].x, last["left"].y - last["right"].y])
        yaw = last["left"].yaw
        width = lateral["left"] - lateral["right"]
        assert apart == pytest.approx(width * np.array([-math.sin(yaw), math.cos(yaw)]), abs=1e-9)
        stepper = HolonomicStepper(lateral, _period(walk))
        steps = stepper.footsteps(walk.commands, walk.first_foot)
        k = len(steps) // 2
        again = stepper.next_footstep(walk.commands, steps[k - 1].foot, (steps[k - 1].x, steps[k - 1].y,
                                                                          steps[k - 1].yaw), steps[k - 1].t)
        assert (again.x, again.y, again.yaw) == pytest.approx((steps[k].x, steps[k].y, steps[k].yaw), abs=1e-12)

    check()
    assert min(seen.values()) >= 10, seen  # both outcomes were tried
