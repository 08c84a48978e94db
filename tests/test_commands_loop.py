"""Commands changed mid-walk in the replay loop (walkgen.validation.commanded): a schedule the plan
did not know changes the remaining footsteps at the next touchdown, the robot walks them in
MuJoCo, validation.json lists the change; bad schedules are refused before the replay through
every door. Short walks (3 s of walking, one change); the 30 s examples are in
test_commands_long.py (marked ``long``)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import walkgen
from walkgen.cli import main
from walkgen.errors import ConfigError, WalkgenError
from walkgen.planner.commands import CommandSchedule
from walkgen.validation.commanded import CommandChange, CommandSource, commands_option
from walkgen.validation.replanning import DEFAULT_REPLAN_BUDGET

#: robot -> (the plan's command, the teleoperator's change at t = 0.5 s, walking time [s])
SHORT = {"talos": ({"vx": 0.15}, {"t": 0.5, "vx": 0.05, "wz": 0.25}, 3.0),
         "g1": ({"vx": 0.15}, {"t": 0.5, "vy": 0.05}, 2.7)}
#: [m] the base's largest sideways sway from the path between the feet (measured: Talos 74 mm, G1 104 mm)
SWAY = {"talos": 0.09, "g1": 0.12}
RECORD_KEYS = set(CommandChange.__dataclass_fields__) - {"replan"}


def _short_run(tmp_path_factory, robot: str):
    from conftest import once_per_session

    def make():
        first, change, duration = SHORT[robot]
        plan = walkgen.plan({"robot": robot, "command": [first], "duration": duration})
        out = tmp_path_factory.mktemp(f"commands_loop_{robot}")
        plan.write(out)
        result = walkgen.validate(plan, stabilizer=True, replan=True, commands=[first, change])
        result.write(out)
        return plan, result, out

    return once_per_session(tmp_path_factory, f"commands_loop_{robot}", make)


@pytest.fixture(scope="module", params=sorted(SHORT))
def short_run(request, tmp_path_factory):
    return request.param, *_short_run(tmp_path_factory, request.param)


@pytest.fixture(scope="module")
def talos_run(tmp_path_factory):
    return "talos", *_short_run(tmp_path_factory, "talos")


def _mirror(fs: dict, lateral: dict) -> np.ndarray:
    """The path point of a footstep: its sole moved across by minus its standing lateral offset."""
    yaw = fs["yaw"]
    return np.array([fs["x"] + math.sin(yaw) * lateral[fs["foot"]], fs["y"] - math.cos(yaw) * lateral[fs["foot"]],
                     yaw])


def test_a_changed_command_changes_the_footsteps_at_the_next_touchdown_and_the_robot_walks_them(short_run):
    """One change, at the first touchdown after t = 0.5 s; the regenerated footsteps lie on the
    path of the old command up to that touchdown and of the new one after it (the commanded twist
    integrated: each footstep's path point at its touchdown); the replan took them; in MuJoCo the
    robot walked, followed the plans it tracked, and its feet ended on the last two commanded
    footsteps."""
    from walkgen.models.registry import load_robot

    robot_name, plan, result, _ = short_run
    robot = load_robot(robot_name)
    first, change, duration = SHORT[robot_name]
    walk = plan.meta["walk"]
    period = walk["single_support"] + walk["double_support"]
    stand = walk["stand_before"]
    assert result.walked and result.followed_plan, result.verdict
    (ch,) = result.command_changes
    assert ch["command_time_s"] == pytest.approx(period, abs=1e-9)  # the first touchdown after 0.5 s
    assert ch["t_s"] == pytest.approx(stand + period, abs=1e-9)
    full = [{"t": 0.0, "vx": 0.0, "vy": 0.0, "wz": 0.0, **c} for c in (first, change)]
    assert ch["arrived"] == full and ch["command"] == full[1]  # both sent before the first touchdown
    assert ch["outcome"] == "replanned"
    assert ch["effect_t_s"] == pytest.approx(ch["t_s"] + DEFAULT_REPLAN_BUDGET, abs=plan.meta["walk"]["sample_period"])
    # the path the loop walks: the first command up to the touchdown, the new one from it
    applied = CommandSchedule.from_input([first, {**change, "t": period}], duration)
    after = ch["footsteps_after"]
    assert [fs["step"] for fs in after] == list(range(2, 2 + len(after)))
    assert len(after) == len(ch["footsteps_before"])  # the same walking time: as many footsteps
    for fs in after[:-1]:  # the last brings the feet side by side
        tau = fs["touch_down_s"] - stand
        assert _mirror(fs, robot.foot_lateral) == pytest.approx(applied.path([tau])[0], abs=1e-9)
    before = {fs["step"]: fs for fs in ch["footsteps_before"]}
    moved = max(math.hypot(fs["x"] - before[fs["step"]]["x"], fs["y"] - before[fs["step"]]["y"]) for fs in after)
    assert moved > 0.05  # the change is not a no-op
    (replan,) = [r for r in result.replans if abs(r["t_s"] - ch["t_s"]) < 1e-9]
    for planned, commanded in zip(replan["footsteps_after"], after):
        assert planned["x"] == pytest.approx(commanded["x"], abs=1e-9)
        assert planned["yaw"] == pytest.approx(commanded["yaw"], abs=1e-9)
    # in MuJoCo the soles end on the last two commanded footsteps
    last = {fs["foot"]: fs for fs in after[-2:]}
    for i, side in enumerate(("left", "right")):
        assert result.sim.sole[-1, i, :2] == pytest.approx([last[side]["x"], last[side]["y"]], abs=0.02)
    # MuJoCo's base path against the path the loop stepped (each command from its touchdown): at
    # rest where it ends, within the sway over the stance feet along the way
    m = result.metrics
    stepped = {k: v for k, v in m.items() if k.startswith("stepped_")}
    assert m["stepped_end_position_m"] < 0.01 and abs(m["stepped_end_heading_rad"]) < 0.01, stepped
    assert m["stepped_path_max_m"] < SWAY[robot_name], stepped


def test_the_record_lists_every_change_in_validation_json(short_run):
    """validation.json holds the schedule in force (its duration the plan's walking time) and each
    change: touchdown, command time, the commands that arrived, the stance, the footsteps before
    (the plan's) and after, the replan's outcome and effect time."""
    robot_name, plan, result, out = short_run
    data = json.loads((out / "validation.json").read_text())
    first, change, duration = SHORT[robot_name]
    assert data["options"]["commands"]["duration"] == pytest.approx(duration)
    assert [c["t"] for c in data["options"]["commands"]["command"]] == [0.0, change["t"]]
    (ch,) = data["command_changes"]
    assert set(ch) == RECORD_KEYS
    landing = [fs for fs in plan.meta["footsteps"] if fs["step"] >= 1 and fs["touch_down_s"] > ch["t_s"] + 1e-9]
    assert [(fs["step"], fs["x"], fs["y"]) for fs in ch["footsteps_before"]] == \
        [(fs["step"], fs["x"], fs["y"]) for fs in landing]
    assert ch["stance"]["step"] == 1 and ch["effect_t_s"] is not None
    import io
    import re

    from walkgen.validation import print_validation_table

    text = io.StringIO()
    print_validation_table(result, file=text)
    assert re.search(r"command changes +1 \(1 replanned\); the walk ends [0-9.]+ mm from where the stepped",
                     text.getvalue())


def test_the_recording_shows_the_command_and_the_replanned_footsteps(talos_run, tmp_path):
    """walk.rrd of the replay (Talos's: the drawing is the robots' same code): the command arrow at
    the base from the start of walking, the commanded footsteps from the touchdown of each change,
    the replanned ones from each replan."""
    from test_viz import _read_rrd

    from walkgen.viz.commands import ARROW_PERIOD
    from walkgen.viz.recording import record_plan

    _, plan, result, out = talos_run
    _, times = _read_rrd(record_plan(out / "plan.csv", out, tmp_path / "walk.rrd"))
    changes = np.round(np.array([c["t_s"] for c in result.command_changes]) * 1e9).astype(np.int64)
    assert np.array_equal(times["/world/commanded/footsteps"], changes)
    arrows = times["/world/command"] * 1e-9
    assert arrows[0] == pytest.approx(plan.meta["walk"]["stand_before"], abs=ARROW_PERIOD)
    assert np.allclose(np.diff(arrows), ARROW_PERIOD, atol=1e-6) and arrows[-1] > result.sim.t[-1] - ARROW_PERIOD
    assert times["/world/replans/footsteps"] is not None


def test_the_paths_figure_draws_commanded_against_walked(talos_run, tmp_path):
    from walkgen.models.registry import load_robot
    from walkgen.planner.plan import read_plan_csv
    from walkgen.viz.commands import paths_figure
    from walkgen.viz.trace import read_validation

    robot_name, _, _, out = talos_run
    table = read_plan_csv(out / "plan.csv")
    path = paths_figure([(robot_name, table, read_validation(out, table.sha256), load_robot(robot_name))],
                        tmp_path / "paths.png")
    assert path.stat().st_size > 10_000


def test_a_planar_robots_command_change_is_replanned_at_its_touchdown(default_plan):
    """The paper biped (planar) on its default walk (0.36 m steps: vx = 0.45 m/s at its 0.8 s
    period), slowed to 0.2 m/s at t = 0.8 s: the change acts at the first touchdown (t = 1.8 s),
    its footsteps 0.16 m apart along x and replanned, and the robot walks onto them. Before, every
    replan of a planar robot's regenerated footsteps was refused for the y they carried ("key 'y'
    is for 3D robots") and the walk went on unchanged."""
    plan, _ = default_plan
    result = walkgen.validate(plan, stabilizer=True, replan=True, commands=[{"vx": 0.45}, {"t": 0.8, "vx": 0.2}])
    assert result.walked and result.followed_plan, result.verdict
    (ch,) = result.command_changes
    assert ch["outcome"] == "replanned", ch["message"]
    assert ch["t_s"] == pytest.approx(1.8, abs=1e-9) and ch["command_time_s"] == pytest.approx(0.8, abs=1e-9)
    assert ch["stance"]["x"] == pytest.approx(0.36, abs=1e-12)
    after = ch["footsteps_after"]
    assert [fs["x"] for fs in after] == pytest.approx([0.52, 0.68, 0.68], abs=1e-12)  # the last: alongside
    assert all(fs["y"] == 0.0 and fs["yaw"] == 0.0 for fs in after)
    (replan,) = [r for r in result.replans if abs(r["t_s"] - ch["t_s"]) < 1e-9]
    assert [fs["x"] for fs in replan["footsteps_after"]] == pytest.approx([fs["x"] for fs in after], abs=1e-9)
    assert result.sim.sole[-1, :, 0] == pytest.approx([0.68, 0.68], abs=0.002)  # both soles on the last footsteps


# ---------------------------------------------------------------------- refused
@pytest.fixture(scope="module")
def talos_short(talos_run):
    _, plan, _, out = talos_run
    return plan, out


BAD = [
    ([{"vx": 0.15}, {"t": 0.5, "vx": 1.0}], None),  # beyond the forward limit: planning's message
    ([{"vx": 0.15}, {"t": 0.5, "wz": 0.5}], None),  # beyond the turn limit
    ([{"vx": 0.15}, {"t": 0.5, "v": 0.1}], r"command 2: unknown key 'v'; valid keys: t, vx, vy, wz"),
    ([{"vx": 0.15}, {"t": 1.0}, {"t": 0.5}], "command times must increase"),
    ([{"vx": 0.15}, {"t": 0.5, "vx": "fast"}], "command 2: key 'vx' must be a finite number"),
    ([{"t": 0.5, "vx": 0.1}], "the first command must start at t = 0"),
    ([{"vx": 0.15}, {"t": 2.5, "wz": 0.1}],
     r"command 2 \(t = 2.5 s.*comes after the last touchdown at which the commands still drive a footstep \(t = 2 s"),
    ([{"vx": 0.15}, {"t": 4.0, "wz": 0.1}], r"command 2 at t = 4 s starts after the walk's 3 s of walking"),
    ({"command": [{"vx": 0.15}], "duration": 6.0}, r"land until t = .* after the plan's last touchdown"),
    ({"command": [{"vx": 0.15}], "speed": 6.0}, r"unknown key 'speed'; valid keys: command, duration"),
    ([{"vx": 0.15}, {"t": 0.5, "vx": 0.1, "vy": 0.02, "wz": 0.2}],  # each within its limit, not together
     r"commands in the loop: footstep 2 .* mm apart.*; footstep 2 is made by command 2 \(t = 0.5 s"),
]


def _toml(data: dict) -> str:
    """A command file's text: its top-level numbers, then its [[command]] tables."""
    def value(v):
        return f'"{v}"' if isinstance(v, str) else repr(v)

    lines = [f"{k} = {value(v)}" for k, v in data.items() if k != "command"]
    for c in data.get("command", ()):
        lines += ["[[command]]", *(f"{k} = {value(v)}" for k, v in c.items())]
    return "\n".join(lines) + "\n"


def _planning_message(commands, duration=3.0) -> str:
    with pytest.raises(ConfigError) as exc:
        walkgen.plan({"robot": "talos", "command": commands, "duration": duration})
    return str(exc.value)


@pytest.mark.parametrize("commands, match", BAD)
def test_bad_commands_are_refused_before_the_replay_through_the_api(talos_short, commands, match):
    """A schedule beyond the robot's limits gets planning's own message; malformed ones, times outside
    the walk and footsteps the robot cannot make are named; all before any replay."""
    plan, _ = talos_short
    with pytest.raises(WalkgenError) as exc:
        walkgen.validate(plan, stabilizer=True, replan=True, commands=commands)
    if match is None:
        assert str(exc.value) == _planning_message(commands)
    else:
        assert pytest.importorskip("re").search(match, str(exc.value)), str(exc.value)


@pytest.mark.parametrize("commands, match", [BAD[0], BAD[2], BAD[6], BAD[8]])
def test_bad_command_files_exit_2_with_one_line_and_no_output(talos_short, tmp_path, capsys, commands, match):
    import re

    _, out = talos_short
    data = commands if isinstance(commands, dict) else {"command": commands}
    path = tmp_path / "commands.toml"
    path.write_text(_toml(data))
    code = main(["validate", str(out / "plan.csv"), "--stabilizer", "--replan", "--commands", str(path),
                 "-o", str(tmp_path / "v")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert re.search(match or "beyond the robot's max_step_forward", err), err
    assert not (tmp_path / "v" / "validation.json").exists()


def test_a_schedule_whose_footsteps_fail_the_timing_check_is_refused_before_the_replay(default_plan, tmp_path,
                                                                                        capsys):
    """The paper biped's default walk at 0.2 m/s, then 0.5 m/s from t = 1 s: the change's footstep 3
    is 0.4 m from the stance foot, longer than the pendulum allows at the 0.6 s single support (a
    plan refuses steps of 0.39 m). Refused before the replay, naming the footstep, by how much and
    the command (number and time) that made it, through the API and the command line (exit 2, one
    line, nothing written). Before, each replan of that change failed in the loop on the same
    check and the run ended "walked" with the command never followed."""
    import re

    plan, csv = default_plan
    commands = [{"vx": 0.2}, {"t": 1.0, "vx": 0.5}]
    expected = (r"commands in the loop: footstep 3 \(left foot to x = 0\.920 m\) is too long for its timing by "
                r"about 4\.6 mm: .*; footstep 3 is made by command 2 \(t = 1 s: vx = 0\.5 m/s")
    with pytest.raises(walkgen.UnreachableStepError, match=expected) as exc:
        walkgen.validate(plan, stabilizer=True, replan=True, commands=commands)
    assert exc.value.step == 3 and exc.value.excess == pytest.approx(4.6e-3, abs=1e-4)
    path = tmp_path / "commands.toml"
    path.write_text(_toml({"command": commands}))
    code = main(["validate", str(csv), "--stabilizer", "--replan", "--commands", str(path), "-o", str(tmp_path / "v")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and re.search(expected, err), err
    assert not (tmp_path / "v").exists()


def test_commands_that_cannot_act_are_refused_through_every_door(talos_short, tmp_path, capsys):
    """Commands without replanning (options, API with a list, a dict, a CommandSchedule, a path; the
    command line), a command file that is not there, a plan on terrain."""
    plan, out = talos_short
    schedule = CommandSchedule.from_input([{"vx": 0.1}], 3.0)
    path = tmp_path / "c.toml"
    path.write_text("[[command]]\nvx = 0.1\n")
    for given in ([{"vx": 0.1}], {"command": [{"vx": 0.1}]}, schedule, str(path)):
        with pytest.raises(ConfigError, match="'commands' given acts only when the loop replans"):
            walkgen.validate(plan, stabilizer=True, commands=given)
    assert main(["validate", str(out / "plan.csv"), "--stabilizer", "--commands", str(path),
                 "-o", str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err
    assert "--commands acts only when the replay replans: give --replan too" in err
    assert len(err.strip().splitlines()) == 1
    with pytest.raises(ConfigError, match="needs the stabilizer"):
        walkgen.validate(plan, replan=True, commands=[{"vx": 0.1}])
    with pytest.raises(ConfigError, match="command file"):
        walkgen.validate(plan, stabilizer=True, replan=True, commands=str(tmp_path / "missing.toml"))
    from dataclasses import replace

    from walkgen.models.registry import load_robot

    table = plan.to_table()
    meta = json.loads(json.dumps(table.meta))
    meta["footsteps"][3]["z"] = 0.05
    with pytest.raises(ConfigError, match=r"walk on flat ground; this plan walks on terrain \(footsteps \[2\]"):
        CommandSource.of(commands_option([{"vx": 0.1}]), replace(table, meta=meta), load_robot("talos"))


def test_a_single_command_table_a_repeated_or_an_empty_commands_are_refused(default_plan, tmp_path, capsys):
    """A command file's [command] (one table, not an array of tables) is refused as command = [] is,
    saying to write [[command]]; --commands given twice is refused (argparse kept the last alone); an
    empty path says so (it was read as '.'). Exit 2, one line, nothing written; the API the same."""
    plan, csv = default_plan
    one = tmp_path / "one.toml"
    one.write_text("[command]\nvx = 0.2\n")
    other = tmp_path / "other.toml"
    other.write_text("[[command]]\nvx = 0.2\n")
    for flags, message in (
            (["--commands", str(one)], f"command file {str(one)!r}: 'command' is one table ([command]); the "
                                       f"commands are an array of tables, one per command: write [[command]]"),
            (["--commands", str(other), "--commands", str(one)],
             f"--commands given 2 times ({str(other)!r}, {str(one)!r}): the loop follows one schedule; give "
             f"--commands once"),
            (["--commands", ""], "command file: the path is empty ('')")):
        code = main(["validate", str(csv), "--stabilizer", "--replan", *flags, "-o", str(tmp_path / "v")])
        err = capsys.readouterr().err.strip()
        assert code == 2 and err == f"walkgen validate: error: {message}", err
    assert not (tmp_path / "v").exists()
    with pytest.raises(ConfigError, match=r"replay option 'commands': 'command' is one table \(\[command\]\); .*"
                                          r"write \[\[command\]\]"):
        walkgen.validate(plan, stabilizer=True, replan=True, commands={"command": {"vx": 0.2}, "duration": 2.0})
    with pytest.raises(ConfigError, match=r"^command file: the path is empty \(''\)$"):
        walkgen.validate(plan, stabilizer=True, replan=True, commands="")


def test_every_door_gives_the_same_schedule(tmp_path):
    """A path, a dict, a list and a CommandSchedule give the same canonical option."""
    path = tmp_path / "c.toml"
    path.write_text("duration = 2.0\n[[command]]\nvx = 0.1\n[[command]]\nt = 1.0\nwz = 0.2\n")
    items = [{"vx": 0.1}, {"t": 1.0, "wz": 0.2}]
    forms = [commands_option(str(path)), commands_option({"command": items, "duration": 2.0}),
             commands_option(CommandSchedule.from_input(items, 2.0))]
    assert all({k: v for k, v in f.items() if k != "source"} == {k: v for k, v in forms[1].items() if k != "source"}
               for f in forms)
    assert commands_option(items)["duration"] is None and forms[0]["source"] == str(path)


def test_command_objects_mean_what_the_same_dicts_mean(default_plan):
    """A list of Command objects is the same schedule as the same list of dicts, its duration left out
    (the plan's walking time). Before, the objects' times were read as 0 and the schedule refused
    for a duration the user never gave ("'duration' = 1 s must be after the last command's time")."""
    from walkgen.models.registry import load_robot
    from walkgen.planner.commands import Command

    plan, _ = default_plan
    dicts = commands_option([{"vx": 0.2}, {"t": 1.2, "vx": 0.1}])
    objects = commands_option([Command(vx=0.2), Command(t=1.2, vx=0.1)])
    assert objects == dicts and objects["duration"] is None
    source = CommandSource.of(objects, plan.to_table(), load_robot("paper_biped"))
    assert source.schedule == CommandSource.of(dicts, plan.to_table(), load_robot("paper_biped")).schedule
    assert source.schedule.duration == pytest.approx(2.4, abs=1e-9)  # the plan's walking time


@pytest.mark.parametrize("commands, toml, match", [
    ([{"t": -1.0, "vx": 0.2}], "[[command]]\nt = -1.0\nvx = 0.2\n",
     r"command 1 \(t = -1 s: .*\): the first command must start at t = 0 \(when the walk starts\), got t = -1 s"),
    ([{"vx": 0.2}, {"t": math.inf, "vx": 0.1}], "[[command]]\nvx = 0.2\n[[command]]\nt = inf\nvx = 0.1\n",
     r"command 2: key 't' must be a finite number, got inf"),
])
def test_a_bad_command_time_is_named_when_the_duration_is_left_out(default_plan, tmp_path, capsys, commands, toml,
                                                                   match):
    """A first command before t = 0, a later one at t = inf, without a 'duration': the message names the
    command and its time, through the API and a command file (exit 2, one line). Before, both blamed
    the duration the user never gave ("'duration' must be positive [s], got 0.0", "'duration' must be
    a finite number, got inf")."""
    import re

    plan, csv = default_plan
    with pytest.raises(ConfigError, match=match):
        walkgen.validate(plan, stabilizer=True, replan=True, commands=commands)
    path = tmp_path / "commands.toml"
    path.write_text(toml)
    code = main(["validate", str(csv), "--stabilizer", "--replan", "--commands", str(path), "-o", str(tmp_path / "v")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and re.search(match, err) and "duration" not in err, err


def test_any_malformed_schedule_is_refused_with_a_config_error():
    """Hypothesis: command tables with any keys and values are either read or refused with a
    ConfigError naming the command (never another exception)."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    value = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5), st.text(max_size=3),
                      st.booleans(), st.none(), st.lists(st.integers(), max_size=2))
    table = st.dictionaries(st.sampled_from(["t", "vx", "vy", "wz", "v", "T"]), value, max_size=4)
    schedule = st.one_of(st.lists(table, max_size=4), st.fixed_dictionaries(
        {"command": st.lists(table, max_size=3)}, optional={"duration": value, "other": value}), value)

    @settings(max_examples=60, deadline=None, derandomize=True, database=None)
    @given(schedule)
    def check(data):
        try:
            out = commands_option(data)
        except ConfigError as exc:
            assert str(exc)
            return
        if out is not None:
            CommandSchedule.from_input(out["command"], out["duration"] or out["command"][-1]["t"] + 1.0)

    check()
