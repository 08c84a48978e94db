"""Resumable batch runs: independent tasks in worker processes or on a Ray cluster, each finished
task's record appended to a JSONL file as it finishes (bottom layer: it knows no task).

The runs of :mod:`walkgen.validation.sweep` (a replay per trial) and of
:mod:`walkgen.planner.dataset` (a plan per command) are batches: a list of picklable items, a
module-level function that turns one item into a result, and a record file (one JSON object a
line, each with an ``"id"``). :func:`run_batch`

- runs the items in ``jobs`` worker processes (:class:`LocalTasks`) or as Ray tasks
  (:class:`RayTasks`, after :func:`connect_ray`), a dead Ray worker's task retried;
- hands each result, in this process, to ``finish`` (which may write the result's files,
  atomically, before its record is kept) and appends the record it returns as one line, flushed,
  so that an interrupted batch resumes from :func:`read_records` (a last line cut short is dropped);
- shows a tqdm progress bar;
- leaves a task's errors to the task: a task records a :class:`~walkgen.errors.WalkgenError` as
  its item's result, and anything else (a bug, or a library's error that walkgen did not turn
  into one) with :func:`crash_record`, so that one item's bug does not end a night's batch;
- on SIGINT or SIGTERM (in the main thread) cancels what has not finished, ends the workers (or
  cancels the Ray tasks) and raises :class:`BatchInterrupted` within a fraction of a second, the
  finished records kept; a second signal ends the process at once (exit 130).

Which items are still to run is the caller's business (the ids not in the record file).

A local task's result should be small (a record): a worker ended on an interruption while it
sends a large result back through the pool's pipe leaves the message cut short, and the pool's
reader thread waits for the rest of it forever when the process exits. A task that makes files
writes them itself (atomically) and returns their record; Ray tasks may return large results
(they travel through Ray's object store).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from walkgen.atomic import write_text
from walkgen.errors import ConfigError, WalkgenError

#: [s] how long a Ray address may take to accept a TCP connection
RAY_CONNECT_TIMEOUT = 10.0
#: [s] how long ``ray.init`` may take to connect to it (tried first in a process of its own)
RAY_INIT_TIMEOUT = 30.0


class BatchInterrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM during :func:`run_batch`: the tasks not finished were cancelled and their
    workers ended; the records of the finished ones are in the record file (``recorded`` of them
    in this run). The command line exits 130."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.recorded = 0


#: how many characters of a crashed task's traceback its record keeps (the last ones)
CRASH_TRACEBACK_CHARS = 4000


# ---------------------------------------------------------------------- a task's bug
def crash_record(exc: BaseException) -> dict:
    """What a task records of an exception that is not a :class:`~walkgen.errors.WalkgenError`
    (module docstring): ``{"internal_error": True, "error_type": its class, "error": a message
    that says it is walkgen's bug, "traceback": the last :data:`CRASH_TRACEBACK_CHARS` characters
    of its traceback}``."""
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    return {"internal_error": True, "error_type": type(exc).__name__,
            "error": f"internal error ({type(exc).__name__}: {exc}): a walkgen bug, not a result of the "
                     f"inputs; please report it with the traceback in this record",
            "traceback": text[-CRASH_TRACEBACK_CHARS:]}


# ---------------------------------------------------------------------- the record file
def read_records(path: str | os.PathLike) -> list[dict]:
    """The records of a JSONL record file (none if it does not exist); a last line cut short by an
    interruption, or a line that is not a record with an ``"id"``, is dropped (and removed from the
    file, so that appending goes on cleanly)."""
    path = Path(path)
    if not path.exists():
        return []
    text = path.read_text()
    records, good = [], []
    for line in text.splitlines(keepends=True):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if not line.endswith("\n") or not isinstance(rec, dict) or "id" not in rec:
            continue
        records.append(rec)
        good.append(line)
    if "".join(good) != text:
        write_text(path, "".join(good))
    return records


def record_line(record: dict) -> str:
    """One record as a line of the record file (what :func:`run_batch` appends)."""
    return json.dumps(record, sort_keys=True) + "\n"


def drop_records(path: str | os.PathLike, drop: Callable[[dict], bool]) -> int:
    """Remove from the record file the records for which ``drop(record)`` is true (atomically);
    how many were removed. Their items are then run again, their ids being missing."""
    records = read_records(path)
    kept = [r for r in records if not drop(r)]
    if len(kept) != len(records):
        write_text(Path(path), "".join(map(record_line, kept)))
    return len(records) - len(kept)


# ---------------------------------------------------------------------- local processes
def _worker_signals() -> None:
    """A local worker's signals: a Ctrl-C to the terminal's process group is the batch's to handle
    (it ends the workers itself); SIGTERM ends a worker at once, as by default."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class LocalTasks:
    """Results of ``task(item)`` for each of ``items`` as they finish, ``jobs`` worker processes at a time."""

    def __init__(self, task: Callable, items: list, jobs: int):
        self.pool = ProcessPoolExecutor(max_workers=min(jobs, max(1, len(items))), initializer=_worker_signals)
        self.futures = []
        try:
            for item in items:  # (the workers start with the first submissions)
                self.futures.append(self.pool.submit(task, item))
        except BaseException:  # a signal while submitting: no worker is left behind
            self.stop()
            raise

    def __iter__(self):
        from concurrent.futures.process import BrokenProcessPool

        for fut in as_completed(self.futures):
            try:
                yield fut.result()
            except BrokenProcessPool:
                raise WalkgenError("a worker process died (killed from outside?); the finished tasks are "
                                   "recorded: run the same command again to resume") from None

    def stop(self) -> None:
        """Cancel what has not started and end the workers now (their tasks are lost, not recorded)."""
        procs = list((getattr(self.pool, "_processes", None) or {}).values())
        self.pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.kill()
        for p in procs:
            p.join(timeout=5)

    def close(self) -> None:
        self.pool.shutdown(wait=True)


# ---------------------------------------------------------------------- Ray
def connect_runner(jobs: int | None, ray_address: str | None, what: str) -> None:
    """The runner's options checked before anything runs or is written, then Ray connected to if
    asked (:func:`connect_ray`): ``jobs`` a whole number >= 1 or None (every core), and not given
    beside ``ray_address``, where it could not act (the cluster runs as many of ``what`` at a time
    as it has CPUs)."""
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ConfigError(f"jobs must be a whole number >= 1, got {jobs!r}")
    if ray_address and jobs is not None:
        raise ConfigError(f"jobs = {jobs} with Ray would change nothing: the cluster runs as many {what} at a "
                          f"time as it has CPUs; leave out jobs (--jobs) or Ray (--ray)")
    if ray_address:
        connect_ray(ray_address)


def connect_ray(address: str, timeout: float = RAY_CONNECT_TIMEOUT) -> None:
    """Connect to the Ray cluster at ``address`` unless this process already is (before any output).

    A ``HOST:PORT`` or ``ray://HOST:PORT`` address is first probed with a TCP connection of at most
    ``timeout`` seconds, then connected to by ``ray.init`` in a process of its own that is given
    :data:`RAY_INIT_TIMEOUT` (Ray itself waits for an address where nothing listens, or where
    something that is not Ray does, for as long as one lets it). Every failure is a
    :class:`~walkgen.errors.ConfigError` naming the address."""
    try:
        # lazy: Ray is loaded only by the code that needs it
        import ray
    except ImportError:
        raise ConfigError("--ray needs Ray: pip install 'walkgen[cluster]'") from None
    if ray.is_initialized():
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if address != "auto" and sep:
        try:
            socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
        except (OSError, ValueError) as exc:
            why = "timed out" if isinstance(exc, TimeoutError) else (getattr(exc, "strerror", None) or exc)
            raise ConfigError(f"cannot connect to the Ray cluster at {address!r}: {why} "
                              f"(waited at most {timeout:g} s)") from None
    if address != "auto":  # something may listen there that is not Ray, and ray.init waits for it forever
        _probe_ray(address, RAY_INIT_TIMEOUT)
    try:
        ray.init(address=address, log_to_driver=False, logging_level="WARNING")  # no INFO lines: the output is ours
    except (ConnectionError, ValueError, RuntimeError, TimeoutError) as exc:
        if address == "auto":  # Ray's own advice names its flags (--address, RAY_ADDRESS), not walkgen's
            raise ConfigError("--ray auto found no Ray cluster running on this machine: start one "
                              "(ray start --head --num-cpus N) or give its address (--ray HOST:PORT)") from None
        raise ConfigError(f"cannot connect to the Ray cluster at {address!r}: {exc}") from None


def _probe_ray(address: str, timeout: float) -> None:
    """``ray.init(address)`` in a process of its own, given at most ``timeout`` seconds."""
    code = ("import sys, ray\nray.init(address=sys.argv[1], log_to_driver=False, logging_level='ERROR')\n"
            "ray.shutdown()\n")
    try:
        proc = subprocess.run([sys.executable, "-c", code, address], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise ConfigError(f"cannot connect to the Ray cluster at {address!r}: no Ray answered there within "
                          f"{timeout:g} s") from None
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise ConfigError(f"cannot connect to the Ray cluster at {address!r}: {last}")


class RayTasks:
    """Results of ``task(item)`` for each of ``items`` as they finish, each a Ray task (retried up
    to 3 times when its worker dies). Uses the Ray instance this process is connected to
    (:func:`connect_ray`; ``auto``: the cluster on this machine; ``ray://HOST:PORT``: a remote one,
    whose workers need walkgen installed)."""

    def __init__(self, task: Callable, items: list):
        # lazy: Ray is loaded only by the code that needs it
        import ray

        remote = ray.remote(max_retries=3, retry_exceptions=False)(task)
        self.refs = [remote.remote(item) for item in items]

    def __iter__(self):
        # lazy: Ray is loaded only by the code that needs it
        import ray

        while self.refs:
            done, self.refs = ray.wait(self.refs, num_returns=1, timeout=0.5)  # short waits: signals get in
            if done:
                yield ray.get(done[0])

    def stop(self) -> None:
        # lazy: Ray is loaded only by the code that needs it
        import ray

        for ref in self.refs:
            ray.cancel(ref, force=True)  # force: the worker process running it is ended
        self.refs = []

    def close(self) -> None:
        pass


# ---------------------------------------------------------------------- signals
@contextlib.contextmanager
def interruptible(stop: Callable[[], object]):
    """SIGINT and SIGTERM raise :class:`BatchInterrupted` (the caller calls ``stop()`` and lets it
    out); a second one calls ``stop()`` and ends the process at once (exit 130). Only in the main
    thread (where Python delivers signals); elsewhere nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    seen = []

    def handler(signum, frame):
        if seen:
            stop()
            os._exit(130)
        seen.append(signum)
        raise BatchInterrupted(signum)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


# ---------------------------------------------------------------------- the run
def run_batch(task: Callable, items: Iterable, records_path: str | os.PathLike, *, jobs: int | None = None,
              ray_address: str | None = None, finish: Callable[[object], dict] | None = None,
              show_progress: bool = True, desc: str = "tasks", unit: str = "task",
              postfix: Callable[[list[dict]], str] | None = None) -> list[dict]:
    """Run ``task(item)`` for every item (module docstring), ``jobs`` processes at a time (default:
    every core) or as Ray tasks with ``ray_address``; ``finish(result)`` (default: the result
    itself) gives each record, which is appended to ``records_path`` as one JSON line as it
    finishes. ``postfix(records so far)``: a short text beside the progress bar. Returns the
    records of this run; raises :class:`BatchInterrupted` on SIGINT or SIGTERM (its ``recorded``:
    how many were kept)."""
    # lazy: tqdm is loaded only by the code that needs it
    from tqdm import tqdm

    items = list(items)
    if ray_address:
        connect_ray(ray_address)
    finish = finish or (lambda result: result)
    jobs = jobs or os.cpu_count() or 1
    records: list[dict] = []
    runner = None
    with interruptible(lambda: runner is not None and runner.stop()):
        bar = tqdm(total=len(items), desc=desc, unit=unit, disable=not show_progress, dynamic_ncols=True)
        try:
            runner = RayTasks(task, items) if ray_address else LocalTasks(task, items, jobs)
            with Path(records_path).open("a") as f:
                for result in runner:
                    rec = finish(result)
                    f.write(record_line(rec))
                    f.flush()
                    records.append(rec)
                    bar.update(1)
                    if postfix is not None:
                        bar.set_postfix_str(postfix(records))
        except BaseException as exc:
            if runner is not None:
                runner.stop()
            if isinstance(exc, BatchInterrupted):
                exc.recorded = len(records)
            raise
        else:
            runner.close()
        finally:
            bar.close()
    return records
