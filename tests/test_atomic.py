"""Outputs are written whole or not at all."""

from __future__ import annotations

import pytest

from walkgen.atomic import atomic_path, write_text


def test_failed_write_leaves_nothing_and_keeps_the_old_file(tmp_path):
    target = tmp_path / "plan.csv"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half a file")
            raise RuntimeError("solver died")
    assert list(tmp_path.iterdir()) == []
    write_text(target, "good\n")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError
    assert target.read_text() == "good\n"
    assert [p.name for p in tmp_path.iterdir()] == ["plan.csv"]
    assert target.stat().st_mode & 0o044  # readable by others, not mkstemp's 0600
