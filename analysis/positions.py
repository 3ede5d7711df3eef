"""Panel-position effects (position_bias.csv), reported apart from the strategy scores.

The variants rotate each triad through the positions, so a position bias mostly
adds noise to the strategy scores rather than shifting them; measuring it shows
whether participants favoured a side of the screen at all.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import bootstrap
from analysis.rankings import Rankings
from analysis.scores import ALL_GAITS, plackett_luce_intervals


def position_table(r: Rankings, weights: np.ndarray) -> pd.DataFrame:
    """Panel-position effects, reported apart from the strategy scores (position_bias.csv).

    Shares of most-natural, least-natural and would-interact answers per panel
    (1/3 each without bias), and Plackett-Luce utilities of the positions
    themselves with the middle panel at 0, from the same ranked trials.
    """
    n_people = len(r.participants)
    questions = {"most_share": r.most, "least_share": r.least, "interact_share": r.interact}
    frames = []
    for gait_index, gait in [*enumerate(r.gaits), (-1, ALL_GAITS)]:
        rows = np.ones(r.n_trials, bool) if gait_index < 0 else r.gait == gait_index
        person = r.participant[rows]
        trials = np.repeat(np.bincount(person, minlength=n_people)[:, None], 3, axis=1).astype(np.float64)
        pairs = [
            (
                np.bincount(person * 3 + answer[rows], minlength=n_people * 3).reshape(n_people, 3).astype(np.float64),
                trials,
            )
            for answer in questions.values()
        ]
        intervals = bootstrap.ratio_intervals(pairs, weights, bounds=[(0.0, 1.0)] * len(pairs))
        for metric, ci in zip(questions, intervals, strict=True):
            frames.append(_position_rows(gait, metric, ci, int(rows.sum())))
        ranked = rows & ~r.conflict
        ci = plackett_luce_intervals(3, r.participant[ranked], r.ordered_panels(ranked), n_people, weights, fixed=1)
        frames.append(_position_rows(gait, "pl_utility", ci, int(ranked.sum())))
    return pd.concat(frames, ignore_index=True)


def _position_rows(gait: str, metric: str, ci: bootstrap.Intervals, n: int) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "gait": gait,
            "panel": ["L", "M", "R"],
            "metric": metric,
            "value": ci.value,
            "ci_low": ci.low,
            "ci_high": ci.high,
            "n": n,
        }
    )
