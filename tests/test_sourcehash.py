"""A package's source hash changes with any byte, name or file of its source, and only with those."""

from __future__ import annotations

import shutil
from pathlib import Path

from spinestudy.sourcehash import source_digest

SIM = Path(__file__).parents[1] / "sim"


def _copy(tmp_path: Path) -> Path:
    return Path(shutil.copytree(SIM, tmp_path / "sim", ignore=shutil.ignore_patterns("__pycache__", "meshes")))


def test_one_changed_source_byte_changes_the_hash(tmp_path: Path) -> None:
    package = _copy(tmp_path)
    before = source_digest(package, ("*.py",))
    assert before == source_digest(SIM, ("*.py",))  # the copy's is the original's: paths are relative
    module = package / "locomotion.py"
    text = module.read_bytes()
    module.write_bytes(text.replace(b"0.0", b"0.1", 1))
    assert source_digest(package, ("*.py",)) != before
    module.write_bytes(text)
    assert source_digest(package, ("*.py",)) == before


def test_a_renamed_or_added_module_changes_the_hash_and_caches_do_not(tmp_path: Path) -> None:
    package = _copy(tmp_path)
    before = source_digest(package, ("*.py",))
    (package / "__pycache__").mkdir()
    (package / "__pycache__" / "gait.py").write_text("x = 1\n")
    (package / "notes.txt").write_text("not source\n")
    assert source_digest(package, ("*.py",)) == before
    (package / "swing.py").rename(package / "swing2.py")
    assert source_digest(package, ("*.py",)) != before
    (package / "swing2.py").rename(package / "swing.py")
    (package / "extra.py").write_text("")
    assert source_digest(package, ("*.py",)) != before


def test_an_extra_file_is_hashed_too(tmp_path: Path) -> None:
    package = _copy(tmp_path)
    weights = package / "config" / "search.toml"
    before = source_digest(package, ("*.py",), extra=(weights,))
    assert before != source_digest(package, ("*.py",))
    weights.write_text(weights.read_text().replace("pos_err = 50.0", "pos_err = 51.0", 1))
    assert source_digest(package, ("*.py",), extra=(weights,)) != before
