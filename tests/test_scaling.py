"""A sweep on a Dask cluster of separate processes, started as docs/scaling.md tells a user to.

The scheduler and both workers are `dask scheduler` / `dask worker` processes
on 127.0.0.1, exactly what runs on other hosts in a real deployment; only the
addresses differ.
"""

from __future__ import annotations

import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest

DASK = str(Path(sys.executable).with_name("dask"))
SPINESTUDY = [sys.executable, "-m", "spinestudy"]
DURATION_S = 3.0  # ramp to 0.4 m/s, 1 s settling, a steady window left


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """tcp:// address of a running scheduler with two single-threaded workers; all stopped afterwards."""
    logs = tmp_path_factory.mktemp("dask")
    address = f"tcp://127.0.0.1:{_free_port()}"
    commands = [[DASK, "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1], "--no-dashboard"]]
    commands += [
        [
            DASK,
            "worker",
            address,
            "--nthreads",
            "1",
            "--no-dashboard",
            "--local-directory",
            str(logs / f"w{i}"),
            "--name",
            f"worker-{i}",
        ]
        for i in range(2)
    ]
    from distributed import Client  # Dask loads when the cluster starts, not at collection

    procs = []
    try:
        for i, command in enumerate(commands):
            with (logs / f"{i}.log").open("w") as log:  # the child keeps its own descriptor
                procs.append(subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT))
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _runs_per_worker(address: str) -> dict[str, int]:
    """How many simulation tasks (keys `run-<digest>`, see sim.experiments.batch) each worker finished."""

    def finished(dask_worker: object) -> int:
        log = dask_worker.state.log  # type: ignore[attr-defined]
        return len({entry[0] for entry in log if str(entry[0]).startswith("run-") and entry[2] == "memory"})

    from distributed import Client

    with Client(address, timeout="30s") as client:
        return {
            info["name"]: count
            for info, count in zip(
                client.scheduler_info()["workers"].values(), client.run(finished).values(), strict=True
            )
        }


@pytest.mark.slow
def test_a_sweep_runs_on_a_separately_started_scheduler_and_workers(scheduler: str, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    proc = subprocess.run(
        [
            *SPINESTUDY,
            "sweep",
            "--gait",
            "walk",
            "--strategy",
            "fixed",
            "--vx",
            "0.3:0.4:0.1",
            "--duration",
            str(DURATION_S),
            "--out",
            str(out),
            "--scheduler",
            scheduler,
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    table = pd.read_csv(out / "cot.csv")
    assert table.cmd_vx.tolist() == [0.3, 0.4]
    assert table.stable.all() and (table.cot > 0).all()
    assert table.mean_vx.tolist() == pytest.approx([0.3, 0.4], rel=0.25)
    assert sorted((out / "runs").glob("*/meta.json")) and len(list((out / "runs").glob("*/meta.json"))) == 2
    assert sum(_runs_per_worker(scheduler).values()) == 2  # the cluster's workers simulated both runs
