"""Shared simulation fixtures: real DART runs, made once per session (once for all xdist workers)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from tests.shared import build_once

if TYPE_CHECKING:
    from sim.runs.run import RunSummary


def stand(out: Path, duration: float) -> RunSummary:
    from sim.runs.run import RunConfig, simulate  # DART and numba load when a test first needs a run

    return simulate(RunConfig.create(gait="stand", duration=duration), out)


@pytest.fixture(scope="session")
def stand_run(tmp_path_factory: pytest.TempPathFactory) -> RunSummary:
    """The 10 s stand of `spinestudy simulate --gait stand --duration 10`."""
    return build_once(tmp_path_factory, "stand", lambda out: stand(out, 10.0))


@pytest.fixture(scope="session")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> RunSummary:
    """A 1 s stand: a real, small run directory for the reader's error tests."""
    return build_once(tmp_path_factory, "short", lambda out: stand(out, 1.0))
