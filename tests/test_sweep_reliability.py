"""Sweeps stop when told and say what their trials did (issue 19): a real SIGINT or SIGTERM to a
real sweep's process group ends it promptly with exit 130, no worker left, the finished trials
kept, and resuming gives the uninterrupted records; a Ray address where nothing listens is
exit 2 within a bounded time; pushes of several durations are reported apart; a push that cannot
be applied exactly, and gains that cannot act, are refused before any trial runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from walkgen.cli import main
from walkgen.errors import ConfigError
from walkgen.validation.perturbations import Perturbation
from walkgen.validation.sweep import load_sweep, read_trials, robustness, run_trial

WALKGEN = str(Path(sys.executable).parent / "walkgen")
#: 8001 trials of a 2-step walk: hours of work, far more than the test lets run
BIG = "[[push]]\nimpulse = [" + ", ".join(f"{0.01 * i:.2f}" for i in range(4000)) + "]\n" \
      "direction = ['backward', 'forward']\n"


@pytest.fixture(scope="module")
def short_plan(tmp_path_factory):
    from walkgen.planner import WalkDescription, plan_walk

    out = tmp_path_factory.mktemp("short")
    plan_walk(WalkDescription(steps=2), "bvp").write(out)
    return out / "plan.csv"


def _sweep_file(tmp_path, plan, body: str) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(f'plans = ["{plan}"]\n' + body)  # seed 0, the default (a seed given with no noise is refused)
    return path


def _start_sweep(sweep: Path, out: Path) -> subprocess.Popen:
    """``walkgen sweep`` in a session of its own (its own process group, as a terminal's job is)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.Popen([WALKGEN, "sweep", str(sweep), "-o", str(out), "--jobs", "2", "-q"], env=env,
                            start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_records(proc, out: Path, n: int = 1, timeout: float = 120.0) -> None:
    path = out / "trials.jsonl"
    end = time.monotonic() + timeout
    while not (path.exists() and path.read_text().count("\n") >= n):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, "no trial finished"
        time.sleep(0.02)


def _alive(procs) -> list[int]:
    out = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p.pid)
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.mark.long  # signals a process group and waits for it (make test-long)
@pytest.mark.parametrize("signals", [(signal.SIGINT,), (signal.SIGTERM, signal.SIGINT)],
                         ids=["SIGINT", "SIGTERM+SIGINT"])
def test_a_signal_to_the_process_group_stops_the_sweep_at_once_and_keeps_the_records(tmp_path, short_plan, signals):
    """As a terminal's Ctrl-C does: the whole process group gets the signal while both workers
    replay. The sweep announces its length first (hours), exits 130 well within 2 s here (measured
    0.2 s), no worker survives it, and the records written are whole trials of this sweep; resumed,
    the next trials' records are those of the same trials run on their own (deterministic)."""
    sweep_file = _sweep_file(tmp_path, short_plan, BIG)
    out = tmp_path / "out"
    proc = _start_sweep(sweep_file, out)
    try:
        _wait_for_records(proc, out)
        workers = psutil.Process(proc.pid).children(recursive=True)
        assert len(workers) == 2
        start = time.monotonic()
        for s in signals:
            os.killpg(proc.pid, s)
        _, err = proc.communicate(timeout=30)
        latency = time.monotonic() - start
    finally:  # whatever failed, nothing of this sweep runs on
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert proc.returncode == 130, err
    assert latency < 2.0, latency
    assert "warning: 8001 trials to run, about" in err and " h on 2 processes" in err
    assert "Traceback" not in err
    time.sleep(0.2)
    assert _alive(workers) == []
    sweep = load_sweep(sweep_file)
    by_id = {t.id: t for t in sweep.trials}
    records = read_trials(out)
    assert records and all(r["id"] in by_id for r in records)
    if signals == (signal.SIGINT,):
        assert f"{len(records)} trials of this run are recorded" in err
        # resume one more: the record of the same trial replayed on its own
        assert main(["sweep", str(sweep_file), "-o", str(out), "--jobs", "1", "--max-trials", "1", "-q"]) == 0
        resumed = read_trials(out)
        assert len(resumed) == len(records) + 1 and resumed[:len(records)] == records
        for rec in resumed[len(records):]:
            alone = run_trial(by_id[rec["id"]])
            assert {k: v for k, v in rec.items() if k != "wall_s"} == {k: v for k, v in alone.items() if k != "wall_s"}


def test_a_ray_address_where_nothing_listens_is_exit_2_naming_it(tmp_path, short_plan, capsys):
    sweep_file = _sweep_file(tmp_path, short_plan, "[[push]]\nimpulse = 1\ndirection = 'forward'\n")
    start = time.monotonic()
    assert main(["sweep", str(sweep_file), "-o", str(tmp_path / "out"), "--ray", "127.0.0.1:1", "-q"]) == 2
    assert time.monotonic() - start < 15
    assert "cannot connect to the Ray cluster at '127.0.0.1:1'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_ray_auto_without_a_cluster_says_how_to_start_one(tmp_path, short_plan):
    """`--ray auto` with no Ray running on the machine (Ray's own files in a folder of the test's, no
    RAY_ADDRESS): exit 2 saying how to start one or give an address (Ray's message named its own
    --address flag and RAY_ADDRESS)."""
    pytest.importorskip("ray")  # (make test installs it: walkgen[cluster])
    sweep_file = _sweep_file(tmp_path, short_plan, "[[push]]\nimpulse = 1\ndirection = 'forward'\n")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    (tmp_path / "ray").mkdir()
    r = subprocess.run([sys.executable, "-m", "walkgen.cli", "sweep", str(sweep_file), "-o", str(tmp_path / "out"),
                        "--ray", "auto", "-q"], capture_output=True, text=True, timeout=120,
                       env={**env, "RAY_TMPDIR": str(tmp_path / "ray")})
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "--ray auto found no Ray cluster running on this machine: start one (ray start --head" in r.stderr
    assert not (tmp_path / "out").exists()


def test_pushes_of_several_durations_are_reported_apart(tmp_path, short_plan):
    """Two push grids that differ only in duration: each keeps its own largest push survived (the
    records are made up here: the analysis is what is checked, not the replays)."""
    sweep = load_sweep(_sweep_file(tmp_path, short_plan, "[[push]]\nimpulse = [14, 16, 18]\ndirection = 'forward'\n"
                                   "duration = [0.05, 0.1]\n"))
    fell = {(0.05, 16.0), (0.05, 18.0)}  # the short, sharp push fells the robot at 16 N s, the long one never
    records = [{"id": t.id, "verdict": "fell" if t.perturbation and (t.perturbation.params["duration"],
                t.perturbation.params["impulse"]) in fell else "walked",
                "walked": not (t.perturbation and (t.perturbation.params["duration"],
                               t.perturbation.params["impulse"]) in fell)} for t in sweep.trials]
    (plan,) = robustness(sweep, records)["plans"].values()
    forward = plan["largest_push"]["forward"]
    sharp, long_ = forward["mid_single_support, step 1, 0.05 s"], forward["mid_single_support, step 1"]
    assert (sharp["largest_survived_Ns"], sharp["first_fall_Ns"], sharp["duration_s"]) == (14.0, 16.0, 0.05)
    assert (long_["largest_survived_Ns"], long_["no_fall_on_grid"], long_["duration_s"]) == (18.0, True, 0.1)


@pytest.mark.parametrize("body, cause", [
    ("[[push]]\nimpulse = 10\ndirection = 'forward'\nduration = 0.0015\n",
     "push duration 0.0015 s is not a whole number of simulation steps (1 ms)"),
    ("[[push]]\nimpulse = 10\ndirection = 'forward'\nduration = 0.0005\n",
     "push duration 0.0005 s is not a whole number of simulation steps (1 ms)"),
    ("[stabilizer_gains]\ndcm = 2.5\n", "[stabilizer_gains] without the stabilizer would change nothing"),
    ("stabilizer = false\n[stabilizer_gains]\ndcm = 2.5\n", "add stabilizer = [true]"),
    ("stabilizer = true\n[stabilizer_gains]\nstep_limit = 0.2\n",
     "'step_limit' acts only through step adjustment, which"),
    ("[[shove]]\nimpulse = 1\n", "the keys are seed, plans, stabilizer, stabilizer_gains, replan, replan_budget, "
                                  "sensor_noise_scales and the perturbations"),
    # the same trial run twice and counted twice in the pass rates
    ("[[friction]]\nmu = [0.5, 0.5]\n", "the perturbation friction(mu=0.5) is listed twice"),
    ("[[friction]]\nmu = [0.5, 0.8]\n[[friction]]\nmu = 0.8\n", "the perturbation friction(mu=0.8) is listed twice"),
])
def test_what_a_sweep_could_not_do_as_asked_is_refused_before_any_trial(tmp_path, short_plan, capsys, body, cause):
    sweep = _sweep_file(tmp_path, short_plan, body)
    assert main(["sweep", str(sweep), "-o", str(tmp_path / "out"), "-q"]) == 2
    assert cause in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_an_empty_plans_list_is_told_so(tmp_path, capsys):
    path = tmp_path / "sweep.toml"
    path.write_text("plans = []\n")
    assert main(["sweep", str(path), "-q"]) == 2
    assert "plans lists no plan" in capsys.readouterr().err
    path.write_text("seed = 1\n")
    assert main(["sweep", str(path), "-q"]) == 2
    assert "missing key 'plans'" in capsys.readouterr().err
    (tmp_path / "folder").mkdir()
    path.write_text('plans = ["folder"]\n')
    assert main(["sweep", str(path), "-q"]) == 2
    err = capsys.readouterr().err
    assert "plan 'folder' is a folder" in err and "give its plan.csv (folder/plan.csv)" in err


def test_a_push_that_cannot_be_applied_exactly_is_refused_by_the_replay_too(short_plan):
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation import validate_plan_table

    push = Perturbation.make("push", impulse=10, direction="forward", duration=0.0015)
    with pytest.raises(ConfigError, match="not a whole number of simulation steps"):
        validate_plan_table(read_plan_csv(short_plan), perturbations=[push])


def test_the_sweep_summary_is_json(tmp_path, short_plan):
    """run_sweep writes robustness.json (the figure is the command line's, walkgen.viz)."""
    from walkgen.validation.sweep import run_sweep

    sweep = load_sweep(_sweep_file(tmp_path, short_plan, ""))
    run_sweep(sweep, tmp_path / "out", jobs=1, show_progress=False)
    assert json.loads((tmp_path / "out" / "robustness.json").read_text())["trials_done"] == 1
    assert not (tmp_path / "out" / "robustness.png").exists()


def test_jobs_with_ray_is_refused_as_an_option_that_cannot_act(tmp_path, short_plan, capsys):
    """`--jobs` beside `--ray`: the cluster decides how many trials run at a time, so the option
    would be ignored; it is refused before anything runs or is written."""
    sweep_file = _sweep_file(tmp_path, short_plan, "[[push]]\nimpulse = 1\ndirection = 'forward'\n")
    assert main(["sweep", str(sweep_file), "-o", str(tmp_path / "out"), "--jobs", "2", "--ray", "auto", "-q"]) == 2
    assert "jobs = 2 with Ray would change nothing" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_trial_record_says_why_a_replan_kept_the_last_plan(tmp_path, short_plan):
    """The paper biped pushed 22 N s forward, replanning: the replans that kept the last plan (not
    capturable, failed, stale) carry their message in the sweep's record, cut to
    REPLAN_MESSAGE_CHARS; the ones that took effect carry none."""
    from walkgen.validation.replanning import DEFAULT_REPLAN_BUDGET
    from walkgen.validation.sweep import REPLAN_MESSAGE_CHARS

    sweep = load_sweep(_sweep_file(tmp_path, short_plan, "stabilizer = true\nreplan = true\n[[push]]\n"
                                                         "impulse = 22\ndirection = 'forward'\n"))
    record = run_trial(next(t for t in sweep.trials if t.perturbation is not None))
    assert record["replan_budget_s"] == DEFAULT_REPLAN_BUDGET  # the budget in force, though the file gave none
    kept = [r for r in record["replans"] if r["effect_t_s"] is None]
    assert kept and all(0 < len(r["message"]) <= REPLAN_MESSAGE_CHARS for r in kept)
    assert any("cannot be brought to rest" in r["message"] for r in kept)
    assert all("message" not in r for r in record["replans"] if r["effect_t_s"] is not None)


def test_replan_budgets_are_an_axis_of_the_replanned_trials_and_act(tmp_path, short_plan):
    """`replan_budget = [0.1, 0.35]`: every replanned trial once per budget, apart in ids and
    labels (the other trials as without it), and a replanned trial's plans take effect a budget
    after their junction; a budget without replanning, or not a positive number, is refused."""
    head = "stabilizer = [false, true]\nreplan = [false, true]\n"
    push = "[[push]]\nimpulse = 2\ndirection = 'forward'\n"
    plain = load_sweep(_sweep_file(tmp_path, short_plan, head + push))
    sweep = load_sweep(_sweep_file(tmp_path, short_plan, head + "replan_budget = [0.1, 0.35]\n" + push))
    assert len(sweep.trials) == len(plain.trials) + 2  # the 2 replanned trials (nominal, push) once more
    assert len({t.id for t in sweep.trials}) == len(sweep.trials)
    unreplanned = {t.id for t in plain.trials if not t.replan}
    assert unreplanned <= {t.id for t in sweep.trials}
    labels = {t.label for t in sweep.trials if t.replan}
    assert labels == {f"{short_plan} + stabilizer + replanning, budget 0.1 s",
                      f"{short_plan} + stabilizer + replanning, budget 0.35 s"}
    trial = next(t for t in sweep.trials if t.replan_budget == 0.35 and t.perturbation is None)
    record = run_trial(trial)
    assert record["walked"] and record["replan_budget_s"] == 0.35 and record["replans"]
    for r in record["replans"]:
        assert r["budget_s"] == 0.35
        if r["effect_t_s"] is not None:
            assert r["effect_t_s"] - r["t_s"] >= 0.35 - 1e-9
    for bad, why in (("replan_budget = 0.35\n", "without replanning would change nothing"),
                     ("replan = true\nstabilizer = true\nreplan_budget = 0\n", "above 0"),
                     ("replan = true\nstabilizer = true\nreplan_budget = [0.1, 0.1]\n", "distinct"),
                     ("replan = true\nstabilizer = true\nreplan_budget = true\n", "compute budget")):
        with pytest.raises(ConfigError, match=why):
            load_sweep(_sweep_file(tmp_path, short_plan, bad + push))


def test_jobs_that_are_not_a_count_are_refused_through_the_api(tmp_path, short_plan):
    """`run_sweep(jobs=0)` would have run on every core (0 read as 'the default'): refused, nothing written."""
    from walkgen.validation.sweep import run_sweep

    sweep = load_sweep(_sweep_file(tmp_path, short_plan, "[[push]]\nimpulse = 1\ndirection = 'forward'\n"))
    for jobs in (0, -1, 1.5, True):
        with pytest.raises(ConfigError, match="jobs must be a whole number >= 1"):
            run_sweep(sweep, tmp_path / "out", jobs=jobs, show_progress=False)
    assert not (tmp_path / "out").exists()


def test_a_trial_that_fails_on_a_bug_is_recorded_and_the_sweep_goes_on(tmp_path, short_plan, capsys, monkeypatch):
    """An error that is not a WalkgenError in one trial (a fault put into the replay of the 2 N s
    push: the workers are forked from this process, so they replay with it) is that trial's record,
    with its traceback; the other trials run and are recorded; the command lists the trial and
    exits 1. Run again without the fault, only that trial runs, and its record replaces the crash."""
    import walkgen.validation.sweep as sweep_module

    replay = sweep_module.validate_plan_table

    def faulty(table, opts, perturbations=(), **kw):
        if any(p.kind == "push" and p.params["impulse"] == 2 for p in perturbations):
            raise ZeroDivisionError("a fault put into this trial")
        return replay(table, opts, perturbations=perturbations, **kw)

    sweep_file = _sweep_file(tmp_path, short_plan, "[[push]]\nimpulse = [1, 2]\ndirection = 'forward'\n")
    out = tmp_path / "out"
    monkeypatch.setattr(sweep_module, "validate_plan_table", faulty)
    assert main(["sweep", str(sweep_file), "-o", str(out), "--jobs", "1", "-q"]) == 1
    out_text, err = capsys.readouterr()
    assert "1 of the trials failed on an internal error" in err and "impulse=2" in err
    assert "ZeroDivisionError: a fault put into this trial" in err
    records = {(r["perturbation"] or {}).get("impulse"): r for r in read_trials(out)}
    assert set(records) == {None, 1, 2}
    crash = records[2]
    assert crash["verdict"] == "error" and crash["internal_error"] and crash["error_type"] == "ZeroDivisionError"
    assert "raise ZeroDivisionError" in crash["traceback"] and "walked" not in crash
    assert records[None]["walked"] and records[1]["walked"]
    summary = json.loads((out / "robustness.json").read_text())
    (plan,) = summary["plans"].values()
    assert plan["pass_rate"]["push"]["errors"] == 1
    (forward,) = plan["largest_push"]["forward"].values()  # 2 N s has no result: not "no fall on the grid"
    assert forward["largest_survived_Ns"] == 1 and forward["errors_Ns"] == [2] and not forward["no_fall_on_grid"]
    assert "2 N s ended in an error (no result)" in out_text

    monkeypatch.setattr(sweep_module, "validate_plan_table", replay)
    assert main(["sweep", str(sweep_file), "-o", str(out), "--jobs", "1", "-q"]) == 0
    assert "1 trials run, 2 already in" in capsys.readouterr().out
    again = {(r["perturbation"] or {}).get("impulse"): r for r in read_trials(out)}
    assert len(read_trials(out)) == 3 and set(again) == {None, 1, 2}
    assert again[2]["walked"] and "internal_error" not in again[2]
    assert again[1] == records[1]  # not run again


def test_a_second_sweep_file_into_the_same_folder_says_the_summary_changes(tmp_path, short_plan, capsys):
    """Two sweep files into one folder: trials.jsonl keeps both, robustness.json and its figure then
    summarise the second; the second run says so (it replaced the first's summary in silence)."""
    first = tmp_path / "a.toml"
    first.write_text(f'plans = ["{short_plan}"]\n[[friction]]\nmu = 0.8\n')
    second = tmp_path / "b.toml"
    second.write_text(f'plans = ["{short_plan}"]\n[[friction]]\nmu = 0.6\n')
    out = tmp_path / "out"
    assert main(["sweep", str(first), "-o", str(out), "--jobs", "1", "-q"]) == 0
    assert "note:" not in capsys.readouterr().err
    assert main(["sweep", str(first), "-o", str(out), "--jobs", "1", "-q"]) == 0  # the same file again: no note
    assert "note:" not in capsys.readouterr().err
    assert main(["sweep", str(second), "-o", str(out), "--jobs", "1", "-q"]) == 0
    err = capsys.readouterr().err
    assert f"summarised sweep file {first}; they will summarise {second}" in err
    assert json.loads((out / "robustness.json").read_text())["sweep"] == str(second)
