"""Review and pay: every participant's status, the events, Prolific's approve/reject/bonus lists and a codebook.

Tables are pandas frames so that the admin pages, the CSV/JSON downloads and
the CLI share one definition. The codebook documents every column of every
export (docs/responses.md mirrors it; a test keeps them in step).

Rejection policy (Prolific): a participant is listed for rejection only after
failing `[survey.attention] fail_limit` attention checks (Prolific allows a
rejection for failed attention checks only after two failures, and the study
ends there); everyone who completed is listed for approval, whatever the
analysis' exclusion rules say, since exclusion is about the data, not the pay.
"""

from __future__ import annotations

from datetime import datetime, timedelta
from typing import Any

import pandas as pd
from sqlalchemy.orm import Session

from spinestudy.study import Study
from survey_app import store
from survey_app.export import participant_exclusions, questionnaire_frame
from survey_app.models import Participant, utcnow

STATUSES = (
    "declined",
    "screened-out",
    "in-progress",
    "abandoned",
    "completed",
    "technical-problem",
    "failed-attention",
)

CODEBOOK: dict[str, dict[str, tuple[str, str]]] = {
    "responses": {
        "participant_id": ("str", "the platform's participant id (generated `anon-…` for anonymous visitors)"),
        "platform": ("str", "prolific, mturk, anonymous or pilot (the researcher's preview runs, only with --pilots)"),
        "clip_id": ("str", "the manifest's clip id"),
        "gait": ("str", "the clip's gait"),
        "triad": ("str", "gait:a+b, the pair of non-baseline strategies shown with the baseline"),
        "trial_index": ("int", "0-based place in the participant's sequence (attention checks take places too)"),
        "variant": ("int", "the panel-order variant assigned to the participant"),
        "panels": ("str", "strategies left to right, |-joined"),
        "most_natural_panel": ("str", "L, M or R"),
        "least_natural_panel": ("str", "L, M or R"),
        "interact_panel": ("str", "L, M or R"),
        "most_natural_strategy": ("str", "the strategy in the chosen panel"),
        "least_natural_strategy": ("str", "the strategy in the chosen panel"),
        "interact_strategy": ("str", "the strategy in the chosen panel"),
        "reason": ("str", "the optional free text (CSV: a leading ' keeps a formula from running)"),
        "watched_to_end": ("bool", "the server believed an `ended` before the answer"),
        "replays": ("int", "plays after the first"),
        "answer_latency_s": ("float", "seconds from the first accepted `ended` to the answer, server clock"),
        "started_at": ("str", "ISO 8601 UTC: the trial page's first load"),
        "answered_at": ("str", "ISO 8601 UTC: the committed answer"),
        "completed": ("bool", "the participant finished the study"),
        "excluded": ("bool", "an [exclusion] rule applies"),
        "exclusion_reason": ("str", "the rules that apply, ;-joined"),
        "failed_attention_checks": ("int", "attention checks the participant failed"),
        "session_id": ("str", "the platform's session id (Prolific SESSION_ID, MTurk assignmentId)"),
        "device_class": ("str", "desktop, tablet or mobile"),
        "consent_sha256": ("str", "SHA-256 of the exact consent text the participant was shown (the consents table)"),
    },
    "participants": {
        "participant_id": ("str", "the platform's participant id"),
        "platform": ("str", "prolific, mturk, anonymous or pilot (the researcher's preview runs, only with --pilots)"),
        "platform_study_id": ("str", "Prolific STUDY_ID or MTurk hitId"),
        "session_id": ("str", "Prolific SESSION_ID or MTurk assignmentId"),
        "status": (
            "str",
            "declined, screened-out, in-progress, abandoned, completed, technical-problem or failed-attention",
        ),
        "ended_reason": ("str", "why the study ended early, e.g. screened-out:mobile, technical-problem:stalled"),
        "started_at": ("str", "ISO 8601 UTC: consent given or declined"),
        "finished_at": ("str", "ISO 8601 UTC: completed or ended early; empty while in progress"),
        "time_taken_s": ("float", "seconds from consent to finishing; empty while in progress"),
        "answered": ("int", "counted trials answered (not practice, not attention checks)"),
        "trials": ("int", "counted trials assigned"),
        "videos_answered": ("int", "videos answered, attention checks included (the page then shows video N+1)"),
        "videos": ("int", "videos in the sequence, attention checks included: the page's M"),
        "attention_checks": ("int", "attention checks answered"),
        "failed_attention_checks": ("int", "attention checks failed"),
        "excluded": ("bool", "an [exclusion] rule applies"),
        "exclusion_reason": ("str", "the rules that apply, ;-joined"),
        "browser": ("str", "browser family from the User-Agent"),
        "os": ("str", "operating system from the User-Agent"),
        "device_class": ("str", "desktop, tablet or mobile (User-Agent and the page's pointer: coarse)"),
        "pointer_coarse": ("bool", "the page reported a touch pointer"),
        "screen_width": ("int", "window width at the screen check, px"),
        "screen_height": ("int", "window height at the screen check, px"),
        "variant": ("int", "the panel-order variant; empty before assignment"),
        "consent_version": ("int", "[survey] consent_version of the consent text shown"),
        "consent_sha256": ("str", "SHA-256 of the exact consent text shown (UTF-8)"),
    },
    "consents": {
        "version": ("int", "[survey] consent_version"),
        "sha256": ("str", "SHA-256 of the text (UTF-8), as in the participants' consent_sha256"),
        "text": ("str", "the exact consent text shown, placeholders filled"),
        "recorded_at": ("str", "ISO 8601 UTC: the server first showed this version"),
    },
    "events": {
        "participant_id": ("str", "the platform's participant id"),
        "clip_id": ("str", "the clip (attention-instructed-N: an instructed attention check)"),
        "trial_index": ("int", "-1: practice"),
        "kind": (
            "str",
            "play, ended, ended-refused, pause, seek-blocked, ratechange, error, stalled, waiting, technical-problem, "
            "problem-refused (a technical problem reported without bytes delivered or enough failures or stall: "
            "the page offered Try again), retry (the participant pressed Try again)",
        ),
        "media_time_s": ("float", "the player's position as the page reported it"),
        "server_at": ("str", "ISO 8601 UTC, the database's clock"),
    },
    "approve": {
        "participant_id": ("str", "a Prolific id to approve"),
        "reason": ("str", "why: completed"),
    },
    "questionnaires": {
        "participant_id": ("str", "the platform's participant id, as in responses"),
        "platform": ("str", "prolific, mturk, anonymous or pilot"),
        "block": ("str", "the questionnaire block ([survey.questionnaires.NAME])"),
        "occasion": ("str", "before or after the trials"),
        "strategy": ("str", "the strategy rated, for a block asked per strategy; empty otherwise"),
        "item": ("str", "the item's id"),
        "item_type": ("str", "likert, differential, single, multiple, number or text"),
        "value": (
            "str",
            "the answer: a scale point, an option, |-joined options, a number, text; "
            "prefer-not-to-say; empty when an optional item was skipped",
        ),
        "value_number": ("float", "a scale point or a number item's value as a number; empty otherwise"),
        "detail": ("str", "a self-description's own words"),
        "answered_at": ("str", "ISO 8601 UTC: the committed page"),
    },
    "reject": {
        "participant_id": ("str", "a Prolific id that may be rejected"),
        "reason": ("str", "why: the attention checks failed"),
    },
    "bonus": {
        "participant_id": ("str", "a Prolific id (Prolific's bulk bonus format: id,amount, no header)"),
        "amount": ("float", "the bonus, in the study's currency ([survey] bonus_amount)"),
    },
    "codebook": {
        "table": ("str", "the export"),
        "column": ("str", "its column"),
        "type": ("str", "str, int, float or bool"),
        "meaning": ("str", "what it holds"),
    },
}


def _iso(moment: datetime | None) -> str:
    return "" if moment is None else moment.isoformat().replace("+00:00", "Z")


def status(person: Participant, last_active: datetime, abandon_after: timedelta, now: datetime) -> str:
    if person.consent == "declined":
        return "declined"
    if person.completed_at is not None:
        return "completed"
    if person.ended_reason is not None:
        return person.ended_reason.split(":")[0]
    return "in-progress" if last_active >= now - abandon_after else "abandoned"


def participants_frame(session: Session, study: Study, study_id: int) -> pd.DataFrame:
    now = utcnow()
    abandon_after = timedelta(minutes=study.survey.abandon_after_min)
    reasons = participant_exclusions(session, study.exclusion)
    checks = store.attention_results(session)
    trials = store.counted_trials(session)
    videos = store.counted_trials(session, with_checks=True)
    last_answers = store.last_answers(session)
    rows = []
    for person in store.participants(session):
        if person.study_id != study_id:
            continue
        last = max(t for t in (person.created_at, person.assigned_at, last_answers.get(person.id)) if t is not None)
        finished = person.completed_at or person.ended_at
        answered, failed = checks.get(person.id, (0, 0))
        found = reasons.get(person.id, [])
        rows.append(
            {
                "participant_id": person.participant_key,
                "platform": person.platform,
                "platform_study_id": person.platform_study_id,
                "session_id": person.platform_session_id,
                "status": status(person, last, abandon_after, now),
                "ended_reason": person.ended_reason or "",
                "started_at": _iso(person.created_at),
                "finished_at": _iso(finished),
                "time_taken_s": (finished - person.created_at).total_seconds() if finished else float("nan"),
                "answered": trials.get(person.id, (0, 0))[1],
                "trials": trials.get(person.id, (0, 0))[0],
                "videos_answered": videos.get(person.id, (0, 0))[1],
                "videos": videos.get(person.id, (0, 0))[0],
                "attention_checks": answered,
                "failed_attention_checks": failed,
                "excluded": bool(found),
                "exclusion_reason": ";".join(found),
                "browser": person.browser or "",
                "os": person.os or "",
                "device_class": person.device_class or "",
                "pointer_coarse": bool(person.pointer_coarse),
                "screen_width": person.screen_width,
                "screen_height": person.screen_height,
                "variant": person.variant,
                "consent_version": person.consent_version,
                "consent_sha256": person.consent_sha256 or "",
            }
        )
    return pd.DataFrame(rows, columns=list(CODEBOOK["participants"])).astype(
        {"screen_width": "Int64", "screen_height": "Int64", "variant": "Int64", "consent_version": "Int64"}
    )


def consents_frame(session: Session, study_id: int) -> pd.DataFrame:
    rows = [(row.version, row.sha256, row.text, _iso(row.created_at)) for row in store.consent_texts(session, study_id)]
    return pd.DataFrame(rows, columns=list(CODEBOOK["consents"]))


def events_frame(session: Session, study_id: int) -> pd.DataFrame:
    frame = pd.DataFrame(store.event_rows(session, study_id), columns=list(CODEBOOK["events"]))
    frame["server_at"] = [_iso(moment) for moment in frame["server_at"]]
    return frame


def pay_lists(people: pd.DataFrame, study: Study) -> dict[str, pd.DataFrame]:
    """Prolific's approve, reject and bonus lists from the participants table."""
    prolific = people[people["platform"] == "prolific"]
    limit = study.survey.attention.fail_limit
    failed = prolific[prolific["failed_attention_checks"] >= limit]
    approve = prolific[(prolific["status"] == "completed") & (prolific["failed_attention_checks"] < limit)]
    bonus = approve if study.survey.bonus_amount > 0 else approve.iloc[0:0]
    return {
        "approve": pd.DataFrame({"participant_id": approve["participant_id"], "reason": "completed"}),
        "reject": pd.DataFrame(
            {
                "participant_id": failed["participant_id"],
                "reason": [
                    f"failed {n} of {m} attention checks"
                    for n, m in zip(failed["failed_attention_checks"], failed["attention_checks"], strict=True)
                ],
            }
        ),
        "bonus": pd.DataFrame({"participant_id": bonus["participant_id"], "amount": study.survey.bonus_amount}),
    }


def codebook_frame() -> pd.DataFrame:
    return pd.DataFrame(
        [
            (table, column, kind, meaning)
            for table, columns in CODEBOOK.items()
            for column, (kind, meaning) in columns.items()
        ],
        columns=list(CODEBOOK["codebook"]),
    )


def table(
    session: Session, study: Study, study_id: int, name: str, responses: pd.DataFrame | None = None
) -> pd.DataFrame:
    """One export by name (the codebook's tables)."""
    if name == "codebook":
        return codebook_frame()
    if name == "events":
        return events_frame(session, study_id)
    if name == "consents":
        return consents_frame(session, study_id)
    if name == "responses":
        assert responses is not None
        return responses
    if name == "questionnaires":
        return questionnaire_frame(session, study.name, study.survey.questionnaires)
    people = participants_frame(session, study, study_id)
    return people if name == "participants" else pay_lists(people, study)[name]


def records(frame: pd.DataFrame) -> list[dict[str, Any]]:
    """JSON-ready rows: missing values become null."""
    return [
        {str(k): (None if pd.isna(v) else v) for k, v in row.items()} for row in frame.astype(object).to_dict("records")
    ]
