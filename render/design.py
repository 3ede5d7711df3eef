"""Which clips the study shows: per gait, every pair of strategies beside the baseline, in balanced panel orders.

Pure: no files, no rendering. A participant must not be able to learn "the
baseline is always in the middle", so across a gait's triads the baseline and
every strategy take each screen position as evenly as possible. Order variants
rotate (and, past three, mirror) every triad's panels, so each variant stays
balanced and the variants together put every strategy of a triad in every
position.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from itertools import combinations, permutations

import numpy as np

from spinestudy.errors import SpineStudyError
from spinestudy.study import Study

POSITIONS = 3
ORDERS = tuple(permutations(range(POSITIONS)))
Triad = tuple[str, str, str]  # three strategies, one per panel
SEARCH_RESTARTS = 64


@dataclass(frozen=True)
class Clip:
    """One spliced video: a triad in one panel order."""

    gait: str
    pair: tuple[str, str]  # the non-baseline strategies, sorted
    variant: int
    panels: Triad  # left to right

    @property
    def triad(self) -> str:
        return f"{self.gait}:{self.pair[0]}+{self.pair[1]}"

    @property
    def clip_id(self) -> str:
        return f"{self.gait}-{self.pair[0]}-{self.pair[1]}-v{self.variant}"


def variant_order(order: Triad, variant: int) -> Triad:
    """Variant v rotates the panels by v; variants 3..5 mirror first, covering all six orders."""
    base = order[::-1] if (variant // POSITIONS) % 2 else order
    shift = variant % POSITIONS
    return base[shift], base[(shift + 1) % POSITIONS], base[(shift + 2) % POSITIONS]


def _arranged(triad: Triad, order: tuple[int, ...]) -> Triad:
    """The triad's names in the panel order `order`, one of ORDERS."""
    first, second, third = order
    return triad[first], triad[second], triad[third]


def _imbalance(orders: list[Triad]) -> float:
    """Squared distance of every name's position counts from an even spread."""
    counts: dict[str, np.ndarray] = {}
    for order in orders:
        for position, name in enumerate(order):
            counts.setdefault(name, np.zeros(POSITIONS))[position] += 1
    return float(sum(((c - c.mean()) ** 2).sum() for c in counts.values()))


def balanced_orders(triads: list[Triad], rng: np.random.Generator) -> list[Triad]:
    """Panel orders for the triads of one gait, by seeded restarts of a coordinate descent."""
    best: list[Triad] = []
    best_cost = np.inf
    for _ in range(SEARCH_RESTARTS):
        orders = [_arranged(triad, ORDERS[rng.integers(len(ORDERS))]) for triad in triads]
        cost = _imbalance(orders)
        improved = True
        while improved:
            improved = False
            for index in rng.permutation(len(triads)):
                for choice in ORDERS:
                    candidate = orders.copy()
                    candidate[index] = _arranged(triads[index], choice)
                    candidate_cost = _imbalance(candidate)
                    if candidate_cost < cost - 1e-12:
                        orders, cost, improved = candidate, candidate_cost, True
        if cost < best_cost:
            best, best_cost = orders, cost
    return best


def make_design(study: Study) -> tuple[Clip, ...]:
    """Every clip of the study, gait by gait, triad by triad, variant by variant; deterministic for the seed."""
    rng = np.random.default_rng(study.seed)
    clips: list[Clip] = []
    for gait in study.gaits:
        pairs = [(a, b) if a <= b else (b, a) for a, b in combinations(study.strategies, 2)]
        orders = balanced_orders([(a, b, study.baseline) for a, b in pairs], rng)
        for pair, order in zip(pairs, orders, strict=True):
            clips.extend(Clip(gait, pair, v, variant_order(order, v)) for v in range(study.variants))
    validate_design(clips, study)
    return tuple(clips)


def position_counts(clips: list[Clip] | tuple[Clip, ...]) -> dict[tuple[str, int], dict[str, list[int]]]:
    """(gait, variant) -> name -> how often it is in the left, middle and right panel."""
    counts: dict[tuple[str, int], dict[str, list[int]]] = {}
    for clip in clips:
        table = counts.setdefault((clip.gait, clip.variant), {})
        for position, name in enumerate(clip.panels):
            table.setdefault(name, [0] * POSITIONS)[position] += 1
    return counts


def validate_design(clips: list[Clip] | tuple[Clip, ...], study: Study) -> None:
    """Each pair exactly once per gait and variant, the baseline in every clip, positions within one of even."""
    expected = Counter(
        (gait, (a, b) if a <= b else (b, a), variant)
        for gait in study.gaits
        for a, b in combinations(study.strategies, 2)
        for variant in range(study.variants)
    )
    found = Counter((clip.gait, clip.pair, clip.variant) for clip in clips)
    if found != expected:
        missing = sorted(expected - found)
        extra = sorted(found - expected)
        raise SpineStudyError(
            f"design does not show each pair once per gait and variant: missing {missing}, extra {extra}"
        )
    for clip in clips:
        if sorted(clip.panels) != sorted((*clip.pair, study.baseline)):
            raise SpineStudyError(f"clip {clip.clip_id} shows {clip.panels}, not its pair beside {study.baseline}")
    for (gait, variant), table in position_counts(clips).items():
        for name, counts in table.items():
            if max(counts) - min(counts) > 1:
                raise SpineStudyError(
                    f"design is unbalanced: {name} in {gait} variant {variant} has positions {counts}"
                )


def describe_balance(clips: tuple[Clip, ...]) -> list[str]:
    """Lines reporting the left/middle/right counts per gait and variant."""
    lines = []
    for (gait, variant), table in position_counts(clips).items():
        cells = ", ".join(f"{name} {'/'.join(map(str, counts))}" for name, counts in sorted(table.items()))
        lines.append(f"{gait} v{variant} (left/middle/right): {cells}")
    return lines
