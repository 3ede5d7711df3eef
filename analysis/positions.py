"""Panel-position effects (position_bias.csv), reported apart from the strategy scores.

The variants rotate each triad through the positions, so a position bias mostly
adds noise to the strategy scores rather than shifting them; measuring it shows
whether participants favoured a side of the screen at all.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import bootstrap, model
from analysis.rankings import Rankings
from analysis.scores import ALL_GAITS


def position_table(r: Rankings, weights: np.ndarray) -> pd.DataFrame:
    """Panel-position effects, reported apart from the strategy scores (position_bias.csv).

    Shares of most-natural, least-natural and would-interact answers per panel
    (1/3 each without bias), and Plackett-Luce utilities of the positions
    themselves with the middle panel at 0, from the same ranked trials.
    """
    n_people = len(r.participants)
    full = np.ones((1, n_people))
    questions = {"most_share": r.most, "least_share": r.least, "interact_share": r.interact}
    frames = []
    for gait_index, gait in [*enumerate(r.gaits), (-1, ALL_GAITS)]:
        rows = np.ones(r.n_trials, bool) if gait_index < 0 else r.gait == gait_index
        person = r.participant[rows]
        trials = np.repeat(np.bincount(person, minlength=n_people)[:, None], 3, axis=1).astype(np.float64)
        pairs = [
            (np.bincount(person * 3 + answer[rows], minlength=n_people * 3).reshape(n_people, 3).astype(np.float64),
             trials)
            for answer in questions.values()
        ]
        for metric, value, draws in zip(questions, bootstrap.ratios(pairs, full), bootstrap.ratios(pairs, weights)):
            low, high = bootstrap.percentile_ci(draws)
            frames.append(_position_rows(gait, metric, value[0], low, high, int(rows.sum())))
        ranked = rows & ~r.conflict
        order = np.stack([r.most, 3 - r.most - r.least, r.least], axis=1)[ranked]
        counts = model.tally(r.participant[ranked], order, n_people, 3)
        theta = model.fit_resamples(3, counts.events, counts.counts.sum(axis=0, keepdims=True), fixed=1)[0]
        low, high = bootstrap.percentile_ci(
            model.fit_resamples(3, counts.events, weights @ counts.counts, fixed=1, start=theta)
        )
        frames.append(_position_rows(gait, "pl_utility", theta, low, high, int(ranked.sum())))
    return pd.concat(frames, ignore_index=True)


def _position_rows(gait: str, metric: str, value: np.ndarray, low: np.ndarray, high: np.ndarray, n: int) -> pd.DataFrame:
    return pd.DataFrame({"gait": gait, "panel": ["L", "M", "R"], "metric": metric,
                         "value": value, "ci_low": low, "ci_high": high, "n": n})
