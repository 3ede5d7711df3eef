"""Atomic writes leave readable files behind, and nothing on failure."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from spinestudy.files import write_atomic


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_a_written_file_takes_the_mode_the_umask_gives(tmp_path: Path, umask_022: None) -> None:
    target = tmp_path / "manifest.json"
    write_atomic(target, lambda p: p.write_text("{}"))
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    assert target.read_text() == "{}"


def test_a_failed_write_leaves_no_file_and_no_temporary(tmp_path: Path) -> None:
    def fail(p: Path) -> None:
        p.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_atomic(tmp_path / "clip.webm", fail)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_rewrite_keeps_the_previous_file(tmp_path: Path) -> None:
    target = tmp_path / "scores.csv"
    write_atomic(target, lambda p: p.write_text("old"))
    with pytest.raises(ZeroDivisionError):
        write_atomic(target, lambda p: 1 / 0)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["scores.csv"]
