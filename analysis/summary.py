"""What one analysis found, as typed data: hypotheses.json's contents, read by the report by attribute.

The field names are hypotheses.json's keys (docs/analysis.md), so the file is this
object written out, with the report's Method paragraphs added.
"""

from __future__ import annotations

from dataclasses import dataclass

from analysis.hypotheses import ExtremeResult, H1Result, H2Result, H2Untested, LeastNatural, MostNatural
from analysis.power import AchievedPower, PowerNotComputed


@dataclass(frozen=True)
class ParticipantCounts:
    total: int
    included: int
    excluded: int
    incomplete: int  # left before the end (kept unless a rule excludes them)


@dataclass(frozen=True)
class RuleApplied:
    """One exclusion rule: whether the study applies it, what it means, how many participants it removed."""

    rule: str
    applied: bool
    description: str
    removed: int


@dataclass(frozen=True)
class BootstrapUsed:
    resamples: int
    unit: str  # what is resampled: the participant
    ci: float  # the intervals' level


@dataclass(frozen=True)
class Summary:
    study: str
    baseline: str
    participants: ParticipantCounts
    trials_analysed: int
    exclusion_rules: tuple[RuleApplied, ...]
    bootstrap: BootstrapUsed
    reliability: dict[str, float]  # ranking -> split-half Spearman, and its `_spearman_brown` step-up
    H1: H1Result
    H2: H2Result | H2Untested
    H3: ExtremeResult[MostNatural]
    H4: ExtremeResult[LeastNatural]
    power: AchievedPower | PowerNotComputed
