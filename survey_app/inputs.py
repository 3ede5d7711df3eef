"""Every input the survey accepts, as strict pydantic models: the one validation layer.

Each view declares what it takes with `@accepts(query=..., form=..., json=...)`;
the decorator validates the query string, the form or the JSON body before the
view runs and hands the parsed model over in `g.inputs`. Anything else, an
unknown parameter, a repeated one, a wrong type, text with a NUL or a lone
surrogate, a number too large for the database, is refused with `Rejected`
(a 4xx with one line naming the field) before anything is read or written.
`survey_app.app` checks at start that every view is declared.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from functools import wraps
from typing import Annotated, Any, Literal, TypeVar, cast

from flask import g, request
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, Strict, ValidationError
from werkzeug.datastructures import MultiDict

from contracts.manifest import CLIP_ID
from spinestudy.constants import PANELS

MAX_TEXT_CHARS = 10_000  # no field is longer; the reason has its own, smaller, study limit
MAX_MEDIA_TIME_S = 86_400.0
MAX_SCREEN_PX = 100_000
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")  # control characters but tab and newlines


class Rejected(Exception):
    """A request the survey refuses; `kind` gives the status (see `STATUS`), `message` says what to fix."""

    def __init__(self, kind: str, message: str, **extra: Any) -> None:
        super().__init__(message)
        self.kind = kind
        self.message = message
        self.extra = extra  # more fields for the JSON answer (e.g. what is stored already)


STATUS = {
    "invalid": 400,
    "forbidden": 403,
    "unknown": 404,
    "conflict": 409,
    "answered": 409,
    "unwatched": 409,
    "unearned": 409,
    "loading": 409,
    "gone": 410,
    "confirm": 422,
    "too-many": 429,
}


def _text(value: str) -> str:
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError("is not valid text (it holds a lone surrogate)") from None
    if _CONTROL.search(value):
        raise ValueError("holds a control character (such as NUL)")
    return value


def _matching(pattern: str, description: str) -> Callable[[str], str]:
    """A validator of strings matching `pattern` in full: no trailing newline slips through as it would with `$`."""
    compiled = re.compile(pattern)

    def check(value: str) -> str:
        if not compiled.fullmatch(value):
            raise ValueError(f"must be {description}")
        return value

    return check


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError("must be a finite number")
    return value


def _form_int(value: object) -> object:
    """Form fields are text: only plain digits become a number (no signs, spaces or exponents)."""
    if isinstance(value, str):
        if not re.fullmatch(r"[0-9]{1,9}", value):
            raise ValueError("must be a whole number of pixels")
        return int(value)
    return value


Text = Annotated[str, Strict(), Field(max_length=MAX_TEXT_CHARS), AfterValidator(_text)]
_Token = Annotated[str, Strict(), Field(max_length=MAX_TEXT_CHARS)]
PlatformId = Annotated[
    _Token,
    AfterValidator(
        _matching(
            r"[A-Za-z0-9][A-Za-z0-9_-]{0,99}", "1-100 letters, digits, '_' or '-', starting with a letter or digit"
        )
    ),
]
ClipId = Annotated[_Token, AfterValidator(_matching(CLIP_ID.pattern, "a clip id (letters, digits and _ . + : -)"))]
IdempotencyKey = Annotated[
    _Token, AfterValidator(_matching(r"[A-Za-z0-9_-]{16,64}", "16-64 letters, digits, '-' or '_'"))
]
Panel = Literal["L", "M", "R"]  # spinestudy.constants.PANELS


def as_panel(letter: str) -> Panel:
    """A panel letter made in code (the simulated participants' answers) as a Panel."""
    if letter not in PANELS:
        raise ValueError(f"{letter!r} is not a panel: one of {', '.join(PANELS)}")
    return cast(Panel, letter)  # checked just above


Pixels = Annotated[int, BeforeValidator(_form_int), Field(ge=1, le=MAX_SCREEN_PX)]
MediaTime = Annotated[float, Strict(), Field(ge=0, le=MAX_MEDIA_TIME_S), AfterValidator(_finite)]


class Input(BaseModel):
    """Base of every input: unknown fields are refused; nothing is coerced but form digits."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class NoInput(Input):
    """What a page without parameters takes: nothing."""


class FormInput(Input):
    csrf_token: Text | None = None  # checked by Flask-WTF before the view


MediaToken = Annotated[_Token, AfterValidator(_matching(r"[A-Za-z0-9_-]{16,64}", "a media token"))]


class EntryQuery(Input):
    """The recruiting platform's ids on the entry link; other parameters (a campaign's `utm_source`) are ignored."""

    model_config = ConfigDict(extra="ignore", frozen=True, strict=True)

    PROLIFIC_PID: PlatformId | None = None
    STUDY_ID: PlatformId | None = None
    SESSION_ID: PlatformId | None = None
    workerId: PlatformId | None = None
    assignmentId: PlatformId | None = None
    hitId: PlatformId | None = None
    turkSubmitTo: Annotated[Text, Field(max_length=500)] | None = None  # where the HIT is submitted; checked
    preview: MediaToken | None = None  # the researcher's preview link (a pilot run); checked against the key


class ConsentForm(FormInput):
    consent: Literal["accept", "decline"]


class ScreenForm(FormInput):
    width: Pixels
    height: Pixels
    pointer: Literal["coarse", "fine", "none"] | None = None  # the page's (pointer: coarse) / (pointer: fine)


class MediaPath(Input):
    token: MediaToken
    fmt: Literal["webm", "mp4"]


class SamplePath(Input):
    fmt: Literal["webm", "mp4"]


class ParticipantsQuery(Input):
    status: (
        Literal[
            "declined", "screened-out", "in-progress", "abandoned", "completed", "technical-problem", "failed-attention"
        ]
        | None
    ) = None
    excluded: Literal["yes", "no"] | None = None


class TablePath(Input):
    table: Literal[
        "responses", "participants", "questionnaires", "events", "consents", "approve", "reject", "bonus", "codebook"
    ]
    fmt: Literal["csv", "json"]


class WithdrawForm(FormInput):
    participant_id: Annotated[Text, Field(min_length=1, max_length=200)]
    confirm: Annotated[Text, Field(max_length=200)]


class ExportPath(Input):
    fmt: Literal["csv", "parquet"]


class LoginForm(FormInput):
    password: Annotated[Text, Field(max_length=1000)]


class EventBody(Input):
    clip_id: ClipId
    kind: Literal["play", "ended", "pause", "seek-blocked", "ratechange", "error", "stalled", "waiting"]
    media_time_s: MediaTime | None = None


class ProblemBody(Input):
    clip_id: ClipId
    reason: Literal["error", "stalled"]


class RetryBody(Input):
    clip_id: ClipId


class QuestionnairePath(Input):
    occasion: Literal["before", "after"]
    block: Annotated[_Token, AfterValidator(_matching(r"[a-z][a-z0-9_]{0,39}", "a questionnaire's name"))]


class QuestionnaireForm(FormInput):
    """A questionnaire page: its key, and one field per item (checked against the block, contracts.questionnaire)."""

    model_config = ConfigDict(extra="allow", frozen=True, strict=True)

    idempotency_key: IdempotencyKey


class Answer(Input):
    clip_id: ClipId
    idempotency_key: IdempotencyKey
    most_natural: Panel
    least_natural: Panel
    interact: Panel
    reason: Text = ""
    confirm_same: bool = False


def limit_reason(answer: Answer, reason_max_chars: int) -> Answer:
    """The study's limit on the reason; the reason is kept stripped."""
    if len(answer.reason) > reason_max_chars:
        raise Rejected(
            "invalid", f"the reason is {len(answer.reason)} characters long; at most {reason_max_chars} are allowed"
        )
    return answer.model_copy(update={"reason": answer.reason.strip()})


M = TypeVar("M", bound=Input)


def parse(model: type[M], payload: Any) -> M:
    if not isinstance(payload, dict):
        raise Rejected("invalid", "the request body must be a JSON object")
    try:
        return model.model_validate(payload)
    except ValidationError as err:
        raise Rejected("invalid", describe(err)) from None


def describe(err: ValidationError) -> str:
    """The first problem as one line naming the field, with at most a short excerpt of what was sent."""
    first = err.errors(include_url=False)[0]
    field = ".".join(str(part) for part in first["loc"]) or "the request"
    kind, got = first["type"], _excerpt(first.get("input"))
    if kind == "extra_forbidden":
        return f"unknown field {field!r}"
    if kind == "missing":
        return f"{field} is missing"
    if kind == "literal_error":
        return f"{field} must be one of {first['ctx']['expected']}, not {got}"
    if kind == "string_unicode":
        return f"{field} is not valid text (it holds a lone surrogate)"
    if kind == "value_error":
        return f"{field} {first['msg'].removeprefix('Value error, ')}"
    if kind.endswith("_type"):
        wanted = {"string": "text", "int": "a whole number", "bool": "true or false", "float": "a number"}
        return f"{field} must be {wanted.get(kind.removesuffix('_type'), kind.removesuffix('_type'))}, not {got}"
    if kind == "string_too_long":
        return f"{field} is too long (at most {first['ctx']['max_length']} characters)"
    return f"{field}: {first['msg'].rstrip('.')}, not {got}"


def _excerpt(value: Any) -> str:
    shown = repr(value)
    return shown if len(shown) <= 40 else shown[:37] + "..."


def _single_values(values: MultiDict[str, str], where: str) -> dict[str, str]:
    for key, given in values.lists():
        if len(given) > 1:
            raise Rejected("invalid", f"{key!r} is given {len(given)} times in the {where}")
    return values.to_dict()


def json_body() -> Any:
    """The request's JSON body; Flask's own parser lets a deeply nested array through as a RecursionError."""
    if not request.is_json:
        raise Rejected("invalid", "send the request body as JSON (Content-Type: application/json)")
    try:
        return json.loads(request.get_data(cache=True))
    except (ValueError, RecursionError):
        raise Rejected("invalid", "the request body is not valid JSON") from None


def accepts(
    query: type[Input] = NoInput,
    form: type[Input] | None = None,
    body: type[Input] | None = None,
    path: type[Input] = NoInput,
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Declare a view's inputs; they are validated before it runs: `g.inputs`, `g.form`, `g.body`.

    `path` validates the URL's variable parts (the view gets them parsed);
    GET and HEAD take only `query`; POST takes `query` and either a `form` or a JSON `body`.
    """

    def decorate(view: Callable[..., Any]) -> Callable[..., Any]:
        @wraps(view)
        def wrapped(*args: Any, **kwargs: Any) -> Any:
            kwargs = dict(parse(path, kwargs))
            given = request.args
            if query.model_config.get("extra") == "ignore":  # only the known parameters are read, and checked
                given = MultiDict([(key, value) for key, value in given.items(multi=True) if key in query.model_fields])
            g.inputs = parse(query, _single_values(given, "link"))
            if request.method == "POST" and form is not None:
                g.form = parse(form, _single_values(request.form, "form"))
            if request.method == "POST" and body is not None:
                g.body = parse(body, json_body())
            return view(*args, **kwargs)

        wrapped.accepts = (query, form, body, path)  # type: ignore[attr-defined]
        return wrapped

    return decorate
