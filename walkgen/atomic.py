"""Atomic output: a file is either written whole or not at all, and files that belong together
are written as one unit (:func:`atomic_files`).

A file is written to a hidden temporary name beside it (``.NAME.PID.XXXX.tmp``, PID the writing
process) and renamed over it on success. A process killed before the rename leaves its temporary
file behind; the next write of that name removes the ones whose process is gone
(:func:`remove_stale_temporaries`).
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from walkgen.errors import OutputError

#: [s] a temporary file without a process id in its name (an older walkgen's) is stale after this
UNOWNED_TMP_AGE = 600.0


def _tmp_prefix(path: Path) -> str:
    return f".{path.name}."


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """Remove the temporary files of earlier writes of ``path`` whose process is gone (killed
    before its rename): ``.NAME.PID.XXXX.tmp``; one without a PID when older than
    :data:`UNOWNED_TMP_AGE`. Another live process's temporary file is left alone. The paths removed."""
    path = Path(path)
    removed = []
    try:
        candidates = list(path.parent.glob(f"{_tmp_prefix(path)}*.tmp"))
    except OSError:
        return removed
    for tmp in candidates:
        middle = tmp.name[len(_tmp_prefix(path)):].split(".")
        pid = int(middle[0]) if middle and middle[0].isdigit() and len(middle) > 2 else None
        try:
            stale = (not _process_alive(pid)) if pid is not None else \
                time.time() - tmp.stat().st_mtime > UNOWNED_TMP_AGE
            if stale and pid != os.getpid():
                tmp.unlink()
                removed.append(tmp)
        except OSError:
            continue
    return removed


def _temporary(path: Path) -> Path:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path)
        fd, tmp = tempfile.mkstemp(prefix=f"{_tmp_prefix(path)}{os.getpid()}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    except ValueError as exc:  # a NUL in the path: "embedded null byte"
        raise OutputError(f"cannot write {str(path)!r}: {exc} (a path cannot hold a NUL character)") from None
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; a normal file is 0666 less the umask
    return tmp_path


def _rename(tmp: Path, path: Path) -> None:
    try:
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` only on success.

    A location that cannot be written raises :class:`~walkgen.errors.OutputError`.
    """
    with atomic_files([path]) as (tmp,):
        yield tmp


@contextlib.contextmanager
def atomic_files(paths) -> Iterator[list[Path]]:
    """Yield temporary paths beside ``paths``; on success rename them over ``paths`` in order, the
    last one last, after removing the old last file first. A reader that trusts the other files
    only through the last one (``validation.json`` recording the SHA-256 of its ``sim.csv``) then
    sees either the new set or no last file, never an old last file beside new others it does
    not describe (the hashes tell even that apart). Nothing is renamed if the block fails."""
    paths = [Path(p) for p in paths]
    temps: list[Path] = []
    try:
        for p in paths:
            temps.append(_temporary(p))
        yield temps
        if len(paths) > 1 and paths[-1].exists():
            try:
                paths[-1].unlink()
            except OSError as exc:
                raise OutputError(f"cannot replace {str(paths[-1])!r}: {exc.strerror or exc}") from None
        for tmp, p in zip(temps, paths):
            _rename(tmp, p)
    finally:
        for tmp in temps:
            if tmp.exists():
                tmp.unlink()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json(path: str | os.PathLike, obj: Any) -> None:
    write_text(path, json_text(obj))


def json_text(obj: Any) -> str:
    """``obj`` as :func:`write_json` writes it."""
    return json.dumps(obj, indent=2, sort_keys=False) + "\n"
