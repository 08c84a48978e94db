"""Outputs that belong together, and bad output locations refused before the work.

Every file records the plan it came from (SHA-256 of plan.csv); validate and view refuse to
combine files of different plans, a new plan removes the stale files of the old one, and an
output location that cannot be written is exit 2 with one line, before planning or simulating.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import time

import numpy as np
import pytest
from helpers import write_validation_folder

from walkgen.cli import main
from walkgen.errors import PlanFileError
from walkgen.planner.plan import read_plan_csv


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def validated(default_plan, tmp_path_factory):
    """A folder as the main job leaves it: plan.csv, plan.json, validation.json, sim.csv."""
    folder = tmp_path_factory.mktemp("validated")
    for name in ("plan.csv", "plan.json"):
        shutil.copy(default_plan[1].with_name(name), folder / name)
    assert main(["validate", str(folder / "plan.csv"), "-q"]) == 0
    return folder


def _user_error(capsys, *fragments):
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    for f in fragments:
        assert f in err, err
    return err


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    from importlib.metadata import version

    assert capsys.readouterr().out.strip() == f"walkgen {version('walkgen')}"


def test_every_output_records_the_plan_it_came_from(validated):
    plan_sha = _sha(validated / "plan.csv")
    assert json.loads((validated / "plan.json").read_text())["plan_csv_sha256"] == plan_sha
    summary = json.loads((validated / "validation.json").read_text())
    assert summary["plan"]["sha256"] == plan_sha
    assert summary["files"]["sim_csv_sha256"] == _sha(validated / "sim.csv")


def test_view_picks_up_the_validation_beside_the_plan_and_records_the_hash(validated, tmp_path, capsys):
    from rerun.chunk import RrdReader

    out = tmp_path / "walk.rrd"
    assert main(["view", str(validated / "plan.csv"), "-o", str(out)]) == 0
    paths = {str(p) for p in RrdReader(out).store().schema().entity_paths()}
    assert any(p.startswith("/world/simulated") for p in paths)
    props = [c.to_record_batch() for c in RrdReader(out).store().stream().collect().stream()
             if str(c.entity_path) == "/__properties/walkgen"]
    assert props[0].column("plan_csv_sha256").to_pylist() == [[_sha(validated / "plan.csv")]]
    assert props[0].column("validation").to_pylist() == [[str(validated)]]
    # --no-validation draws the plan alone.
    assert main(["view", str(validated / "plan.csv"), "--no-validation", "-o", str(out)]) == 0
    paths = {str(p) for p in RrdReader(out).store().schema().entity_paths()}
    assert not any(p.startswith("/world/simulated") for p in paths)


def test_a_new_plan_removes_the_old_plans_files_and_the_same_plan_keeps_them(validated, tmp_path, capsys):
    folder = tmp_path / "out"
    shutil.copytree(validated, folder)
    (folder / "fig4_desired_zmp.png").write_bytes(b"old figure")
    (folder / "notes.txt").write_text("the user's own file")
    assert main(["plan", "-o", str(folder), "-q"]) == 0  # the same walk: the same plan.csv, bit for bit
    assert (folder / "validation.json").is_file() and (folder / "fig4_desired_zmp.png").is_file()
    capsys.readouterr()
    assert main(["plan", "--steps", "2", "-o", str(folder), "-q"]) == 0
    assert "removed the files of the plan" in capsys.readouterr().out
    left = sorted(p.name for p in folder.iterdir())
    assert left == ["notes.txt", "plan.csv", "plan.json"]


def test_validate_refuses_a_folder_of_another_plan_before_simulating(validated, ten_step_plan, tmp_path, capsys):
    start = time.perf_counter()
    assert main(["validate", str(ten_step_plan[1]), "-o", str(validated), "-q"]) == 2
    _user_error(capsys, "holds another plan's plan.csv")
    assert time.perf_counter() - start < 5  # refused before the 11 s walk was replayed


def test_view_refuses_a_validation_of_another_plan(validated, ten_step_plan, tmp_path, capsys):
    assert main(["view", str(ten_step_plan[1]), "--validation", str(validated), "-o", str(tmp_path / "x.rrd")]) == 2
    _user_error(capsys, "is of another plan")
    assert not (tmp_path / "x.rrd").exists()
    # A sim.csv swapped under validation.json is refused too.
    folder = tmp_path / "swapped"
    shutil.copytree(validated, folder)
    sim = (folder / "sim.csv").read_text().splitlines()
    (folder / "sim.csv").write_text("\n".join(sim[:-5]) + "\n")
    assert main(["view", str(folder / "plan.csv"), "-o", str(tmp_path / "x.rrd")]) == 2
    _user_error(capsys, "is not the simulated run")


def test_a_plan_json_of_another_plan_is_refused(validated, tmp_path, capsys):
    folder = tmp_path / "mixed"
    shutil.copytree(validated, folder)
    meta = json.loads((folder / "plan.json").read_text())
    meta["plan_csv_sha256"] = "0" * 64
    (folder / "plan.json").write_text(json.dumps(meta))
    with pytest.raises(PlanFileError, match="written for another plan.csv"):
        read_plan_csv(folder / "plan.csv")
    assert main(["validate", str(folder / "plan.csv"), "-q"]) == 2
    _user_error(capsys, "does not belong")


@pytest.mark.parametrize("target, cause", [
    ("file", "is an existing file, not a folder"),
    ("file/sub", "is a file, not a folder"),
    ("/sys/walkgen-out", "cannot write into output folder"),  # a read-only filesystem
])
def test_plan_into_an_unwritable_place_is_refused_before_planning(tmp_path, capsys, target, cause):
    (tmp_path / "file").write_text("x")
    out = target if target.startswith("/") else str(tmp_path / target)
    start = time.perf_counter()
    assert main(["plan", "-o", out]) == 2
    err = _user_error(capsys, cause)
    assert "newton" not in err and time.perf_counter() - start < 2


def test_validate_and_view_into_an_unwritable_place_are_refused(validated, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    start = time.perf_counter()
    assert main(["validate", str(validated / "plan.csv"), "-o", str(tmp_path / "file"), "-q"]) == 2
    _user_error(capsys, "is an existing file, not a folder")
    assert main(["view", str(validated / "plan.csv"), "-o", str(tmp_path)]) == 2
    _user_error(capsys, "is an existing folder; give a file name")
    assert main(["view", str(validated / "plan.csv"), "-o", "/sys/walkgen.rrd"]) == 2
    _user_error(capsys, "cannot write into folder of the recording")
    assert time.perf_counter() - start < 3
    assert (tmp_path / "file").read_text() == "x"


def test_a_csv_cut_mid_row_names_the_line(default_plan, tmp_path, capsys):
    lines = default_plan[1].read_text().splitlines()
    cut = "\n".join(lines[:40]) + "\n" + lines[40][: len(lines[40]) // 2]
    (tmp_path / "plan.csv").write_text(cut)
    assert main(["validate", str(tmp_path / "plan.csv"), "-q"]) == 2
    _user_error(capsys, "line 41:", "values for", "columns")
    cells = lines[10].split(",")
    cells[3] = "1.2.3"
    bad = lines[:10] + [",".join(cells)] + lines[11:]
    (tmp_path / "plan.csv").write_text("\n".join(bad) + "\n")
    assert main(["validate", str(tmp_path / "plan.csv"), "-q"]) == 2
    header = lines[0].split(",")
    _user_error(capsys, "line 11", f"column {header[3]!r}", "'1.2.3' is not a number")


def test_a_plan_csv_reads_the_same_with_blank_lines_quotes_and_crlf(default_plan, tmp_path):
    """The one-call reading of plain rows and the row-by-row reading of any other CSV give the same
    table; each later check names the file line of its row, blank lines counted."""
    plain = default_plan[1].read_text().splitlines()
    expected = read_plan_csv(default_plan[1])
    header, rows = plain[0], plain[1:]
    for name, text in (("blank", "\n".join([header, rows[0], "", *rows[1:]]) + "\n\n"),
                       ("quoted", "\n".join([header, '"' + rows[0].replace(",", '","') + '"', *rows[1:]])),
                       ("crlf", "\r\n".join(plain) + "\r\n")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "plan.csv").write_bytes(text.encode())
        table = read_plan_csv(tmp_path / name / "plan.csv")
        assert list(table.columns) == list(expected.columns), name
        assert all(np.array_equal(table.columns[c], expected.columns[c]) for c in expected.columns), name
    cells = rows[20].split(",")
    cells[0] = rows[18].split(",")[0]  # t goes back
    (tmp_path / "back").mkdir()
    (tmp_path / "back" / "plan.csv").write_text("\n".join([header, *rows[:3], "", *rows[3:20], ",".join(cells),
                                                            *rows[21:]]))
    with pytest.raises(PlanFileError, match="line 23: time does not increase"):
        read_plan_csv(tmp_path / "back" / "plan.csv")
    cells = rows[5].split(",")
    cells[2] = "nan"
    (tmp_path / "back" / "plan.csv").write_text("\n".join([header, *rows[:5], ",".join(cells), *rows[6:]]))
    with pytest.raises(PlanFileError, match=f"line 7, column {header.split(',')[2]!r}: non-finite"):
        read_plan_csv(tmp_path / "back" / "plan.csv")


def test_fake_validation_helper_matches_what_validate_writes(validated, tmp_path):
    """The helper other tests use writes what ``read_validation`` accepts for the same plan."""
    from walkgen.viz.trace import read_validation

    summary = json.loads((validated / "validation.json").read_text())
    trace = read_validation(validated, _sha(validated / "plan.csv")).trace
    folder = write_validation_folder(tmp_path / "v", validated / "plan.csv", trace.columns, summary)
    assert read_validation(folder, _sha(validated / "plan.csv")).walked


def test_every_figure_is_a_derived_file_of_its_plan():
    """A new plan removes every figure of the old one: each figure's file name is listed."""
    from walkgen.outputs import DERIVED_FILES, FIGURE_FILES
    from walkgen.viz.figures import FIGURES

    assert set(FIGURES) == set(FIGURE_FILES)  # one list of names: the figure module's are the outputs'
    assert all(FIGURES[name][0] == file for name, file in FIGURE_FILES.items())
    assert set(FIGURE_FILES.values()) <= set(DERIVED_FILES)


def test_a_replanned_validations_tracked_plan_goes_with_it(tmp_path):
    """tracked.csv belongs to its validation: a new plan written into the folder removes it with the
    validation it came with, and a validation of the plan being written keeps it."""
    from walkgen.outputs import TRACKED_CSV, remove_stale

    for name in ("validation.json", "sim.csv", TRACKED_CSV):
        (tmp_path / name).write_text("{}" if name.endswith(".json") else "t\n0\n")
    removed = {p.name for p in remove_stale(tmp_path)}
    assert TRACKED_CSV in removed and not (tmp_path / TRACKED_CSV).exists()


def test_a_plan_csv_from_another_tool_is_read_or_refused_for_its_cause(default_plan, g1_plan, tmp_path, capsys):
    """Files other tools write: a byte-order mark (a spreadsheet's "CSV UTF-8") is read as the same
    table (it was "missing column t; it has: t, …"); a comment line, a trailing comma, upper-case
    names and a column given twice (the last copy won, and the robot fell) are refused saying so;
    a base quaternion that is no rotation (all zeros: a traceback in validate, a recording of NaN
    poses in view) is refused by validate and view, naming the sample."""
    from walkgen.viz.recording import record_plan

    plain = default_plan[1].read_text()
    expected = read_plan_csv(default_plan[1])

    def table(name: str, text: str):
        (tmp_path / name).mkdir()
        (tmp_path / name / "plan.csv").write_text(text)
        return tmp_path / name / "plan.csv"

    bom = read_plan_csv(table("bom", "\ufeff" + plain))
    assert all(np.array_equal(bom.columns[c], expected.columns[c]) for c in expected.columns)
    header, *rows = plain.splitlines()
    for name, text, why in (
            ("comment", "# written by my_tool 1.2\n" + plain, "its first line is a comment"),
            ("comma", "\n".join(line + "," for line in plain.splitlines()), "has no name (a comma at the end of"),
            ("upper", "\n".join([header.upper(), *rows]), "(names are lower case: 'T' is not 't')"),
            ("twice", "\n".join([header + ",base_x", *(r + ",1.0" for r in rows)]),
             "column 'base_x' appears 2 times (columns 2, ")):
        with pytest.raises(PlanFileError, match=re.escape(why)):
            read_plan_csv(table(name, text))
    _, g1_csv = g1_plan
    g1 = g1_csv.read_text().splitlines()
    at = g1[0].split(",").index("base_qw")
    zeroed = [g1[0], *(",".join("0" if i in range(at - 3, at + 1) else c for i, c in enumerate(r.split(",")))
                       for r in g1[1:])]
    path = table("quaternion", "\n".join(zeroed) + "\n")
    assert main(["validate", str(path), "--robot", "g1", "-q", "-o", str(tmp_path / "v")]) == 2
    _user_error(capsys, "sample 1 (t = 0 s): the base quaternion", "has norm 0, not 1")
    with pytest.raises(PlanFileError, match="has norm 0, not 1"):
        record_plan(path, output=tmp_path / "walk.rrd", with_validation=False, robot="g1")
    assert not (tmp_path / "v").exists() and not (tmp_path / "walk.rrd").exists()
