"""The ratings of each strategy's robot alone (a block asked per strategy, Godspeed's animacy and likeability):
each sub-scale's reliability, each strategy's mean, and how the means follow the naturalness scores.

- **Reliability**: Cronbach's alpha of a sub-scale's items over every (participant, strategy) rating with all
  of them answered, with Feldt's 95 % interval (Feldt, Woodruff & Salih 1987: F with n − 1 and
  (n − 1)(k − 1) degrees of freedom). A participant rates several robots, so the ratings are not independent
  and the interval is, if anything, too narrow.
- **Means**: a rating's sub-scale score is the mean of its answered items (1–5 on Godspeed's scales); each
  strategy's mean over the participants who rated it, with a cluster-bootstrap interval from the analysis'
  participant resamples.
- **Correlation**: across strategies, Pearson's r between the sub-scale means and each naturalness score
  (baseline-relative, the baseline at its definition's 0, and Plackett–Luce, the baseline 0), per gait and
  pooled over gaits; with a handful of strategies r has few degrees of freedom, so its p is shown too.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.bootstrap import CI_LEVEL
from spinestudy.questionnaires import Block, strategy_blocks

RELIABILITY_COLUMNS = ["block", "scale", "items", "ratings", "alpha", "ci_low", "ci_high"]
MEAN_COLUMNS = ["block", "scale", "strategy", "mean", "ci_low", "ci_high", "participants"]
CORRELATION_COLUMNS = ["block", "scale", "gait", "metric", "r", "p", "strategies"]
METRICS = ("naturalness", "pl_utility")


def cronbach_alpha(ratings: np.ndarray) -> float:
    """Alpha of a (ratings, items) matrix: k / (k − 1) · (1 − Σ item variances / variance of the sums)."""
    k = ratings.shape[1]
    total = ratings.sum(axis=1).var(ddof=1)
    if k < 2 or len(ratings) < 2 or total == 0:
        return float("nan")
    return float(k / (k - 1) * (1 - ratings.var(axis=0, ddof=1).sum() / total))


def feldt_interval(alpha: float, n: int, k: int, level: float = CI_LEVEL) -> tuple[float, float]:
    """Feldt's interval for alpha from n ratings of k items."""
    from scipy import stats  # 0.4 s to import: loaded where it is used, so importing the analysis is quick

    if not np.isfinite(alpha) or n < 2 or k < 2:
        return float("nan"), float("nan")
    df1, df2 = n - 1, (n - 1) * (k - 1)
    tail = (1 - level) / 2
    return (
        float(1 - (1 - alpha) * stats.f.ppf(1 - tail, df1, df2)),
        float(1 - (1 - alpha) * stats.f.ppf(tail, df1, df2)),
    )


def subscale_scores(answers: pd.DataFrame, name: str, block: Block, participants: set[str]) -> pd.DataFrame:
    """(participant, strategy) rows, one column per item of a sub-scale, `scale:<name>` the mean of its items."""
    rated = answers[(answers["block"] == name) & (answers["strategy"] != "")]
    rated = rated[rated["participant_id"].isin(participants)]
    wide = rated.pivot_table(index=["participant_id", "strategy"], columns="item", values="value_number")
    for scale in dict.fromkeys(item.scale for item in block.items if item.scale is not None):
        items = [item.id for item in block.items if item.scale == scale and item.id in wide.columns]
        wide[f"scale:{scale}"] = wide[items].mean(axis=1) if items else np.nan
    return wide.reset_index()


def godspeed_tables(
    answers: pd.DataFrame,
    blocks: dict[str, Block],
    participants: tuple[str, ...],
    weights: np.ndarray,
    scores: pd.DataFrame,
    strategies: tuple[str, ...],
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """(reliability, means, correlations) of the per-strategy block; empty tables when there is none.

    `participants` and `weights` (B, participants) are the analysis' bootstrap resamples; `strategies` the
    report's order (baseline first)."""
    reliability, means, correlations = [], [], []
    latest = answers[answers["strategy"] != ""]
    for name in strategy_blocks(blocks):
        block = blocks[name]
        wide = subscale_scores(latest, name, block, set(participants))
        for scale in dict.fromkeys(item.scale for item in block.items if item.scale is not None):
            items = [item.id for item in block.items if item.scale == scale and item.id in wide.columns]
            complete = wide[items].dropna().to_numpy() if items else np.empty((0, 0))
            alpha = cronbach_alpha(complete) if complete.size else float("nan")
            low, high = feldt_interval(alpha, len(complete), len(items))
            reliability.append([name, scale, len(items), len(complete), alpha, low, high])
            by_strategy = {}
            for strategy in strategies:
                mine = wide[wide["strategy"] == strategy].set_index("participant_id")[f"scale:{scale}"]
                value, ci_low, ci_high = _bootstrap_mean(mine.reindex(list(participants)).to_numpy(), weights)
                means.append([name, scale, strategy, value, ci_low, ci_high, int(mine.notna().sum())])
                by_strategy[strategy] = value
            correlations += _correlations(name, scale, by_strategy, scores, strategies)
    return (
        pd.DataFrame(reliability, columns=RELIABILITY_COLUMNS),
        pd.DataFrame(means, columns=MEAN_COLUMNS),
        pd.DataFrame(correlations, columns=CORRELATION_COLUMNS),
    )


def _bootstrap_mean(values: np.ndarray, weights: np.ndarray) -> tuple[float, float, float]:
    """The mean of the participants' values (NaN: not rated) and its percentile cluster-bootstrap interval."""
    rated = np.isfinite(values)
    if not rated.any():
        return float("nan"), float("nan"), float("nan")
    filled = np.where(rated, values, 0.0)
    counts = weights @ rated.astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        resampled = (weights @ filled) / counts
    resampled = resampled[np.isfinite(resampled)]
    tail = (1 - CI_LEVEL) / 2 * 100
    low, high = np.percentile(resampled, [tail, 100 - tail]) if resampled.size else (np.nan, np.nan)
    return float(values[rated].mean()), float(low), float(high)


def _correlations(
    name: str, scale: str, means: dict[str, float], scores: pd.DataFrame, strategies: tuple[str, ...]
) -> list[list[object]]:
    from scipy import stats  # 0.4 s to import: loaded where it is used, so importing the analysis is quick

    rows: list[list[object]] = []
    for metric in METRICS:
        table = scores[scores["metric"] == metric]
        for gait in dict.fromkeys(table["gait"]):
            values = table[table["gait"] == gait].set_index("strategy")["value"]
            pairs = [(means[s], 0.0 if s == strategies[0] else float(values.get(s, np.nan))) for s in strategies]
            usable = np.array([pair for pair in pairs if np.isfinite(pair).all()])
            r, p = float("nan"), float("nan")
            if len(usable) >= 3 and usable[:, 0].std() > 0 and usable[:, 1].std() > 0:
                result = stats.pearsonr(usable[:, 0], usable[:, 1])
                r, p = float(result.statistic), float(result.pvalue)
            rows.append([name, scale, gait, metric, r, p, len(usable)])
    return rows
