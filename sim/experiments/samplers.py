"""The search methods: one name each for `spinestudy search --method`, and the Optuna sampler it stands for.

Kept free of Optuna at import time, so that `spinestudy search --help` lists the methods without
loading it. Docs: docs/search.md ("Methods").
"""

from __future__ import annotations

import warnings
from typing import Any

from spinestudy.errors import SpineStudyError

# name -> what `--help` says of it
SEARCH_METHODS: dict[str, str] = {
    "optuna": "Optuna's TPE, each parameter modelled on its own",
    "tpe-multivariate": "TPE modelling the parameters jointly",
    "cmaes": "CMA-ES (the cmaes package through Optuna)",
    "grid": "the paper's grid in a random order",
}
DEFAULT_SEARCH_METHOD = "optuna"
STARTUP_TRIALS = 10  # TPE samples at random until this many trials have finished


def check_method(method: str) -> None:
    if method not in SEARCH_METHODS:
        raise SpineStudyError(f"unknown search method {method!r}; valid methods: {', '.join(SEARCH_METHODS)}")


def make_sampler(method: str, seed: int, grid_space: dict[str, list[float]]) -> Any:
    """The Optuna sampler of `method`, seeded; `grid_space` (parameter -> values) is the grid method's."""
    import optuna

    check_method(method)
    if method == "grid":
        return optuna.samplers.GridSampler(grid_space, seed=seed)
    if method == "cmaes":
        # the trials the seeds enqueue are not CMA-ES's own: it learns from its generations only
        return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
    with warnings.catch_warnings():  # multivariate TPE is marked experimental in Optuna 4
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(
            seed=seed, n_startup_trials=STARTUP_TRIALS, multivariate=method == "tpe-multivariate"
        )
