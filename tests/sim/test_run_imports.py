"""What a run loads: a Dask or spawned worker imports the run loop and the search's task, never the plots."""

import json
import subprocess
import sys

RUN_PATH = """
import json, sys
import sim.experiments.batch, sim.experiments.search, sim.runs.run
print(json.dumps(sorted(sys.modules)))
"""


def test_a_worker_does_not_import_matplotlib() -> None:
    proc = subprocess.run([sys.executable, "-c", RUN_PATH], capture_output=True, text=True, check=True)
    modules = json.loads(proc.stdout)
    loaded = {name.split(".")[0] for name in modules}
    assert {"dartpy", "numba"} <= loaded  # the run path itself
    assert not {"matplotlib", "distributed", "render", "analysis", "click"} & loaded
    assert not [name for name in modules if name.startswith(("sim.plots", "sim.cli", "sim.experiments.sweep"))]
