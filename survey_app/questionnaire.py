"""The questionnaire pages: each block of `[survey.questionnaires]`, before or after the trials.

A page is plain HTML (no script needed): its post carries an idempotency key
and is committed before the redirect, so a resent form (a reload, a retry
after a lost response) stores it once; a post for a page that is not the
participant's current step stores nothing and goes to that step. Answers are
checked item by item (`contracts.questionnaire`); a page with a problem is
shown again with each problem beside its item, nothing stored.
"""

from __future__ import annotations

import secrets
from typing import Any

from flask import Blueprint, g, redirect, render_template, request, url_for

from contracts.questionnaire import (
    CHECKED,
    DECLINE,
    DETAIL,
    PREFER_NOT,
    PREFER_NOT_LABEL,
    AnswersInvalid,
    option_field,
    parse_answers,
)
from spinestudy.questionnaires import Block, steps
from survey_app import store
from survey_app.context import begin_write, current_participant, db, now, study
from survey_app.inputs import QuestionnaireForm, QuestionnairePath, accepts
from survey_app.models import Assignment
from survey_app.participant import clip_size, media_sources, next_step, pending_questionnaire

bp = Blueprint("questionnaire", __name__)
CLIP = "clip_id"  # a per-strategy page's field: the single-robot clip it rates


@bp.route("/questionnaire/<occasion>/<block>", methods=["GET", "POST"])
@accepts(path=QuestionnairePath, form=QuestionnaireForm)
def page(occasion: str, block: str) -> Any:
    participant = current_participant()
    target = next_step(participant)
    if participant is None or target != request.path:
        return redirect(target, code=303)
    questions = study().survey.questionnaires[block]
    solo = store.current_solo(db(), participant.id) if questions.per_strategy else None
    if request.method != "POST":
        if solo is not None and solo.started_at is None and request.method == "GET":  # HEAD starts nothing
            begin_write()
            store.stamp_started(db(), solo.id, now())
            db().commit()
        return show(occasion, block, questions, {}, {}, 200, solo)
    form: QuestionnaireForm = g.form
    fields = {name: value for name, value in (form.model_extra or {}).items() if name not in ("csrf_token", CLIP)}
    if solo is not None and (form.model_extra or {}).get(CLIP) != solo.stimulus.clip_id:
        return redirect(next_step(participant), code=303)  # a page of another robot, answered already: stale
    try:
        answers = parse_answers(questions, fields)
        if solo is not None and solo.first_ended_at is None:
            raise AnswersInvalid({"": "Please watch the video to its end before answering."})
    except AnswersInvalid as err:
        return show(occasion, block, questions, fields, err.errors, 400, solo)
    last = len(store.open_assignments(db(), participant.id)) <= (solo is not None)
    finishes = occasion == "after" and last and pending_questionnaire(participant, "after", besides=block) is None
    strategy = "" if solo is None else solo.stimulus.panels
    page_done = store.QuestionnairePage(block, occasion, strategy, None if solo is None else solo.id)
    store.submit_questionnaire(db(), participant, page_done, form.idempotency_key, answers, finishes, now())
    return redirect(next_step(participant), code=303)


def show(
    occasion: str,
    name: str,
    block: Block,
    given: dict[str, str],
    errors: dict[str, str],
    status: int,
    solo: Assignment | None = None,
) -> tuple[str, int]:
    """The page, with what was sent and each item's problem when it comes back refused; a per-strategy page
    above its items plays the robot it rates, the items locked until the server believed its `ended`."""
    names = steps(study().survey.questionnaires, occasion)
    rated = [] if solo is None else store.open_assignments(db(), solo.participant_id)  # the robots left to rate
    return (
        render_template(
            "questionnaire.html",
            block=block,
            given=given,
            errors=errors,
            key=secrets.token_urlsafe(24),
            action=url_for(".page", occasion=occasion, block=name),
            page_number=1 if solo is not None else names.index(name) + 1,
            pages=0 if solo is not None else len(names),
            solo=solo,
            rated_left=len(rated),
            sources=[] if solo is None else media_sources(solo),
            next_sources=media_sources(rated[1]) if len(rated) > 1 else [],
            width=0 if solo is None else clip_size(solo.stimulus.clip_id)[0],
            height=0 if solo is None else clip_size(solo.stimulus.clip_id)[1],
            prefer_not=PREFER_NOT,
            prefer_not_label=PREFER_NOT_LABEL,
            decline=DECLINE,
            detail=DETAIL,
            checked=CHECKED,
            option_field=option_field,
        ),
        status,
    )
