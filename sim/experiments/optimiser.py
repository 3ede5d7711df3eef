"""The search driver: an Optuna study whose trials run on Dask, kept in an Optuna storage and resumable.

Why Optuna: the search space is 6–8 bounded continuous parameters of very different scales,
with a periodic phase or two, each trial a 10 s simulation (seconds of CPU), so only a few
hundred trials are affordable. Its samplers need no gradient and cope with trials that fail (an
unstable run is reported as UNSTABLE_COST, worse than any that counts); TPE (each parameter on its
own, or jointly) and CMA-ES (a population of about ten per generation, on the ranges scaled to
[0, 1]) are offered side by side (sim/experiments/samplers.py) and compared by bench/search.py
(docs/search.md). Optuna also gives the persistent storage (SQLite, PostgreSQL), enqueued seed
trials, ask-and-tell for running trials on Dask, a grid sampler for the paper's grid and parameter
importances (PED-ANOVA), all in one maintained library.

A study is resumed by running the same command again: trials that were running when the
search was killed are marked failed and their parameters enqueued again (their run, if it
finished, comes from the run cache), and `--trials N` counts the study's finished trials.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from sim.experiments.batch import check_output_dir, check_workers, dask_client, run_dir_for
from sim.experiments.samplers import check_method, make_sampler
from sim.experiments.search import (
    SEARCH_GAITS,
    UNSTABLE_COST,
    Dimension,
    SearchGrid,
    candidate_toml,
    evaluate,
    load_grid,
    params_of_table,
    search_config,
    search_space,
    seed_tables,
    table_from_params,
)
from sim.runs.arms import get_arm
from sim.runs.search_cost import CostTerms
from spinestudy.errors import SpineStudyError
from spinestudy.files import write_atomic

if TYPE_CHECKING:  # matplotlib loads in the functions that draw, not with the module
    from matplotlib.figure import Figure

DEFAULT_TRIALS = 100
_TERMS = [name for name in CostTerms.__dataclass_fields__]


@dataclass(frozen=True)
class SearchSettings:
    family: str
    gait: str
    method: str  # a name of sim.experiments.samplers.SEARCH_METHODS
    trials: int | None  # finished trials the study should have; None: DEFAULT_TRIALS, or the whole grid
    timeout_s: float | None
    out: Path
    storage: str | None  # Optuna storage URL; None: sqlite:///OUT/study.db
    study_name: str | None
    grid_file: Path | None = None
    arm: str = "none"
    duration_s: float = 10.0
    seed: int = 0
    top: int = 5
    command: str = ""
    enqueue_seeds: bool = True  # bench/search.py measures the sampler alone
    stop_at_cost: float | None = None  # stop starting trials once a stable trial costs this or less

    def storage_url(self) -> str:
        return self.storage or f"sqlite:///{(Path(self.out).absolute() / 'study.db').as_posix()}"

    def name(self) -> str:
        return self.study_name or f"{self.family}-{self.gait}-{self.method}-{self.arm}"


@dataclass(frozen=True)
class SearchResult:
    study_name: str
    storage: str
    finished: int  # trials of the study that have finished (stable or not)
    evaluated: int  # of them, evaluated by this call
    unstable: int
    best_cost: float | None
    original_cost: float | None  # the original's published parameters, in this simulator
    out: Path

    def summary(self) -> str:
        best = "no stable trial" if self.best_cost is None else f"best cost {self.best_cost:.4f}"
        original = "" if self.original_cost is None else f" (the original's parameters: {self.original_cost:.4f})"
        return (
            f"search {self.study_name}: {self.finished} trials ({self.evaluated} now, {self.unstable} unstable), "
            f"{best}{original}; study in {self.storage}; candidates in {self.out / 'candidates.csv'}"
        )


def run_search(settings: SearchSettings, scheduler: str | None = None, workers: int | None = None) -> SearchResult:
    """Validate everything, then run (or resume) the study until it has its trials or runs out of time."""
    import optuna

    if settings.gait not in SEARCH_GAITS:
        raise SpineStudyError(f"unknown search gait {settings.gait!r}; valid gaits: {', '.join(SEARCH_GAITS)}")
    grid = load_grid(settings.family, settings.grid_file)
    get_arm(settings.arm)
    check_method(settings.method)
    if settings.trials is not None and settings.trials < 1:
        raise SpineStudyError(f"--trials must be at least 1, got {settings.trials}")
    if settings.timeout_s is not None and not settings.timeout_s > 0:
        raise SpineStudyError(f"--timeout must be positive, got {settings.timeout_s}")
    if settings.top < 1:
        raise SpineStudyError(f"--top must be at least 1, got {settings.top}")
    dims, fixed = search_space(grid)
    seeds = seed_tables(grid, settings.gait)
    search_config(grid, settings.gait, seeds[0][1], settings.arm, settings.duration_s)  # gait, duration, arm
    check_workers(workers)
    out = Path(settings.out)
    check_output_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage, study = _open_study(settings, grid, dims)
    try:
        _recover_interrupted(study)
        if settings.enqueue_seeds and not study.user_attrs.get("seeded"):
            for label, table in seeds:  # the first trials: the original's published parameters, then the shipped ones
                study.enqueue_trial(params_of_table(grid, table, dims), user_attrs={"seed": label, "table": table})
            study.set_user_attr("seeded", True)
        target = settings.trials or (grid.size() if settings.method == "grid" else DEFAULT_TRIALS)
        evaluated = _optimise(study, settings, grid, dims, fixed, target, scheduler, workers)
        return _write_outputs(study, settings, grid, evaluated)
    finally:
        storage.engine.dispose()  # close the pooled database connections


def _open_study(settings: SearchSettings, grid: SearchGrid, dims: list[Dimension]) -> tuple[Any, Any]:
    """(the storage, the study in it), created or loaded, its identity checked and its sampler set."""
    import optuna
    from sqlalchemy.exc import ArgumentError, IntegrityError, OperationalError

    url = settings.storage_url()
    try:
        storage = _rdb_storage(url)
        study = optuna.create_study(study_name=settings.name(), storage=storage, load_if_exists=True)
    except (ArgumentError, OperationalError, IntegrityError, ValueError, ImportError) as err:
        raise SpineStudyError(f"cannot open the Optuna storage {url}: {err}".splitlines()[0]) from None
    # a resumed search must not redraw the points it drew before: seed the sampler past them
    seed = settings.seed + len(study.trials)
    space = {
        f"{joint}.{field}": values
        for joint, table in (("pitch", grid.pitch), ("yaw", grid.yaw))
        for field, values in table.items()
        if len(values) > 1
    }
    study.sampler = make_sampler(settings.method, seed, space)
    identity = {
        "family": settings.family,
        "gait": settings.gait,
        "method": settings.method,
        "arm": settings.arm,
        "duration_s": settings.duration_s,
    }
    recorded = {key: study.user_attrs.get(key) for key in identity}
    if any(value is not None for value in recorded.values()) and recorded != identity:
        raise SpineStudyError(
            f"study {settings.name()!r} in {url} was made for {recorded}, not {identity}; give another --study-name"
        )
    for key, value in identity.items():
        study.set_user_attr(key, value)
    return storage, study


def _rdb_storage(url: str, attempts: int = 5) -> Any:
    """Optuna's RDB storage at `url`. Two processes opening a new storage at once (a search and a
    monitor, or searches sharing one database) race to create its tables, and the loser gets
    "table already exists" or an IntegrityError from the schema's version row; by the next
    attempt the tables exist. A storage that is really unreachable fails on the last attempt."""
    import optuna
    from sqlalchemy.exc import IntegrityError, OperationalError

    for attempt in range(attempts - 1):
        try:
            return optuna.storages.RDBStorage(url)
        except (IntegrityError, OperationalError):
            time.sleep(0.2 * (attempt + 1))
    return optuna.storages.RDBStorage(url)


def _recover_interrupted(study: Any) -> None:
    """Trials left running by a killed search: mark them failed and run their parameters again.

    A search killed inside `ask` leaves a trial with only some of its parameters drawn; the
    repeat keeps those and draws the rest."""
    from optuna.trial import TrialState

    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study._storage.set_trial_state_values(trial._trial_id, state=TrialState.FAIL)
        study.enqueue_trial(
            trial.params, user_attrs={k: v for k, v in trial.user_attrs.items() if k in ("seed", "table")}
        )


def _distributions(dims: list[Dimension]) -> dict[str, Any]:
    from optuna.distributions import FloatDistribution

    return {dim.name: FloatDistribution(dim.low, dim.high, log=dim.log) for dim in dims}


def _optimise(
    study: Any,
    settings: SearchSettings,
    grid: SearchGrid,
    dims: list[Dimension],
    fixed: dict[str, float],
    target: int,
    scheduler: str | None,
    workers: int | None,
) -> int:
    """Ask for trials, run them on Dask with one in flight per worker, tell their costs; returns how many ran."""
    from distributed import wait
    from optuna.trial import TrialState

    def finished() -> int:
        return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))

    if finished() >= target:
        return 0
    runs = (Path(settings.out) / "runs").absolute()
    runs.mkdir(parents=True, exist_ok=True)
    distributions = _distributions(dims)
    deadline = math.inf if settings.timeout_s is None else time.monotonic() + settings.timeout_s
    evaluated = 0
    stop = settings.stop_at_cost
    # a resumed study that already reached the stop cost starts no trial
    reached = stop is not None and any(
        t.value is not None and t.value <= stop for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    )
    with dask_client(scheduler, workers) as client:
        slots = max(1, sum(client.nthreads().values()))
        pending: dict[Any, Any] = {}  # future -> trial
        with tqdm(total=target, initial=finished(), desc=f"search {settings.name()}", unit="trial") as bar:
            while True:
                while (
                    len(pending) < slots
                    and finished() + len(pending) < target
                    and time.monotonic() < deadline
                    and not reached
                    and not _exhausted(study)
                ):
                    trial = study.ask(distributions)
                    table = trial.user_attrs.get("table") or table_from_params(grid, trial.params, fixed)
                    trial.set_user_attr("table", table)
                    config = search_config(grid, settings.gait, table, settings.arm, settings.duration_s)
                    run_dir = run_dir_for(config, runs)
                    trial.set_user_attr("run_dir", str(run_dir))
                    pending[client.submit(evaluate, config, run_dir, grid.weights, pure=False)] = trial
                if not pending:
                    return evaluated
                done, _ = wait(list(pending), return_when="FIRST_COMPLETED")
                for future in done:
                    trial = pending.pop(future)
                    try:
                        outcome = future.result()
                    except Exception as err:  # the worker died (e.g. a crash inside the simulator)
                        outcome = {"cost": None, "unstable_reason": "failed", "unstable_detail": f"worker: {err}"}
                    for key, value in outcome.items():
                        if key != "cost":
                            trial.set_user_attr(key, value)
                    study.tell(trial, UNSTABLE_COST if outcome["cost"] is None else outcome["cost"])
                    evaluated += 1
                    reached = reached or (stop is not None and outcome["cost"] is not None and outcome["cost"] <= stop)
                    bar.update()


def _exhausted(study: Any) -> bool:
    """True once a grid sampler has handed out every point (the other samplers never are)."""
    import optuna

    return isinstance(study.sampler, optuna.samplers.GridSampler) and study.sampler.is_exhausted(study)


def trials_table(study: Any) -> pd.DataFrame:
    """Every finished trial, best first: rank (stable ones), cost, the reason of an unstable one, every
    strategy parameter (rear ones included), the cost terms, its seed label and run directory."""
    from optuna.trial import TrialState

    rows = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        attrs = trial.user_attrs
        stable = attrs.get("unstable_reason") is None
        table = attrs.get("table", {})
        rows.append(
            {
                "trial": trial.number,
                "cost": trial.value if stable else math.nan,
                "stable": stable,
                "unstable_reason": attrs.get("unstable_reason") or "",
                "seed": attrs.get("seed", ""),
                **{f"{joint}.{field}": value for joint, values in table.items() for field, value in values.items()},
                **{term: attrs.get(term, math.nan) for term in _TERMS},
                "run_dir": attrs.get("run_dir", ""),
            }
        )
    frame = pd.DataFrame(rows)
    if frame.empty:
        return frame
    frame = frame.sort_values(["stable", "cost", "trial"], ascending=[False, True, True], kind="stable")
    frame.insert(0, "rank", np.where(frame.stable, np.arange(1, len(frame) + 1), 0))
    return frame.reset_index(drop=True)


def convergence_figure(trials: pd.DataFrame, title: str) -> Figure:
    """Each stable trial's cost in trial order, the best so far, unstable trials marked, the original's cost."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    ordered = trials.sort_values("trial")
    stable = ordered[ordered.stable]
    ax.plot(stable.trial, stable.cost, ".", color="0.5", label="trial")
    if len(stable):
        best = np.fmin.accumulate(ordered.cost.fillna(np.inf).to_numpy())
        shown = np.isfinite(best)
        ax.step(ordered.trial[shown], best[shown], where="post", color="C0", label="best so far")
        top = float(stable.cost.quantile(0.9))
        unstable = ordered[~ordered.stable]
        ax.plot(unstable.trial, np.full(len(unstable), top), "x", color="C3", label=f"unstable ({len(unstable)})")
        original = ordered[(ordered.seed == "original") & ordered.stable]
        if len(original):
            ax.axhline(original.cost.iloc[0], color="C2", ls="--", label="the original's parameters")
    ax.set_xlabel("trial")
    ax.set_ylabel("cost (the paper's W1..W11)")
    ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")
    return fig


def importance_figure(study: Any, title: str) -> Figure:
    """PED-ANOVA importance (Optuna's default evaluator; fANOVA would need scikit-learn) of each searched
    parameter for the cost, over the stable trials."""
    import optuna
    from optuna.trial import TrialState

    stable = [
        t
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        if t.user_attrs.get("unstable_reason") is None
    ]
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    importances: dict[str, float] = {}
    if len(stable) >= 3:
        copy = optuna.create_study()
        copy.add_trials(stable)
        try:
            importances = optuna.importance.get_param_importances(
                copy, evaluator=optuna.importance.PedAnovaImportanceEvaluator()
            )
        except (RuntimeError, ValueError):  # too few distinct values to fit a forest
            importances = {}
    if importances:
        names = list(importances)[::-1]
        ax.barh(names, [importances[n] for n in names], color="C0")
        ax.set_xlabel("PED-ANOVA importance (how much the best trials' values differ from all)")
    else:
        ax.text(0.5, 0.5, f"{len(stable)} stable trials: too few for importances", ha="center", va="center")
        ax.set_axis_off()
    ax.set_title(title)
    return fig


def _write_outputs(study: Any, settings: SearchSettings, grid: SearchGrid, evaluated: int) -> SearchResult:
    out = Path(settings.out)
    table = trials_table(study)
    write_atomic(out / "candidates.csv", lambda p: table.to_csv(p, index=False))
    title = f"{settings.family} {settings.gait} ({settings.method}, arm {settings.arm})"
    for name, figure in (
        ("convergence.png", convergence_figure(table, title)),
        ("importance.png", importance_figure(study, title)),
    ):
        write_atomic(out / name, partial(figure.savefig, dpi=120, format="png"))
    stable = table[table.stable] if len(table) else table
    original = table[(table.seed == "original") & table.stable] if len(table) else table
    original_cost = float(original.cost.iloc[0]) if len(original) else None
    for rank, (_, row) in enumerate(stable.head(settings.top).iterrows()):
        trial = study.trials[int(row.trial)]
        note = (
            f"{settings.method} search, rank {rank + 1} of {len(stable)} stable trials of {len(table)}, "
            f"trial {int(row.trial)}, cost {row.cost:.4f}"
            + ("" if original_cost is None else f" (the original's parameters: {original_cost:.4f})")
            + f"\nstudy {settings.name()!r} in {settings.storage_url()}\nproduced by: {settings.command}"
        )
        text = candidate_toml(grid.strategy, settings.gait, trial.user_attrs["table"], note)
        write_atomic(out / f"candidate-{rank + 1:02d}.toml", partial(Path.write_text, data=text, encoding="utf-8"))
    write_atomic(
        out / "search.json",
        lambda p: p.write_text(
            json.dumps(
                {
                    "study": settings.name(),
                    "storage": settings.storage_url(),
                    "command": settings.command,
                    "trials": len(table),
                    "stable": len(stable),
                    "best_cost": None if stable.empty else float(stable.cost.iloc[0]),
                    "original_cost": original_cost,
                },
                indent=2,
            )
            + "\n",
            encoding="utf-8",
        ),
    )
    return SearchResult(
        study_name=settings.name(),
        storage=settings.storage_url(),
        finished=len(table),
        evaluated=evaluated,
        unstable=int((~table.stable).sum()) if len(table) else 0,
        best_cost=None if stable.empty else float(stable.cost.iloc[0]),
        original_cost=original_cost,
        out=out,
    )
