"""Exclusion rules over plain rows, free of Flask and SQLAlchemy: the survey applies them, analysis re-applies them.

Excluded participants stay in the data with their reasons; the rules only
decide who is *used in analysis*. Rules and thresholds come from the study's
`[exclusion]` table (spinestudy.study.ExclusionRules). The speeder rule measures
and thresholds the same trials: each counted trial's time from its page load to
its answer, summed, against the summed durations of those trials' clips. The
attention checks and the practice are in neither (the export holds neither, so
the analysis could not recompute a rule that counted them). With the speeder
rule on, a participant with an answer whose time cannot be measured (a blank
start or answer time) is flagged `missing-timing`, as the analysis does; one
with no answers is judged by nothing but the attention and duplicate rules.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from spinestudy.study import ExclusionRules

# Share-based rules need a few trials: one answer is always "100 % the same panel".
MIN_TRIALS_FOR_SHARE_RULES = 3

SAME_MOST_LEAST = "same-most-least"
NOT_WATCHED = "not-watched"
SPEEDER = "speeder"
MISSING_TIMING = "missing-timing"  # the speeder rule is on but a participant's total time cannot be measured
POSITION_LINING = "position-lining"
DUPLICATE_PLATFORM_ID = "duplicate-platform-id"
FAILED_ATTENTION = "failed-attention"
RULES = (
    SAME_MOST_LEAST,
    NOT_WATCHED,
    SPEEDER,
    MISSING_TIMING,
    POSITION_LINING,
    DUPLICATE_PLATFORM_ID,
    FAILED_ATTENTION,
)


@dataclass(frozen=True)
class TrialRow:
    participant_id: str
    most_natural_panel: str
    least_natural_panel: str
    watched_to_end: bool
    duration_s: float  # of the clip shown
    time_s: float | None  # page load to answer of this trial; None when its start or answer time is blank


@dataclass(frozen=True)
class ParticipantRow:
    participant_id: str
    platform: str
    platform_id: str  # the recruiting platform's person id; "" for anonymous
    failed_attention_checks: int = 0


def exclusion_reasons(
    participants: Iterable[ParticipantRow], trials: Iterable[TrialRow], rules: ExclusionRules
) -> dict[str, list[str]]:
    """Map every participant id to the rules it breaks (empty list: included)."""
    people = list(participants)
    by_participant: dict[str, list[TrialRow]] = defaultdict(list)
    for trial in trials:
        by_participant[trial.participant_id].append(trial)
    duplicates = _duplicate_ids(people) if rules.exclude_duplicate_platform_ids else set()
    reasons: dict[str, list[str]] = {}
    for person in people:
        rows = by_participant.get(person.participant_id, [])
        found = [rule for rule, broken in _trial_rules(rows, rules).items() if broken]
        if (person.platform, person.platform_id) in duplicates:
            found.append(DUPLICATE_PLATFORM_ID)
        if (
            rules.failed_attention_checks_min > 0
            and person.failed_attention_checks >= rules.failed_attention_checks_min
        ):
            found.append(FAILED_ATTENTION)
        reasons[person.participant_id] = found
    return reasons


def _trial_rules(rows: list[TrialRow], rules: ExclusionRules) -> Mapping[str, bool]:
    same = sum(row.most_natural_panel == row.least_natural_panel for row in rows)
    most = Counter(row.most_natural_panel for row in rows)
    clips_s = sum(row.duration_s for row in rows)
    timed = all(row.time_s is not None for row in rows)
    spent_s = sum(row.time_s or 0.0 for row in rows)
    return {
        SAME_MOST_LEAST: rules.same_most_least_min_trials > 0 and same >= rules.same_most_least_min_trials,
        NOT_WATCHED: rules.require_watched_to_end and not all(row.watched_to_end for row in rows),
        SPEEDER: rules.speeder_fraction > 0 and bool(rows) and timed and spent_s < rules.speeder_fraction * clips_s,
        # a participant who answered but whose time cannot be measured must not pass the speeder rule unseen
        MISSING_TIMING: rules.speeder_fraction > 0 and bool(rows) and not timed,
        POSITION_LINING: rules.position_lining_share > 0
        and len(rows) >= MIN_TRIALS_FOR_SHARE_RULES
        and max(most.values()) >= rules.position_lining_share * len(rows),
    }


def _duplicate_ids(people: list[ParticipantRow]) -> set[tuple[str, str]]:
    counts = Counter((p.platform, p.platform_id) for p in people if p.platform_id)
    return {key for key, n in counts.items() if n > 1}
