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
    module = package / "control" / "locomotion.py"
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
    (package / "control" / "swing.py").rename(package / "control" / "swing2.py")
    assert source_digest(package, ("*.py",)) != before
    (package / "control" / "swing2.py").rename(package / "control" / "swing.py")
    (package / "extra.py").write_text("")
    assert source_digest(package, ("*.py",)) != before


def test_an_extra_file_is_hashed_too(tmp_path: Path) -> None:
    package = _copy(tmp_path)
    weights = package / "config" / "search.toml"
    before = source_digest(package, ("*.py",), extra=(weights,))
    assert before != source_digest(package, ("*.py",))
    weights.write_text(weights.read_text().replace("pos_err = 50.0", "pos_err = 51.0", 1))
    assert source_digest(package, ("*.py",), extra=(weights,)) != before


REPO = SIM.parent


def _append(path: Path, text: str = "\n# an edit\n") -> None:
    path.write_text(path.read_text() + text)


def test_editing_a_command_or_a_plot_keeps_every_cached_run_and_editing_run_code_does_not(tmp_path: Path) -> None:
    from sim.runs.run import run_source_digest, sim_source_digest  # DART loads only for this test

    ignore = shutil.ignore_patterns("__pycache__", "meshes")
    for package in ("sim", "spinestudy"):
        shutil.copytree(REPO / package, tmp_path / package, ignore=ignore)
    digest = run_source_digest(tmp_path)
    assert digest == sim_source_digest()  # the copy's is the installed code's
    for not_run in (
        "sim/cli.py",
        "sim/plots/hildebrand.py",
        "sim/experiments/sweep.py",
        "sim/experiments/optimiser.py",
        "sim/experiments/batch.py",
        "sim/experiments/search.py",
        "spinestudy/cli.py",
        "spinestudy/commands.py",
        "spinestudy/run.py",
    ):
        _append(tmp_path / not_run)
        assert run_source_digest(tmp_path) == digest, not_run
    for run_code in (
        "sim/physics/world.py",
        "sim/control/locomotion_parts.py",
        "sim/runs/footfall.py",
        "sim/runs/search_cost.py",
        "sim/control/strategies.py",
        "spinestudy/config.py",
        "sim/config/search.toml",
    ):
        _append(tmp_path / run_code)
        assert run_source_digest(tmp_path) != digest, run_code
        digest = run_source_digest(tmp_path)


def test_the_run_code_is_what_importing_the_run_loop_loads() -> None:
    """The static walk finds at least every sim and spinestudy module that a run's import really loads."""
    import subprocess
    import sys

    from spinestudy.sourcehash import imported_sources

    listed = {
        path.relative_to(REPO).as_posix() for path in imported_sources(REPO, "sim.runs.run", ("sim", "spinestudy"))
    }
    loaded = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, sim.runs.run; print(*(m.__file__ for m in list(sys.modules.values())"
            " if m.__name__.split('.')[0] in ('sim', 'spinestudy') and getattr(m, '__file__', None)))",
        ],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
    ).stdout.split()
    assert {Path(path).resolve().relative_to(REPO).as_posix() for path in loaded} <= listed
    assert "sim/physics/world.py" in listed and "sim/runs/search_cost.py" in listed
    assert (
        not {path for path in listed if path.startswith(("sim/experiments/", "sim/plots/"))}
        and "sim/cli.py" not in listed
    )
