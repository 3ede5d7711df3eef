"""Answers as rankings: each trial's most/least answers rank its three panels.

Every score is a function of these integer arrays, so the scoring and the
bootstrap never touch strings or DataFrames row by row.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from spinestudy.constants import PANELS
from spinestudy.errors import SpineStudyError

TOP, MIDDLE, BOTTOM = 0, 1, 2


@dataclass(frozen=True, eq=False)
class Rankings:
    """One row per trial; strategy index 0 is the baseline. Compared (and hashed) by identity."""

    participants: tuple[str, ...]
    gaits: tuple[str, ...]
    strategies: tuple[str, ...]  # baseline first
    participant: np.ndarray  # (n,) index into participants
    gait: np.ndarray  # (n,) index into gaits
    panel_strategy: np.ndarray  # (n, 3) strategy index shown in L, M, R
    most: np.ndarray  # (n,) panel index
    least: np.ndarray
    interact: np.ndarray

    @property
    def n_trials(self) -> int:
        return int(self.participant.size)

    @property
    def conflict(self) -> np.ndarray:
        """most == least: the answers do not rank the panels."""
        conflict: np.ndarray = self.most == self.least
        return conflict

    def panel_rank(self) -> np.ndarray:
        """(n, 3) TOP / MIDDLE / BOTTOM per panel; meaningless on conflict rows."""
        rank = np.full((self.n_trials, 3), MIDDLE)
        rows = np.arange(self.n_trials)
        rank[rows, self.least] = BOTTOM
        rank[rows, self.most] = TOP
        return rank

    def ordered_panels(self, rows: np.ndarray) -> np.ndarray:
        """(k, 3) panel indices top, middle, bottom of the trials selected by the mask `rows`.

        Only a trial with most != least has a middle panel, so asking for the order of
        a conflict trial is a bug in the caller, not a property of the data.
        """
        if (rows & self.conflict).any():
            raise ValueError("conflict trials (most == least) have no ranking order")
        most, least = self.most[rows], self.least[rows]
        return np.stack([most, 3 - most - least, least], axis=1)

    def ordered_strategies(self, rows: np.ndarray) -> np.ndarray:
        """(k, 3) strategy indices top, middle, bottom of the ranked trials selected by `rows`."""
        return np.take_along_axis(self.panel_strategy[rows], self.ordered_panels(rows), axis=1)

    def of_participants(self, keep: np.ndarray) -> Rankings:
        """The trials of the participants selected by the mask `keep` (over `participants`), re-indexed."""
        rows = keep[self.participant]
        index = np.cumsum(keep) - 1
        return Rankings(
            participants=tuple(np.asarray(self.participants, dtype=object)[keep]),
            gaits=self.gaits,
            strategies=self.strategies,
            participant=index[self.participant[rows]],
            gait=self.gait[rows],
            panel_strategy=self.panel_strategy[rows],
            most=self.most[rows],
            least=self.least[rows],
            interact=self.interact[rows],
        )

    def baseline_panel(self) -> np.ndarray:
        panel: np.ndarray = np.argmax(self.panel_strategy == 0, axis=1)
        return panel


def encode(frame: pd.DataFrame, baseline: str, strategies: Sequence[str], gaits: Sequence[str]) -> Rankings:
    """Turn checked responses (analysis.responses.check_responses) into Rankings."""
    names = (baseline, *strategies)
    index = {name: i for i, name in enumerate(names)}
    order_code, orders = pd.factorize(frame["panels"])  # a study shows few distinct panel orders
    shown = [order.split("|") for order in orders]
    if any(len(order) != 3 for order in shown):
        raise SpineStudyError("every trial must show exactly 3 panels")
    unknown = sorted({name for order in shown for name in order} - set(index))
    if unknown:
        raise SpineStudyError(f"responses show strategy(ies) {', '.join(unknown)} that the study does not list")
    panel_strategy = np.array([[index[name] for name in order] for order in shown], dtype=int)[order_code]
    baseline_count = (panel_strategy == 0).sum(axis=1)
    if (baseline_count != 1).any():
        bad = frame["clip_id"].to_numpy()[baseline_count != 1][0]
        raise SpineStudyError(f"clip {bad} does not show the baseline {baseline!r} in exactly one panel")
    unknown_gaits = sorted(set(frame["gait"]) - set(gaits))
    if unknown_gaits:
        raise SpineStudyError(f"responses have gait(s) {', '.join(unknown_gaits)} that the study does not list")
    present_gaits = tuple(g for g in gaits if g in set(frame["gait"]))
    participant_codes, participants = pd.factorize(frame["participant_id"], sort=True)
    panel_index = {p: i for i, p in enumerate(PANELS)}
    return Rankings(
        participants=tuple(participants),
        gaits=present_gaits,
        strategies=names,
        participant=participant_codes.astype(int),
        gait=frame["gait"].map({g: i for i, g in enumerate(present_gaits)}).to_numpy(int),
        panel_strategy=panel_strategy,
        most=frame["most_natural_panel"].map(panel_index).to_numpy(int),
        least=frame["least_natural_panel"].map(panel_index).to_numpy(int),
        interact=frame["interact_panel"].map(panel_index).to_numpy(int),
    )
