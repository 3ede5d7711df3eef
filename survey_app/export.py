"""The responses export (docs/responses.md): one row per answered trial, with exclusions.

Used by `spinestudy survey export`, the admin page and analysis' `--db`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any

import pandas as pd
from sqlalchemy.orm import Session

from contracts.exclusion import ParticipantRow, TrialRow, exclusion_reasons
from contracts.questionnaire import QUESTIONNAIRE_COLUMNS, number_of
from contracts.responses import EXPORT_COLUMNS, EXPORT_DTYPES, WITHDRAWN, csv_safe, csv_sidecar
from spinestudy.errors import SpineStudyError
from spinestudy.files import write_atomic
from spinestudy.questionnaires import Block
from spinestudy.study import ExclusionRules
from survey_app import store
from survey_app.models import Participant


def participant_exclusions(session: Session, rules: ExclusionRules, pilots: bool = False) -> dict[int, list[str]]:
    """Exclusion reasons per participant database id, over every study in the database (pilot runs: `pilots`)."""
    checks = store.attention_results(session)
    people = []
    for person in store.participants(session, pilots):
        if person.consent != "given":
            continue
        platform_id = "" if person.platform == "anonymous" else person.participant_key
        failed = checks.get(person.id, (0, 0))[1]
        people.append(ParticipantRow(str(person.id), person.platform, platform_id, failed))
    trials = [
        TrialRow(
            str(participant.id),
            response.most_natural,
            response.least_natural,
            response.watched_to_end,
            stimulus.duration_s,
            _trial_time_s(assignment.started_at, response.answered_at),
        )
        for response, assignment, stimulus, participant in store.trial_records(session, None, pilots)
    ]
    return {int(pid): reasons for pid, reasons in exclusion_reasons(people, trials, rules).items()}


def _trial_time_s(started: datetime | None, answered: datetime | None) -> float | None:
    """A trial's page load to its answer, what the speeder rule sums; None when either was never stamped."""
    return (answered - started).total_seconds() if started is not None and answered is not None else None


def responses_frame(session: Session, study_name: str, rules: ExclusionRules, pilots: bool = False) -> pd.DataFrame:
    """The export; the researcher's preview runs (platform `pilot`) only with `pilots`."""
    try:
        study = store.study_by_name(session, study_name)
    except LookupError as err:
        raise SpineStudyError(str(err)) from None
    reasons = participant_exclusions(session, rules, pilots)
    checks = store.attention_results(session)
    rows = [
        _row(
            response,
            assignment,
            stimulus,
            participant,
            reasons.get(participant.id, []),
            checks.get(participant.id, (0, 0))[1],
        )
        for response, assignment, stimulus, participant in store.trial_records(session, study.id, pilots)
    ]
    frame = pd.DataFrame(rows, columns=list(EXPORT_COLUMNS)).astype(EXPORT_DTYPES)
    frame.attrs[WITHDRAWN] = store.withdrawals(session, study.id)  # Parquet keeps it; a CSV gets a sidecar
    return frame


def questionnaire_frame(
    session: Session, study_name: str, blocks: dict[str, Block], pilots: bool = False
) -> pd.DataFrame:
    """The questionnaires' tidy table: one row per participant and item answered (docs/responses.md).

    `item_type` and `value_number` come from the study file's blocks; an item
    no longer in the file keeps its stored value with a blank type.
    """
    try:
        study = store.study_by_name(session, study_name)
    except LookupError as err:
        raise SpineStudyError(str(err)) from None
    rows = []
    for page, answer, participant in store.questionnaire_records(session, study.id, pilots):
        block = blocks.get(page.block)
        item = None if block is None else block.item(answer.item)
        rows.append(
            (
                participant.participant_key,
                participant.platform,
                page.block,
                page.occasion,
                page.strategy,
                answer.item,
                "" if item is None else item.type,
                answer.value,
                number_of(item, answer.value),
                answer.detail,
                _iso(page.answered_at),
            )
        )
    return pd.DataFrame(rows, columns=list(QUESTIONNAIRE_COLUMNS)).astype({"value_number": "float64"})


def responses_from_database(url: str, study_name: str, rules: ExclusionRules) -> pd.DataFrame:
    """The export of study `study_name` straight from a survey database (what `analyse --db` reads)."""
    return from_database(url, lambda session: responses_frame(session, study_name, rules))


def questionnaires_from_database(url: str, study_name: str, blocks: dict[str, Block]) -> pd.DataFrame:
    """The questionnaires' tidy table of study `study_name` straight from a survey database."""
    return from_database(url, lambda session: questionnaire_frame(session, study_name, blocks))


def from_database(url: str, read: Callable[[Session], pd.DataFrame]) -> pd.DataFrame:
    """One export read from the survey database at `url`; a missing or foreign database is one line."""
    from sqlalchemy import inspect
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import SQLAlchemyError

    from survey_app.db import make_engine, normalise_url, session_factory

    parsed = make_url(normalise_url(url))
    if parsed.drivername == "sqlite" and not Path(parsed.database or "").is_file():
        raise SpineStudyError(f"no survey database at {parsed.database}")
    engine = make_engine(url)
    try:
        if not inspect(engine).has_table("trial_response"):
            raise SpineStudyError(f"{parsed.render_as_string(hide_password=True)} holds no survey tables")
        with session_factory(engine)() as session:
            return read(session)
    except SQLAlchemyError as err:
        raise SpineStudyError(
            f"cannot read responses from {parsed.render_as_string(hide_password=True)}: {str(err).splitlines()[0]}"
        ) from None
    finally:
        engine.dispose()


def _row(
    response: Any, assignment: Any, stimulus: Any, participant: Participant, reasons: list[str], failed_checks: int
) -> dict[str, Any]:
    ended = assignment.first_ended_at
    return {
        "participant_id": participant.participant_key,
        "platform": participant.platform,
        "clip_id": stimulus.clip_id,
        "gait": stimulus.gait,
        "triad": stimulus.triad,
        "trial_index": assignment.trial_index,
        "variant": participant.variant,
        "panels": stimulus.panels,
        "most_natural_panel": response.most_natural,
        "least_natural_panel": response.least_natural,
        "interact_panel": response.interact,
        "most_natural_strategy": stimulus.panel_strategy(response.most_natural),
        "least_natural_strategy": stimulus.panel_strategy(response.least_natural),
        "interact_strategy": stimulus.panel_strategy(response.interact),
        "reason": response.reason,
        "watched_to_end": bool(response.watched_to_end),
        "replays": max(assignment.plays - 1, 0),
        "answer_latency_s": (response.answered_at - ended).total_seconds() if ended is not None else float("nan"),
        "started_at": _iso(assignment.started_at),
        "answered_at": _iso(response.answered_at),
        "completed": participant.completed_at is not None,
        "excluded": bool(reasons),
        "exclusion_reason": ";".join(reasons),
        "failed_attention_checks": failed_checks,
        "session_id": participant.platform_session_id,
        "device_class": participant.device_class or "",
        "consent_sha256": participant.consent_sha256 or "",
    }


def _iso(moment: Any) -> str:
    return "" if moment is None else moment.isoformat().replace("+00:00", "Z")


def check_destination(out: Path) -> None:
    """Refuse an unusable export path before any work is done."""
    if out.suffix not in (".csv", ".parquet"):
        raise SpineStudyError(f"export file must end in .csv or .parquet, not {out.name!r}")
    if not out.parent.is_dir():
        raise SpineStudyError(f"folder {out.parent} does not exist")


def write_responses(frame: pd.DataFrame, out: Path) -> None:
    """CSV or Parquet by the file's suffix, written to a temp file and renamed into place; a CSV with its
    sidecar (`csv_sidecar`) holding the withdrawal count, written first so no CSV is ever without it."""
    out = Path(out)
    check_destination(out)
    if out.suffix == ".csv":
        meta = {WITHDRAWN: int(frame.attrs[WITHDRAWN])} if WITHDRAWN in frame.attrs else {}
        write_atomic(csv_sidecar(out), lambda temp: temp.write_text(json.dumps(meta) + "\n", encoding="utf-8"))
        write_atomic(out, lambda temp: csv_safe(frame).to_csv(temp, index=False))
    else:
        write_atomic(out, lambda temp: frame.to_parquet(temp, index=False))
