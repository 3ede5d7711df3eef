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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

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
_SIMULATED = 25_000  # simulated participants held at once (their rankings and scores)


@dataclass(frozen=True)
class Effect:
    """The cell whose naturalness is the effect, and its size."""

    gait: str  # a gait or "all"
    strategy: str
    delta: float


@dataclass(frozen=True)
class PowerCurve:
    effect: Effect
    participants: list[int]  # analysed participants per simulated study, ascending
    power: list[float]  # share of studies whose 95 % interval excludes 0
    studies: int  # simulated studies per grid point
    needed: int | None  # smallest analysed N reaching TARGET_POWER (the refined curve's), None if beyond the grid
    recruit: int | None  # needed / (1 − excluded share), rounded up
    point_studies: list[int] = field(default_factory=list)  # studies behind each point (refined ones have more)

    def rows(self) -> pd.DataFrame:
        return pd.DataFrame(
            {
                "gait": self.effect.gait,
                "strategy": self.effect.strategy,
                "delta": self.effect.delta,
                "participants": self.participants,
                "power": self.power,
                "studies": self.point_studies or self.studies,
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
    cell: tuple[int, int] | None = None,
) -> np.ndarray:
    """(gaits + all, baseline + strategies) share of simulated studies whose naturalness CI excludes 0.

    `n_studies` studies of `n_participants` attentive participants each,
    simulated in batches of at most `_SIMULATED` participants (10 studies of
    10,000 would hold 1.8 million trials at once) and bootstrapped in blocks of
    studies. With `cell`
    (row, column) only that cell is bootstrapped; the others are NaN.
    """
    gaits = tuple(study.gaits)
    shape = (len(gaits) + 1, len(study.strategies) + 1)
    index = slice(None) if cell is None else [int(np.ravel_multi_index(cell, shape))]
    detected = np.zeros(shape[0] * shape[1] if cell is None else 1)
    simulated_together = max(1, _SIMULATED // n_participants)  # studies simulated at once: bounded memory
    per_block = max(1, _CHUNK // (n_resamples * n_participants))
    for first in range(0, n_studies, simulated_together):
        studies = min(simulated_together, n_studies - first)
        everyone = simulate_rankings(manifest, prefs, studies * n_participants, rng, study.strategies, gaits)
        natural, shown = participant_means(everyone, baseline_relative(everyone))
        natural = natural[:, index].reshape(studies, n_participants, -1)
        shown = shown[:, index].reshape(studies, n_participants, -1)
        for start in range(0, studies, per_block):
            block = slice(start, min(start + per_block, studies))
            size = block.stop - block.start
            weights = bootstrap.resample_weights(n_participants, size * n_resamples, rng)
            ci = bootstrap.ratio_intervals(
                [(natural[block], shown[block])], weights.reshape(size, n_resamples, -1), bounds=[(-1.0, 1.0)]
            )[0]
            detected += ((ci.low > 0) | (ci.high < 0)).sum(axis=0)
    if cell is None:
        return (detected / n_studies).reshape(shape)
    out = np.full(shape, np.nan)
    out[cell] = detected[0] / n_studies
    return out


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
    """Power against analysed participants: a grid growing by half until it passes 90 % or the maximum, then
    refined around the 80 % crossing (`refine_crossing`)."""
    simulated = with_effect(manifest, study, prefs, effect)
    row = (*study.gaits, ALL_GAITS).index(effect.gait)
    column = (study.baseline, *study.strategies).index(effect.strategy)
    grid = _grid(manifest.variants, max_participants)
    points: dict[int, tuple[int, int]] = {}  # participants -> (studies, detections)

    def simulate(n: int, studies: int) -> None:
        power = detection_power(manifest, study, simulated, n, studies, n_resamples, rng, cell=(row, column))
        found = power[row, column] * studies
        done, hits = points.get(n, (0, 0))
        points[n] = (done + studies, hits + round(float(found)))

    label = f"power for {effect.gait}/{effect.strategy} Δ={effect.delta:g}"
    with tqdm(grid, desc=label, unit="size", leave=False) as bar:
        for n in bar:
            simulate(n, n_studies)
            bar.set_postfix(n=n, power=f"{points[n][1] / points[n][0]:.2f}")
            if points[n][1] >= 0.9 * points[n][0]:
                break
    sizes = sorted(points)
    needed = _crossing(sizes, [points[n][1] / points[n][0] for n in sizes])
    if needed is not None and needed > sizes[0]:
        needed = refine_crossing(points, simulate, needed, n_studies, manifest.variants, max_participants)
    sizes = sorted(points)
    recruit = None if needed is None else math.ceil(needed / (1 - excluded_share))
    power = [points[n][1] / points[n][0] for n in sizes]
    return PowerCurve(effect, sizes, power, n_studies, needed, recruit, [points[n][0] for n in sizes])


REFINE_SE = 0.01  # the refined answer's relative standard error to reach
_REFINE_ROUNDS = 12  # at most this many rounds of extra studies around the crossing
_NEAR = (0.6, 1.6)  # the points the curve is fitted to: sizes within these factors of the crossing


def refine_crossing(
    points: dict[int, tuple[int, int]],
    simulate: Callable[[int, int], None],
    guess: int,
    n_studies: int,
    variants: int,
    maximum: int,
) -> int:
    """The participants at which power reaches TARGET_POWER, from a curve fitted around the crossing.

    Near its crossing the power of a two-sided test of an effect δ with n participants is
    Φ(δ √n / σ − z) (the other tail is negligible at 80 %), so probit(power) is linear in √n.
    That curve is fitted by maximum likelihood (binomial, probit link) to the simulated sizes near
    the crossing, more studies are simulated at 0.9, 1 and 1.1 times its answer, and the fit is
    repeated until the answer's standard error (delta method) is below REFINE_SE of it. A linear
    interpolation between two grid points misses where the curve bends, by about 6 % at the grid's
    ×1.5 steps; the fitted curve uses every nearby point.
    """
    needed = guess
    for _ in range(_REFINE_ROUNDS):
        for factor in (0.9, 1.0, 1.1):
            size = min(maximum, max(variants, variants * round(needed * factor / variants)))
            simulate(size, n_studies)
        fit = _probit_crossing({n: c for n, c in points.items() if _NEAR[0] * needed <= n <= _NEAR[1] * needed})
        if fit is None:
            return needed
        estimate, se = fit
        needed = min(maximum, max(1, math.ceil(estimate - 1e-9)))
        if se <= REFINE_SE * estimate:
            break
    return needed


def _probit_crossing(points: dict[int, tuple[int, int]]) -> tuple[float, float] | None:
    """(n, its standard error) where the probit-√n curve fitted to `points` (n -> studies, detections)
    reaches TARGET_POWER; None when the points do not make a rising curve."""
    from scipy import stats  # 0.4 s to import: loaded where it is used, so importing the analysis is quick

    if len(points) < 2:
        return None
    n = np.array(sorted(points), dtype=float)
    trials = np.array([points[k][0] for k in sorted(points)], dtype=float)
    hits = np.array([points[k][1] for k in sorted(points)], dtype=float)
    x = np.column_stack([np.ones_like(n), np.sqrt(n)])
    beta = np.array([stats.norm.ppf(np.clip(hits.sum() / trials.sum(), 0.05, 0.95)), 0.0])
    for _ in range(50):  # iteratively reweighted least squares for the probit GLM
        eta = x @ beta
        p = np.clip(stats.norm.cdf(eta), 1e-9, 1 - 1e-9)
        density = stats.norm.pdf(eta)
        weight = trials * density**2 / (p * (1 - p))
        z = eta + (hits / trials - p) / np.maximum(density, 1e-12)
        information = x.T @ (weight[:, None] * x)
        updated = np.linalg.solve(information + 1e-12 * np.eye(2), x.T @ (weight * z))
        if np.abs(updated - beta).max() < 1e-10:
            beta = updated
            break
        beta = updated
    a, b = beta
    if not np.isfinite(beta).all() or b <= 0:
        return None
    root = (stats.norm.ppf(TARGET_POWER) - a) / b
    if root <= 0:
        return None
    gradient = np.array([-2 * root / b, -2 * root * root / b])  # d(root²)/d(a, b)
    covariance = np.linalg.inv(information)
    return float(root * root), float(np.sqrt(max(gradient @ covariance @ gradient, 0.0)))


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


@dataclass(frozen=True)
class AchievedPower:
    """The power of a study of the analysed size for each effect it observed (hypotheses.json's `power`)."""

    participants: int
    studies: int  # simulated
    resamples: int  # per simulated study
    method: str
    per_gait: dict[str, dict[str, float]]  # gait (and `all`) -> strategy -> power


@dataclass(frozen=True)
class PowerNotComputed:
    note: str  # why not


def achieved_power(
    manifest: Manifest,
    study: Study,
    prefs: Preferences,
    n_participants: int,
    rng: np.random.Generator,
    budget: int = 100_000,
    n_resamples: int = 200,
) -> AchievedPower:
    """Power of a study of this size for the effects it observed (`prefs` fitted to it), per cell.

    The number of simulated studies keeps the simulated participants within
    `budget`: 200 studies up to 500 participants, fewer beyond, and at least 10
    (at 10,000 participants every effect the size of an interval's width has power near 1).
    """
    n_studies = int(min(200, max(10, budget // max(n_participants, 1))))
    power = detection_power(manifest, study, prefs, n_participants, n_studies, n_resamples, rng)
    names = (study.baseline, *study.strategies)
    return AchievedPower(
        participants=n_participants,
        studies=n_studies,
        resamples=n_resamples,
        method="share of studies simulated from the fitted preferences whose naturalness 95% CI excludes 0",
        per_gait={
            g: {s: float(power[i, j]) for j, s in enumerate(names) if j}
            for i, g in enumerate((*study.gaits, ALL_GAITS))
        },
    )
