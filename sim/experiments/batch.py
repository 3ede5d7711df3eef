"""Run many simulations on Dask distributed, each cached under the digest of its full parameter set.

Sweeps and parameter searches both go through `run_batch`: a run whose directory
`<runs_dir>/<RunConfig.digest()>/meta.json` exists is never simulated again (the run
loop writes that directory atomically, so a half-finished run leaves nothing
behind), which makes a rerun or an interrupted batch cheap. A run that raises is
recorded with its error and the batch carries on; failures are not cached, so a
rerun retries them.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from sim.runs.run import RunConfig, simulate
from sim.runs.runlog import RunMeta, read_meta
from spinestudy.errors import SpineStudyError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunOutcome:
    config: RunConfig
    run_dir: Path
    meta: RunMeta | None  # the run's meta.json; None if it failed
    error: str | None
    cached: bool


@dataclass(frozen=True)
class BatchReport:
    outcomes: list[RunOutcome]  # in the order of the configs given
    simulated: int  # simulations actually run by this call (the cache proof counts these)
    cached: int
    failed: int

    def line(self, what: str) -> str:
        return (
            f"{what}: {len(self.outcomes)} runs, {self.simulated} simulated, "
            f"{self.cached} from cache, {self.failed} failed"
        )


def run_dir_for(config: RunConfig, runs_dir: Path) -> Path:
    return runs_dir / config.digest()


def check_output_dir(out: Path) -> None:
    """Fail early, creating nothing, if `out` cannot be created or written to."""
    ancestor = Path(out).absolute()
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise SpineStudyError(f"cannot create output directory {out}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise SpineStudyError(f"output directory {out} is not writable ({ancestor} is read-only)")


def check_workers(workers: int | None) -> None:
    if workers is not None and workers < 1:
        raise SpineStudyError(f"--workers must be at least 1, got {workers}")


def _simulate_one(config: RunConfig, run_dir: Path) -> str | None:
    """Worker task: simulate one run; any exception comes back as a one-line error."""
    try:
        simulate(config, run_dir)
    except Exception as err:  # the batch must survive one bad run
        return f"{type(err).__name__}: {err}"
    return None


@contextmanager
def dask_client(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """A client on `scheduler`, or on a LocalCluster with one single-threaded worker per core."""
    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.WARNING)  # its INFO chatter would bury the progress bar
    if scheduler:
        try:
            client = Client(scheduler, timeout="5s")
        except (OSError, TimeoutError) as err:
            raise SpineStudyError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from None
        with client:
            yield client
        return
    check_workers(workers)
    n = (os.cpu_count() or 1) if workers is None else workers
    nanny = logging.getLogger("distributed.nanny")
    level = nanny.level
    try:
        with (
            LocalCluster(
                n_workers=n,
                threads_per_worker=1,  # DART and numpy are CPU-bound: one process per core
                processes=True,
                dashboard_address=":0",  # a free port: a fixed one may be taken by another cluster
                silence_logs=logging.ERROR,
            ) as cluster,
            Client(cluster) as client,
        ):
            try:
                yield client
            finally:  # a worker slow to exit is killed at shutdown: expected, and no news to the user
                nanny.setLevel(logging.ERROR)
    finally:
        nanny.setLevel(level)


def run_batch(
    configs: Sequence[RunConfig],
    runs_dir: Path,
    scheduler: str | None = None,
    workers: int | None = None,
    desc: str = "runs",
) -> BatchReport:
    """Simulate every config not already in `runs_dir`, in parallel, with a progress bar."""
    from distributed import as_completed

    runs_dir = Path(runs_dir).absolute()  # a worker elsewhere (shared filesystem) must not resolve it from its own cwd
    unique = {config.digest(): config for config in configs}
    todo = {d: c for d, c in unique.items() if read_meta(runs_dir / d) is None}
    errors: dict[str, str] = {}
    if todo:
        with dask_client(scheduler, workers) as client:
            try:
                runs_dir.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise SpineStudyError(f"cannot create {runs_dir}: {err.strerror}") from None
            futures = {
                client.submit(_simulate_one, c, runs_dir / d, key=f"run-{d}", pure=False): d for d, c in todo.items()
            }
            with tqdm(total=len(futures), desc=desc, unit="run") as bar:
                for future in as_completed(futures):
                    digest = futures[future]
                    try:
                        error = future.result()
                    except Exception as err:  # the worker died (e.g. a crash inside the simulator)
                        error = f"worker failed: {type(err).__name__}: {err}"
                    if error:
                        errors[digest] = error
                        log.warning("run %s failed: %s", digest[:12], error)
                    bar.update()
    outcomes = []
    for config in configs:
        digest = config.digest()
        run_dir = runs_dir / digest
        meta = read_meta(run_dir)
        error = errors.get(digest) or (None if meta else "no meta.json written")
        outcomes.append(RunOutcome(config, run_dir, meta, None if meta else error, digest not in todo))
    return BatchReport(
        outcomes=outcomes,
        simulated=len(todo),
        cached=len(unique) - len(todo),
        failed=sum(o.meta is None for o in outcomes),
    )
