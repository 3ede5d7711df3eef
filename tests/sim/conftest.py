"""Shared simulation fixtures: real DART runs, made once per session."""

from pathlib import Path

import pytest

from sim.run import RunConfig, RunSummary, simulate


@pytest.fixture(scope="session")
def stand_run(tmp_path_factory: pytest.TempPathFactory) -> RunSummary:
    """The 10 s stand of `spinestudy simulate --gait stand --duration 10`."""
    out: Path = tmp_path_factory.mktemp("runs") / "stand"
    return simulate(RunConfig.create(gait="stand", duration=10.0), out)


@pytest.fixture(scope="session")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> RunSummary:
    """A 1 s stand: a real, small run directory for the reader's error tests."""
    out: Path = tmp_path_factory.mktemp("runs") / "short"
    return simulate(RunConfig.create(gait="stand", duration=1.0), out)
