"""The 30 s walks on command of Talos and the G1 (scripts/walk_on_command.py with
examples/commands/<robot>_30s.toml): forward, an arc, side steps, a stop and forward again, each
change followed in the loop with replanning. Minutes each: marked ``long`` (``make test-long``;
deselected by ``make test``)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.long


def _script():
    spec = importlib.util.spec_from_file_location("walk_on_command", ROOT / "scripts" / "walk_on_command.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("robot", ["talos", "g1"])
def test_the_30_s_schedule_is_walked_and_followed(robot, tmp_path):
    """Every command changes the footsteps at its touchdown (four changes, all replanned); the robot
    walks and follows the plans it tracked; MuJoCo's path ends at rest within 3 cm and 1° of the
    path the loop stepped (docs/commands-loop.md: G1 21 mm), and within the base's sway of it on
    the way."""
    script = _script()
    commands = ROOT / "examples" / "commands" / f"{robot}_30s.toml"
    row, run = script.walk_on_command(robot, commands, tmp_path / robot)
    print(row)
    data = json.loads((tmp_path / robot / "validation.json").read_text())
    assert data["walked"] and data["followed_plan"], row
    changes = data["command_changes"]
    assert len(changes) == 4 and all(c["outcome"] == "replanned" for c in changes), row
    sent = [c["t"] for c in data["options"]["commands"]["command"]]
    assert [c["command"]["t"] for c in changes] == sent[1:]  # each acted, in order
    m = data["metrics"]
    assert m["stepped_end_position_m"] < 0.03 and abs(m["stepped_end_heading_rad"]) < 0.0175, row
    assert m["stepped_path_max_m"] < 0.12, row
    assert (tmp_path / robot / "walk.rrd").stat().st_size > 0
    from walkgen.viz.commands import paths_figure

    assert paths_figure([run], tmp_path / "paths.png").stat().st_size > 10_000
