"""What a Dask worker imports to run a sweep's or a search's task stays free of the plotting stack."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).parents[2]


def test_a_worker_running_runs_and_search_trials_does_not_import_matplotlib() -> None:
    # the modules whose functions the sweeps and searches send to their workers
    code = (
        "import sys, sim.experiments.batch, sim.experiments.search, sim.runs.run; "
        "print(sorted(m for m in sys.modules if m.startswith(('matplotlib', 'sim.plots', 'click'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO).stdout
    assert out.strip() == "[]"
