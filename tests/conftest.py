"""Suite-wide: the kernels compiled once, the shipped study's real runs simulated once, the modules' order.

With `--dist loadfile` a module stays on one worker, so a long module that starts last keeps one worker
busy while the other idles; the modules below (the longest, by `pytest --durations=0` summed per module)
start first and the rest fill in around them (`make test` passes `--no-loadscope-reorder`, so xdist
keeps this order instead of sorting the modules by their number of tests).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from tests.shared import build_once

REPO = Path(__file__).resolve().parents[1]
LONGEST_FIRST = (
    "tests/render/test_stimuli.py",
    "tests/sim/test_spine_runs.py",
    "tests/survey/test_browser.py",
    "tests/analysis/test_cli.py",
    "tests/survey/test_durability.py",
    "tests/test_run.py",
    "tests/analysis/test_power.py",
    "tests/sim/test_optimiser.py",
    "tests/analysis/test_calibration.py",
    "tests/survey/test_fuzz.py",
    "tests/sim/test_energetics.py",
    "tests/survey/test_watching.py",
    "tests/survey/test_cli.py",
    "tests/survey/test_hardening.py",
)


def kernels_cached() -> bool:
    """Whether numba holds the simulator's compiled kernels on disk: under NUMBA_CACHE_DIR if it is set,
    else beside sim's source."""
    root = Path(os.environ.get("NUMBA_CACHE_DIR") or REPO / "sim")
    return root.is_dir() and next(root.rglob("*.nbi"), None) is not None


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist starts its workers
def pytest_sessionstart(session: pytest.Session) -> None:
    """On a fresh checkout, compile the simulator's kernels once, before any worker starts: numba caches them
    on disk, so every later process (the xdist workers, their Dask workers, the CLI's subprocesses) loads them.
    Otherwise each of those compiles its own copy of the same kernels at once, about 40 CPU-seconds apiece.
    Only a distributed session (`make test`, `make test-fast`) does it: a single-process one compiles once anyway."""
    distributed = bool(session.config.getoption("numprocesses", None))
    if os.environ.get("PYTEST_XDIST_WORKER") or not distributed or session.config.option.collectonly:
        return
    if kernels_cached():  # loading the cache is quick; numba recompiles only the kernels whose source changed
        return
    with tempfile.TemporaryDirectory() as folder:  # a short walk reaches every kernel of a run
        command = ["simulate", "--gait", "walk", "--strategy", "foot", "--duration", "0.2", "--out", folder + "/run"]
        subprocess.run([sys.executable, "-m", "spinestudy", *command], capture_output=True, check=False, cwd=REPO)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {module: i for i, module in enumerate(LONGEST_FIRST)}
    # a stable sort: every other module keeps its place in the collection, after these
    items.sort(key=lambda item: rank.get(item.path.relative_to(REPO).as_posix(), len(rank)))


def simulate_shipped_runs(folder: Path) -> Path:
    """`spinestudy stimuli`'s runs of data/study.toml (every gait and strategy, the traps' limp robot) in
    `folder`/runs; a run is a folder named by its config's digest, so any test asking for the same
    config (`sim.experiments.batch.run_batch` on `folder`/runs) reads it instead of simulating it again."""
    from render.design import make_design  # DART, numba and Dask load when a test first needs the runs
    from render.stimuli import clip_plans, simulate_runs, trap_plans
    from spinestudy.study import load_study

    study = load_study(REPO / "data" / "study.toml")
    simulate_runs(study, clip_plans(study, make_design(study)) + trap_plans(study), folder, None, 2)
    return folder


@pytest.fixture(scope="session")
def shipped_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder whose `runs/` holds the shipped study's 10 s runs, made once for all xdist workers."""
    return build_once(tmp_path_factory, "shipped-study", simulate_shipped_runs)
