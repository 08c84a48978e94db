"""Kills leave no traces and files of one plan stay together (issue 19): a validation is written as
one unit (sim.csv and validation.json both or neither, validation.json last), a temporary file
left by a killed writer is removed by the next write, a validation written before its plan is
kept, and ``view`` says when it draws a plan without its validation and advises commands that work."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

import walkgen
from walkgen.atomic import atomic_files, write_text
from walkgen.cli import command, main

#: A writer of two files as a unit, killed (SIGKILL) while it holds them: ``hold`` is "before"
#: (both temporaries written, nothing renamed) or "between" (sim.csv renamed, validation.json not).
WRITER = """
import sys, time
from pathlib import Path
import walkgen.atomic as atomic
folder, hold = Path(sys.argv[1]), sys.argv[2]
if hold == "between":
    rename = atomic._rename
    def slow(tmp, path):
        rename(tmp, path)
        print("renamed", flush=True)
        time.sleep(60)
    atomic._rename = slow
with atomic.atomic_files([folder / "sim.csv", folder / "validation.json"]) as (a, b):
    a.write_text("new sim\\n")
    b.write_text("new validation\\n")
    if hold == "before":
        print("written", flush=True)
        time.sleep(60)
"""


def _killed_writer(folder, hold: str) -> None:
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(folder), hold], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() in ("written", "renamed")
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)


def test_a_writer_killed_before_renaming_leaves_the_old_pair_and_its_temporaries_go_next_time(tmp_path):
    (tmp_path / "sim.csv").write_text("old sim\n")
    (tmp_path / "validation.json").write_text("old validation\n")
    _killed_writer(tmp_path, "before")
    assert (tmp_path / "sim.csv").read_text() == "old sim\n"
    assert (tmp_path / "validation.json").read_text() == "old validation\n"
    left = sorted(p.name for p in tmp_path.glob(".*.tmp"))
    assert len(left) == 2 and left[0].startswith(".sim.csv.") and left[1].startswith(".validation.json.")
    with atomic_files([tmp_path / "sim.csv", tmp_path / "validation.json"]) as (a, b):
        a.write_text("sim\n")
        b.write_text("validation\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim.csv", "validation.json"]


def test_a_writer_killed_between_the_renames_leaves_no_validation_beside_the_new_run(tmp_path):
    """validation.json goes last and the old one first: never an old validation.json beside a
    sim.csv it does not describe."""
    (tmp_path / "sim.csv").write_text("old sim\n")
    (tmp_path / "validation.json").write_text("old validation\n")
    _killed_writer(tmp_path, "between")
    assert (tmp_path / "sim.csv").read_text() == "new sim\n"
    assert not (tmp_path / "validation.json").exists()


def test_another_live_writers_temporary_file_is_left_alone(tmp_path):
    mine = tmp_path / f".plan.csv.{os.getppid()}.abcd.tmp"  # a live process (pytest's parent)
    mine.write_text("being written")
    write_text(tmp_path / "plan.csv", "plan\n")
    assert mine.exists()


@pytest.fixture
def result(default_result):
    """The default walk's replay (the session's, conftest.py)."""
    return default_result


def test_a_validation_written_before_its_plan_is_kept(default_plan, result, tmp_path):
    plan = default_plan[0]
    result.write(tmp_path)
    files = plan.write(tmp_path)
    assert files.removed == ()
    assert {p.name for p in tmp_path.iterdir()} == {"plan.csv", "plan.json", "validation.json", "sim.csv"}
    from walkgen.viz import read_validation

    read_validation(tmp_path, walkgen.read_plan(tmp_path / "plan.csv").sha256)  # and they belong together


def test_view_says_when_it_draws_a_plan_without_its_validation(default_plan, tmp_path, capsys):
    folder = tmp_path / "p"
    folder.mkdir()
    for name in ("plan.csv", "plan.json"):
        shutil.copy(default_plan[1].with_name(name), folder / name)
    (folder / "sim.csv").write_text("t\n0\n")  # a validation cut short: sim.csv without validation.json
    assert main(["view", str(folder / "plan.csv")]) == 0
    captured = capsys.readouterr()
    assert "drew the plan without a validation" in captured.err and "has no validation.json beside it" in captured.err
    assert f"{command('walkgen')} validate {folder / 'plan.csv'}" in captured.err
    from walkgen.viz.recording import viewer_executable

    viewer = viewer_executable()
    assert viewer and f"open it with: {viewer} " in captured.out and os.access(viewer, os.X_OK)


def test_views_advice_for_a_validation_of_another_plan_is_a_command_that_works(default_plan, ten_step_plan, result,
                                                                               tmp_path, capsys):
    other = tmp_path / "other"
    default_plan[0].write(other)
    result.write(other)
    assert main(["view", str(ten_step_plan[1]), "--validation", str(other), "-o", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    assert "validate this plan into a folder of its own" in err and "-o NEW_FOLDER" in err
    assert f"-o {other}" not in err  # the command that would be refused
    assert main(["validate", str(ten_step_plan[1]), "-o", str(other), "-q"]) == 2  # (it is)


def test_a_stabilizer_gain_for_a_law_the_robot_turns_off_is_refused(default_plan, capsys):
    start = time.perf_counter()
    assert main(["validate", str(default_plan[1]), "--stabilizer-gain", "step_limit=0.2", "-q"]) == 2
    err = capsys.readouterr().err
    assert "'step_limit' acts only through step adjustment, which robot 'paper_biped' (" in err and "turns off" in err
    assert time.perf_counter() - start < 5  # before the replay
