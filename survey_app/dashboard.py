"""The admin dashboard's figures, computed live from the database."""

from __future__ import annotations

import statistics
from collections import Counter
from dataclasses import dataclass

from sqlalchemy.orm import Session

from spinestudy.study import ExclusionRules
from survey_app import store
from survey_app.export import participant_exclusions


@dataclass(frozen=True)
class Summary:
    started: int  # consented
    declined: int
    completed: int
    used_in_analysis: int  # completed and not excluded
    excluded: int
    exclusion_reasons: dict[str, int]
    responses_per_clip: list[tuple[str, int]]
    variant_use: dict[int, int]
    median_completion_s: float | None
    ended_early: dict[str, int]  # screened-out, technical-problem, failed-attention
    attention_checks: tuple[int, int]  # answered, failed
    problems_refused: int  # technical problems reported without a real attempt (events export: problem-refused)
    withdrawn: int  # deleted on request; only the count remains
    pilot_runs: int  # the researcher's preview runs, in no figure above


def summarise(session: Session, study_id: int, variants: int, rules: ExclusionRules) -> Summary:
    people = [p for p in store.participants(session) if p.study_id == study_id]
    consented = [p for p in people if p.consent == "given"]
    completed = [p for p in consented if p.completed_at is not None]
    reasons = participant_exclusions(session, rules)
    excluded = [p for p in consented if reasons.get(p.id)]
    durations = [(p.completed_at - p.created_at).total_seconds() for p in completed if p.completed_at is not None]
    used = Counter(p.variant for p in consented if p.variant is not None)
    results = store.attention_results(session)
    checks = [results[p.id] for p in consented if p.id in results]
    return Summary(
        started=len(consented),
        declined=sum(p.consent == "declined" for p in people),
        completed=len(completed),
        used_in_analysis=sum(1 for p in completed if not reasons.get(p.id)),
        excluded=len(excluded),
        exclusion_reasons=dict(Counter(reason for p in excluded for reason in reasons[p.id])),
        responses_per_clip=store.responses_per_clip(session, study_id),
        variant_use={v: used[v] for v in range(variants)},
        median_completion_s=statistics.median(durations) if durations else None,
        ended_early=dict(Counter((p.ended_reason or "").split(":")[0] for p in people if p.ended_reason)),
        attention_checks=(sum(a for a, _ in checks), sum(f for _, f in checks)),
        problems_refused=store.event_count(session, study_id, store.REFUSED_PROBLEM),
        withdrawn=store.withdrawals(session, study_id),
        pilot_runs=store.pilot_runs(session, study_id),
    )
