"""What a run loads: a Dask or spawned worker imports the run loop, never the plots."""

import json
import subprocess
import sys

RUN_PATH = """
import json, sys
import sim.experiments.batch, sim.runs.run
print(json.dumps(sorted({name.split(".")[0] for name in sys.modules})))
"""


def test_a_worker_does_not_import_matplotlib() -> None:
    proc = subprocess.run([sys.executable, "-c", RUN_PATH], capture_output=True, text=True, check=True)
    loaded = set(json.loads(proc.stdout))
    assert {"dartpy", "numba"} <= loaded  # the run path itself
    assert not {"matplotlib", "distributed", "render", "analysis", "click"} & loaded
