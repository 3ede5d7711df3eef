"""Simulation-based power: how many participants a naturalness difference needs.

Power is estimated the way a study would find the effect: simulated studies
of the project's own participants (`participants.simulate_rankings`, the
choice model of docs/analysis.md), each scored by the analysis' own
naturalness and its studentised cluster-bootstrap 95 % interval
(`bootstrap.ratio_intervals`); a study detects the effect when its interval
excludes 0. The share of studies that detect it is the power.

The effect, Δscore, is the expected naturalness of one strategy against the
baseline in one gait (or over all gaits). The simulation gets it by moving
that strategy's utility until the model's exact expected score
(`participants.expected_scores`) equals Δ; everything else (the other
utilities, noise, position bias) comes from a preferences file or is fitted
to a pilot study.

Simulated participants are all attentive: a study needs N *analysed*
participants, and recruits N / (1 − the share its exclusion rules remove).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from tqdm import tqdm

from analysis import bootstrap
from analysis.participants import expected_scores, simulate_rankings
from analysis.scores import ALL_GAITS, baseline_relative, participant_means
from contracts.manifest import Manifest
from contracts.preferences import Preferences
from spinestudy.errors import SpineStudyError
from spinestudy.study import Study

TARGET_POWER = 0.8
UNBEATEN_MARGIN = 5.0  # utility above the best of a gait for a strategy that was never beaten (wins ~99 % of triads)
_CHUNK = 8_000_000  # weight-matrix elements per block of simulated studies (64 MB)


@dataclass(frozen=True)
class Effect:
    """The cell whose naturalness is the effect, and its size."""

    gait: str  # a gait or "all"
    strategy: str
    delta: float


@dataclass(frozen=True)
class PowerCurve:
    effect: Effect
    participants: list[int]  # analysed participants per simulated study
    power: list[float]  # share of studies whose 95 % interval excludes 0
    studies: int
    needed: int | None  # smallest analysed N reaching TARGET_POWER (interpolated), None if beyond the grid
    recruit: int | None  # needed / (1 − excluded share), rounded up

    def rows(self) -> pd.DataFrame:
        return pd.DataFrame(
            {
                "gait": self.effect.gait,
                "strategy": self.effect.strategy,
                "delta": self.effect.delta,
                "participants": self.participants,
                "power": self.power,
                "studies": self.studies,
            }
        )


def detection_power(
    manifest: Manifest,
    study: Study,
    prefs: Preferences,
    n_participants: int,
    n_studies: int,
    n_resamples: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """(gaits + all, baseline + strategies) share of simulated studies whose naturalness CI excludes 0.

    `n_studies` studies of `n_participants` attentive participants each, all
    simulated in one batch and bootstrapped in blocks of studies.
    """
    gaits = tuple(study.gaits)
    everyone = simulate_rankings(manifest, prefs, n_studies * n_participants, rng, study.strategies, gaits)
    natural, shown = participant_means(everyone, baseline_relative(everyone))
    cells = natural.shape[1]
    natural = natural.reshape(n_studies, n_participants, cells)
    shown = shown.reshape(n_studies, n_participants, cells)
    detected = np.zeros(cells)
    per_block = max(1, _CHUNK // (n_resamples * n_participants))
    for start in range(0, n_studies, per_block):
        block = slice(start, min(start + per_block, n_studies))
        size = block.stop - block.start
        weights = bootstrap.resample_weights(n_participants, size * n_resamples, rng)
        ci = bootstrap.ratio_intervals(
            [(natural[block], shown[block])], weights.reshape(size, n_resamples, -1), bounds=[(-1.0, 1.0)]
        )[0]
        detected += ((ci.low > 0) | (ci.high < 0)).sum(axis=0)
    return (detected / n_studies).reshape(len(gaits) + 1, len(study.strategies) + 1)


def with_effect(manifest: Manifest, study: Study, prefs: Preferences, effect: Effect) -> Preferences:
    """`prefs` with the effect's strategy moved until its expected naturalness in the cell is Δ.

    For "all" the strategy's utility moves by the same amount in every gait.
    Expected naturalness rises monotonically with the utility, so bisection finds it.
    """
    if not -1 < effect.delta < 1:
        raise SpineStudyError(f"--delta must lie strictly between -1 and 1 (a naturalness score), not {effect.delta}")
    gaits = tuple(study.gaits)
    if effect.gait != ALL_GAITS and effect.gait not in gaits:
        raise SpineStudyError(f"unknown gait {effect.gait!r}; the study's are {', '.join(gaits)} (or {ALL_GAITS})")
    if effect.strategy not in study.strategies:
        raise SpineStudyError(f"unknown strategy {effect.strategy!r}; the study's are {', '.join(study.strategies)}")
    row = (*gaits, ALL_GAITS).index(effect.gait)
    column = (study.baseline, *study.strategies).index(effect.strategy)
    moved = [g for g in gaits if effect.gait in (g, ALL_GAITS)]

    def shifted(offset: float) -> Preferences:
        table = {g: dict(values) for g, values in prefs.utilities.items()}
        for g in moved:
            table[g] = {**table.get(g, {}), effect.strategy: prefs.utility(g, effect.strategy) + offset}
        return prefs.model_copy(update={"utilities": table})

    def score(offset: float) -> float:
        return float(
            expected_scores(manifest, shifted(offset), study.strategies, gaits)["naturalness"][:, row, column].mean()
        )

    low, high = -40.0 * prefs.noise, 40.0 * prefs.noise
    for _ in range(60):
        middle = (low + high) / 2
        low, high = (middle, high) if score(middle) < effect.delta else (low, middle)
    return shifted((low + high) / 2)


def power_curve(
    manifest: Manifest,
    study: Study,
    prefs: Preferences,
    effect: Effect,
    n_studies: int,
    n_resamples: int,
    max_participants: int,
    excluded_share: float,
    rng: np.random.Generator,
) -> PowerCurve:
    """Power against analysed participants, on a grid growing by half until it passes 90 % or the maximum."""
    simulated = with_effect(manifest, study, prefs, effect)
    row = (*study.gaits, ALL_GAITS).index(effect.gait)
    column = (study.baseline, *study.strategies).index(effect.strategy)
    grid = _grid(manifest.variants, max_participants)
    sizes, power = [], []
    with tqdm(
        grid, desc=f"power for {effect.gait}/{effect.strategy} Δ={effect.delta:g}", unit="size", leave=False
    ) as bar:
        for n in bar:
            sizes.append(n)
            power.append(
                float(detection_power(manifest, study, simulated, n, n_studies, n_resamples, rng)[row, column])
            )
            bar.set_postfix(n=n, power=f"{power[-1]:.2f}")
            if power[-1] >= 0.9:
                break
    needed = _crossing(sizes, power)
    recruit = None if needed is None else math.ceil(needed / (1 - excluded_share))
    return PowerCurve(effect, sizes, power, n_studies, needed, recruit)


def _grid(variants: int, maximum: int) -> list[int]:
    """Participant counts from 2 per variant, each about 1.5 x the last, in whole variant rounds."""
    sizes = [2 * variants]
    while sizes[-1] < maximum:
        sizes.append(min(maximum, max(sizes[-1] + variants, round(sizes[-1] * 1.5 / variants) * variants)))
    return sizes


def _crossing(sizes: Sequence[int], power: Sequence[float]) -> int | None:
    """The first size where power reaches the target, interpolated linearly from the size before."""
    for i, p in enumerate(power):
        if p >= TARGET_POWER:
            if i == 0:
                return sizes[0]
            n0, n1, p0 = sizes[i - 1], sizes[i], power[i - 1]
            return math.ceil(n0 + (TARGET_POWER - p0) / (p - p0) * (n1 - n0) - 1e-9)
    return None


def preferences_from_results(
    scores: pd.DataFrame, position_bias: pd.DataFrame, h1_share: float, excluded_share: float, study: Study
) -> Preferences:
    """Preferences that reproduce a study: its Plackett–Luce utilities per gait (noise 1), position effects,
    would-interact agreement and careless share; the simulated participants of a pilot.

    A strategy ranked first (last) in every trial of a gait has no finite utility; it is simulated
    `UNBEATEN_MARGIN` above the gait's best (below its worst), so it wins (loses) almost every trial
    as it did, and the study's power is still computed.
    """
    pl = scores[(scores["metric"] == "pl_utility") & (scores["gait"] != ALL_GAITS)]
    utilities = {
        str(g): dict(zip(part["strategy"], part["value"].astype(float), strict=True)) for g, part in pl.groupby("gait")
    }
    notes = dict(zip(zip(pl["gait"], pl["strategy"], strict=True), pl["note"], strict=True)) if "note" in pl else {}
    for gait in study.gaits:
        fitted = [u for u in utilities.get(gait, {}).values() if np.isfinite(u)]
        for strategy in (study.baseline, *study.strategies):
            note = str(notes.get((gait, strategy), ""))
            if fitted and note.endswith("ranked it first"):
                utilities[gait][strategy] = max(fitted) + UNBEATEN_MARGIN
            elif fitted and note.endswith("ranked it last"):
                utilities[gait][strategy] = min(fitted) - UNBEATEN_MARGIN
            if not np.isfinite(utilities.get(gait, {}).get(strategy, np.nan)):
                raise SpineStudyError(
                    f"the study cannot price {strategy} in {gait}: its Plackett–Luce utility is not estimable "
                    "(no ranked trials, or a strategy always won or lost), so a larger study is needed"
                )
    bias = position_bias.query("gait == @ALL_GAITS and metric == 'pl_utility'").set_index("panel")["value"]
    position = tuple(float(bias.get(p, 0.0)) if np.isfinite(bias.get(p, np.nan)) else 0.0 for p in ("L", "M", "R"))
    return Preferences(
        utilities=utilities,
        noise=1.0,
        position_bias=position,
        careless_share=excluded_share,
        interact_agreement=min(max(h1_share, 0.0), 1.0),
    )


def achieved_power(
    manifest: Manifest,
    study: Study,
    prefs: Preferences,
    n_participants: int,
    rng: np.random.Generator,
    budget: int = 100_000,
    n_resamples: int = 200,
) -> dict[str, object]:
    """Power of a study of this size for the effects it observed (`prefs` fitted to it), per cell.

    The number of simulated studies keeps the simulated participants within
    `budget`: 200 studies up to 500 participants, fewer beyond, and at least 10
    (at 10,000 participants every effect the size of an interval's width has power near 1).
    """
    n_studies = int(min(200, max(10, budget // max(n_participants, 1))))
    power = detection_power(manifest, study, prefs, n_participants, n_studies, n_resamples, rng)
    names = (study.baseline, *study.strategies)
    return {
        "participants": n_participants,
        "studies": n_studies,
        "resamples": n_resamples,
        "method": "share of studies simulated from the fitted preferences whose naturalness 95% CI excludes 0",
        "per_gait": {
            g: {s: float(power[i, j]) for j, s in enumerate(names) if j}
            for i, g in enumerate((*study.gaits, ALL_GAITS))
        },
    }
