"""Walk descriptions say what was asked, through every door (issue 19): the round trip
TOML -> description -> to_dict -> from_mapping keeps every field of every example, what is given
explicitly wins over the robot's defaults and over ``[walk]`` tables, flags win over files, and a
description built directly gets the footstep checks a file gets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import walkgen
from walkgen.cli import main
from walkgen.errors import ConfigError
from walkgen.models.registry import ROBOTS
from walkgen.planner import WalkDescription

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples" / "walks").glob("*.toml"))


def _round_trip(walk: WalkDescription) -> WalkDescription:
    return WalkDescription.from_mapping(walk.to_dict(), source="round trip")


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_survives_its_round_trip_field_by_field(path):
    walk = WalkDescription.from_toml(path)
    again = _round_trip(walk)
    assert again.record() == walk.record()  # plan.json's "walk": every field, and which were given
    assert walkgen.walk_description(walk).record() == walk.record()
    assert again.n_steps == walk.n_steps and (len(again.footsteps) == walk.n_steps or again.commands is not None)


@pytest.mark.parametrize("robot", [None, *ROBOTS])
def test_the_defaults_survive_their_round_trip(robot):
    walk = WalkDescription() if robot is None else WalkDescription(robot=robot)
    assert _round_trip(walk).record() == walk.record()
    assert walk.given == (frozenset() if robot is None else {"robot"})


def test_the_api_plans_the_files_footsteps_not_the_robots_straight_walk(tmp_path):
    """walkgen.plan(walk_description(path)): the description's own round trip inside plan() used
    to drop the footsteps (to_dict wrote 'footsteps', from_mapping read 'footstep')."""
    path = next(p for p in EXAMPLES if p.stem == "talos_turn")
    plan = walkgen.plan(walkgen.walk_description(path))
    file_steps = WalkDescription.from_toml(path).footsteps
    planned = plan.meta["footsteps"]
    assert len(plan.meta["walk"]["footsteps"]) == len(file_steps) == 8
    assert [fs["yaw"] for fs in plan.meta["walk"]["footsteps"]] == [fs["yaw"] for fs in file_steps]
    assert len(planned) >= 8 and max(abs(fs["yaw"]) for fs in planned if "yaw" in fs) > 1.0  # it turns


def test_given_fields_win_over_the_robots_defaults_and_the_rest_are_the_robots():
    talos = WalkDescription(robot="talos")
    walk = walkgen.walk_description(WalkDescription(step_length=0.2), robot="talos")
    assert walk.step_length == 0.2
    for key in ("base_height", "single_support", "stand_before", "foot_lift"):
        assert getattr(walk, key) == getattr(talos, key), key
    g1 = walkgen.walk_description(WalkDescription(step_length=0.12), robot="g1")  # was refused: the paper's height
    assert g1.base_height == WalkDescription(robot="g1").base_height
    assert WalkDescription(step_length=0.2).replace(robot="talos").base_height == talos.base_height


def test_a_walk_table_loses_to_flags_and_overrides(tmp_path, capsys):
    cfg = tmp_path / "walk.toml"
    cfg.write_text("[walk]\nsteps = 3\nstep_length = 0.2\n")
    assert WalkDescription.from_toml(cfg, steps=2).steps == 2
    assert walkgen.walk_description(str(cfg), step_length=0.25).step_length == 0.25
    assert WalkDescription.from_mapping({"walk": {"steps": 3}, "steps": 5}).steps == 5
    assert main(["plan", str(cfg), "--steps", "2", "--step-length", "0.1", "-q", "-o", str(tmp_path / "o")]) == 0
    walk = json.loads((tmp_path / "o" / "plan.json").read_text())["walk"]
    assert (walk["steps"], walk["step_length"]) == (2, 0.1)


def test_a_key_both_at_the_top_and_in_the_walk_table_is_refused(tmp_path):
    cfg = tmp_path / "walk.toml"
    cfg.write_text("steps = 4\n[walk]\nsteps = 3\n")
    with pytest.raises(ConfigError, match=r"'steps' given both at the top level and in \[walk\]"):
        WalkDescription.from_toml(cfg)


def test_footsteps_built_directly_get_the_files_checks():
    with pytest.raises(ConfigError, match=r"footstep 1: key 'y' is for 3D robots; robot 'paper_biped' is planar"):
        WalkDescription(footsteps=({"foot": "left", "x": 0.2, "y": 0.1},))
    with pytest.raises(ConfigError, match=r"footstep 2: 'foot' must be 'left' or 'right'"):
        WalkDescription(footsteps=[{"foot": "left", "x": 0.2}, {"foot": "up", "x": 0.3}])
    with pytest.raises(ConfigError, match=r"'steps' generate a straight walk"):
        WalkDescription(steps=5, footsteps=[{"foot": "left", "x": 0.2}])
    with pytest.raises(ConfigError, match=r"key 'footsteps': a walk's footsteps are its 'footstep' list"):
        WalkDescription.from_mapping({"footsteps": [{"foot": "left", "x": 0.2}]})
    walk = WalkDescription(footsteps=[{"foot": "left", "x": 0.2}, {"foot": "right", "x": 0.2}])
    assert walk.footsteps == ({"foot": "left", "x": 0.2}, {"foot": "right", "x": 0.2})
    assert _round_trip(walk).record() == walk.record()


def test_a_duplicated_footstep_is_reported_as_such():
    steps = [{"foot": "left", "x": 0.3}, {"foot": "left", "x": 0.3}, {"foot": "right", "x": 0.3}]
    with pytest.raises(ConfigError, match=r"footstep 2 repeats footstep 1: the same foot to the same place"):
        WalkDescription.from_mapping({"footstep": steps})


def test_a_half_turn_of_a_foot_is_reported_as_a_turn_beyond_the_hips():
    import math

    from walkgen.errors import UnreachableStepError

    steps = [{"foot": "left", "x": 0.2, "yaw": math.pi}, {"foot": "right", "x": 0.2, "yaw": math.pi}]
    with pytest.raises(UnreachableStepError, match=r"footstep 1 .* beyond the left hip's yaw range"):
        walkgen.plan(WalkDescription(robot="talos", footsteps=steps))


@pytest.mark.parametrize("walk", [
    {"robot": "paper_biped", "steps": 3, "step_length": 0.3},
    {"robot": "paper_biped", "footstep": [{"foot": "right", "x": 0.3, "single_support": 0.7},
                                          {"foot": "left", "x": 0.3, "z": 0.0}]},
    {"robot": "g1", "command": [{"t": 0.0, "vx": 0.1}, {"t": 1.0, "vx": 0.0, "wz": 0.2}], "duration": 2.0},
], ids=["straight", "footsteps", "commands"])
def test_plan_json_s_walk_record_plans_the_same_walk_again(walk):
    """plan.json's ``walk`` (every value, and the keys given) is a walk walkgen.plan takes back: the same
    plan, bit for bit (its footsteps were under 'footsteps', which a walk file calls 'footstep')."""
    plan = walkgen.plan(walk)
    record = json.loads(json.dumps(plan.meta["walk"]))  # as read back from the file
    np.testing.assert_array_equal(walkgen.plan(record).q, plan.q)
    with pytest.raises(walkgen.ConfigError, match="a walk record .* whose 'given' keys"):
        walkgen.plan({**record, "given": [*record["given"], "stride"]})


def test_a_swing_that_does_not_leave_the_floor_is_refused():
    """foot_lift below MIN_FOOT_LIFT (a swinging sole dragged along the floor: Talos's two steps with 0
    planned exactly and fell in MuJoCo) is refused by every door; the least lift is taken."""
    from walkgen.planner.walk import MIN_FOOT_LIFT

    for lift in (0.0, 0.5 * MIN_FOOT_LIFT):
        with pytest.raises(ConfigError, match=r"walk key 'foot_lift' = .* a swing foot must rise at least 0.01 m"):
            WalkDescription(robot="talos", foot_lift=lift)
        with pytest.raises(ConfigError, match="foot_lift"):
            walkgen.plan({"robot": "paper_biped", "foot_lift": lift})
    assert WalkDescription(robot="talos", foot_lift=MIN_FOOT_LIFT).foot_lift == MIN_FOOT_LIFT


def test_a_straight_walk_flag_beside_a_footstep_file_names_the_flag(tmp_path, capsys):
    """`walkgen plan FOOTSTEPS.toml --steps 3`: the flag is named, not the file (the message said the
    file's 'steps' generates a straight walk, a key the file does not have)."""
    walk = Path(__file__).resolve().parents[1] / "examples" / "walks" / "talos_turn.toml"
    assert main(["plan", str(walk), "--steps", "3", "-q", "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--steps makes a straight walk" in err and "[[footstep]] tables: leave --steps out" in err
    assert not (tmp_path / "o").exists()
