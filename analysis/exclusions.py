"""Apply the study's `[exclusion]` rules to an export, with the survey's own rule logic.

The rules live once, in contracts/exclusion.py (pure, Flask-free); here they
are fed from the export's rows, so the analysis applies the study file it is
given, whatever the survey showed live. The one rule the export cannot
recompute is a duplicate platform id (the survey sees the sessions, the export
one id): a `duplicate-platform-id` the survey recorded is kept while that rule is on.

The speeder rule sums each trial's `answered_at` − `started_at`, the same trials
whose clip durations it thresholds. With the rule on, a participant with a blank
`started_at` or `answered_at` has a trial without a time (None), so the shared
rules flag them `missing-timing` instead of passing the speeder check unseen.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from contracts.exclusion import DUPLICATE_PLATFORM_ID, RULES, ParticipantRow, TrialRow, exclusion_reasons
from contracts.manifest import Manifest
from contracts.responses import FAILED_ATTENTION_CHECKS
from spinestudy.study import ExclusionRules

EXCLUSION_COLUMNS = ["participant_id", "platform", "trials", "excluded", "reason"]


def exclusions(frame: pd.DataFrame, manifest: Manifest, rules: ExclusionRules) -> pd.DataFrame:
    """One row per participant of a checked export (analysis.responses.check_responses): excluded, and why."""
    durations = {clip.clip_id: clip.duration_s for clip in manifest.clips}
    people = frame.groupby("participant_id").agg(
        platform=("platform", "first"), trials=("clip_id", "size"), failed=(FAILED_ATTENTION_CHECKS, "first")
    )
    participant_rows = [
        ParticipantRow(pid, platform, "" if platform == "anonymous" else pid, int(fails))
        for pid, platform, fails in zip(
            people.index.tolist(), people["platform"].tolist(), people["failed"].tolist(), strict=True
        )
    ]
    took_s = (frame["answered_at"] - frame["started_at"]).dt.total_seconds()
    trial_rows = [
        TrialRow(pid, most, least, watched, duration, None if np.isnan(took) else took)
        for pid, most, least, watched, duration, took in zip(
            frame["participant_id"].tolist(),
            frame["most_natural_panel"].tolist(),
            frame["least_natural_panel"].tolist(),
            frame["watched_to_end"].astype(bool).tolist(),
            frame["clip_id"].map(durations).astype(float).tolist(),
            took_s.tolist(),
            strict=True,
        )
    ]
    found = exclusion_reasons(participant_rows, trial_rows, rules)
    if rules.exclude_duplicate_platform_ids:
        recorded = frame["exclusion_reason"].str.contains(DUPLICATE_PLATFORM_ID, regex=False)
        for pid in set(frame.loc[recorded, "participant_id"]):
            found[pid] = [*found[pid], DUPLICATE_PLATFORM_ID]
    reasons = [";".join(sorted(set(found[pid]), key=RULES.index)) for pid in people.index]
    return pd.DataFrame(
        {
            "participant_id": people.index.to_list(),
            "platform": people["platform"].to_list(),
            "trials": people["trials"].to_list(),
            "excluded": [bool(r) for r in reasons],
            "reason": reasons,
        }
    )[EXCLUSION_COLUMNS]


def rule_counts(table: pd.DataFrame) -> dict[str, int]:
    """Participants removed by each rule (one participant may break several)."""
    counts = {rule: 0 for rule in RULES}
    for reason in table.loc[table["excluded"], "reason"]:
        for rule in reason.split(";"):
            counts[rule] += 1
    return counts
