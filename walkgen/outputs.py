"""The files walkgen writes into an output folder, and the checks made before writing them.

Every file in a folder belongs to one plan: ``plan.json`` records the SHA-256 of the
``plan.csv`` beside it, ``validation.json`` the SHA-256 of the plan it replayed and of its
``sim.csv``, and a recording the plan's SHA-256 as a recording property. Files derived from a
plan (:data:`DERIVED_FILES`) go stale when a new plan is written into their folder;
:func:`remove_stale` takes them away.

The checks (:func:`check_output_dir`, :func:`check_output_file`) run before any long
computation, so that a bad ``-o`` costs nothing and leaves nothing behind.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

from walkgen.errors import OutputError

PLAN_CSV = "plan.csv"
PLAN_JSON = "plan.json"
VALIDATION_JSON = "validation.json"
SIM_CSV = "sim.csv"
#: the plan a replanning replay tracked (the given plan spliced with each replan that took effect)
TRACKED_CSV = "tracked.csv"
#: a stabilized replay's state estimate against MuJoCo's state, tick by tick
ESTIMATE_CSV = "estimate.csv"
RECORDING = "walk.rrd"
#: figure name -> file name of the figures :func:`walkgen.viz.write_figures` can write (the paper's
#: Figs. 4-7, the footsteps, the validation's); :data:`walkgen.viz.figures.FIGURES` adds their sizes.
FIGURE_FILES = {
    "fig4": "fig4_desired_zmp.png",
    "fig5": "fig5_prescribed_motions.png",
    "fig6": "fig6_hip_x.png",
    "fig7": "fig7_stick_diagram.png",
    "validation_cop": "validation_cop_zmp.png",
    "validation_base": "validation_base.png",
    "footsteps": "footsteps.png",
}
#: Files made from a plan.csv; stale once another plan is written into their folder.
DERIVED_FILES = (VALIDATION_JSON, SIM_CSV, TRACKED_CSV, ESTIMATE_CSV, RECORDING, *FIGURE_FILES.values())


def sha256_text(text: str) -> str:
    """Hex SHA-256 of ``text`` as written to a file (UTF-8)."""
    return hashlib.sha256(text.encode()).hexdigest()


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_output_dir(path: str | os.PathLike, what: str = "output folder") -> Path:
    """Make sure ``path`` is, or can be made, a folder that can be written to.

    Nothing is created: the folder itself, or its nearest existing parent, is probed with a
    temporary file. Raises :class:`~walkgen.errors.OutputError` naming the cause: an existing
    file of that name, a parent that is a file, no permission, a read-only filesystem.
    """
    path = Path(path)
    if "\x00" in str(path):  # (exists() says no, the first write raised ValueError: embedded null byte)
        raise OutputError(f"{what} {str(path)!r}: a path cannot hold a NUL character ('\\x00')")
    if path.exists() and not path.is_dir():
        raise OutputError(f"{what} {str(path)!r} is an existing file, not a folder")
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise OutputError(f"cannot make {what} {str(path)!r}: {str(existing)!r} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".walkgen-write-test.", dir=existing)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"cannot write into {what} {str(path)!r}: {exc.strerror or exc}") from None
    return path


def check_output_file(path: str | os.PathLike, what: str = "output file") -> Path:
    """Make sure a file can be written at ``path`` (its folder is checked as by :func:`check_output_dir`)."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{what} {str(path)!r} is an existing folder; give a file name")
    check_output_dir(path.parent, f"folder of the {what}")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"cannot overwrite {what} {str(path)!r}: permission denied")
    return path


def remove_stale(folder: str | os.PathLike, keep: tuple = (), plan_sha256: str | None = None) -> list[Path]:
    """Remove the :data:`DERIVED_FILES` in ``folder`` (except ``keep``); the paths removed.

    With ``plan_sha256``, a validation of that plan (its ``validation.json`` records it, with its
    ``sim.csv``) is not stale and is kept: it was written for the plan now being written."""
    if plan_sha256 is not None and _validation_of(Path(folder), plan_sha256):
        keep = (*keep, VALIDATION_JSON, SIM_CSV, TRACKED_CSV, ESTIMATE_CSV)
    removed = []
    for name in DERIVED_FILES:
        path = Path(folder) / name
        if name not in keep and path.is_file():
            try:
                path.unlink()
            except OSError as exc:
                raise OutputError(f"cannot remove the stale {str(path)!r}: {exc.strerror or exc}") from None
            removed.append(path)
    return removed


def _validation_of(folder: Path, plan_sha256: str) -> bool:
    """Whether ``folder/validation.json`` is a validation of the plan with SHA-256 ``plan_sha256``."""
    try:
        summary = json.loads((folder / VALIDATION_JSON).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(summary, dict) and (summary.get("plan") or {}).get("sha256") == plan_sha256
