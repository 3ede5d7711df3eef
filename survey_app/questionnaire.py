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
from survey_app.context import current_participant, db, now, study
from survey_app.inputs import QuestionnaireForm, QuestionnairePath, accepts
from survey_app.participant import next_step, pending_questionnaire

bp = Blueprint("questionnaire", __name__)


@bp.route("/questionnaire/<occasion>/<block>", methods=["GET", "POST"])
@accepts(path=QuestionnairePath, form=QuestionnaireForm)
def page(occasion: str, block: str) -> Any:
    participant = current_participant()
    target = next_step(participant)
    if participant is None or target != request.path:
        return redirect(target, code=303)
    questions = study().survey.questionnaires[block]
    if request.method != "POST":
        return show(occasion, block, questions, {}, {}, 200)
    form: QuestionnaireForm = g.form
    fields = {name: value for name, value in (form.model_extra or {}).items() if name != "csrf_token"}
    try:
        answers = parse_answers(questions, fields)
    except AnswersInvalid as err:
        return show(occasion, block, questions, fields, err.errors, 400)
    finishes = occasion == "after" and pending_questionnaire(participant, "after", besides=block) is None
    page_done = store.QuestionnairePage(block, occasion)
    store.submit_questionnaire(db(), participant, page_done, form.idempotency_key, answers, finishes, now())
    return redirect(next_step(participant), code=303)


def show(
    occasion: str, name: str, block: Block, given: dict[str, str], errors: dict[str, str], status: int
) -> tuple[str, int]:
    """The page, with what was sent and each item's problem when it comes back refused."""
    names = steps(study().survey.questionnaires, occasion)
    return (
        render_template(
            "questionnaire.html",
            block=block,
            given=given,
            errors=errors,
            key=secrets.token_urlsafe(24),
            action=url_for(".page", occasion=occasion, block=name),
            page_number=names.index(name) + 1,
            pages=len(names),
            prefer_not=PREFER_NOT,
            prefer_not_label=PREFER_NOT_LABEL,
            decline=DECLINE,
            detail=DETAIL,
            checked=CHECKED,
            option_field=option_field,
        ),
        status,
    )
