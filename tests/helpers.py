"""Helpers shared by the test modules (imported as ``helpers``; pytest puts tests/ on sys.path)."""

from __future__ import annotations

import csv
import hashlib
import io
import json
from pathlib import Path

import numpy as np


def write_validation_folder(folder: Path, plan_csv: Path, cols: dict, summary: dict, keep=None) -> Path:
    """A validation folder as ``walkgen validate`` writes it (``sim.csv`` with ``cols``, rows
    ``keep``; ``validation.json`` with ``summary``), with the hashes that tie it to ``plan_csv``."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    rows = np.column_stack(list(cols.values()))
    writer.writerows(rows if keep is None else rows[keep])
    text = buf.getvalue()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sim.csv").write_text(text)
    summary = {**summary, "plan": {"path": str(plan_csv), "sha256": hashlib.sha256(Path(plan_csv).read_bytes()).hexdigest()},
               "files": {"sim_csv": "sim.csv", "sim_csv_sha256": hashlib.sha256(text.encode()).hexdigest()}}
    (folder / "validation.json").write_text(json.dumps(summary))
    return folder
