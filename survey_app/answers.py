"""What a valid answer is, independent of the web and the database.

Every POSTed answer passes through `parse_answer` before anything is read or
written, so a malformed request is refused with a message saying what to fix.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from survey_app.manifest import PANELS

IDEMPOTENCY_KEY = re.compile(r"^[A-Za-z0-9_-]{16,64}$")


class Rejected(Exception):
    """A request the survey refuses; `kind` says why (unknown, forbidden, conflict, invalid, confirm)."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind
        self.message = message


@dataclass(frozen=True)
class Answer:
    clip_id: str
    idempotency_key: str
    most_natural: str
    least_natural: str
    interact: str
    reason: str
    confirm_same: bool


def parse_answer(payload: Any, reason_max_chars: int) -> Answer:
    if not isinstance(payload, dict):
        raise Rejected("invalid", "the answer must be a JSON object")
    clip_id = payload.get("clip_id")
    if not isinstance(clip_id, str) or not clip_id:
        raise Rejected("invalid", "clip_id is missing")
    key = payload.get("idempotency_key")
    if not isinstance(key, str) or not IDEMPOTENCY_KEY.match(key):
        raise Rejected("invalid", "idempotency_key must be 16-64 letters, digits, '-' or '_'")
    choices = {}
    for field in ("most_natural", "least_natural", "interact"):
        value = payload.get(field)
        if value not in PANELS:
            raise Rejected("invalid", f"{field} must be one of L, M, R (Left, Middle, Right), not {value!r}")
        choices[field] = value
    reason = payload.get("reason", "")
    if not isinstance(reason, str):
        raise Rejected("invalid", "reason must be text")
    if len(reason) > reason_max_chars:
        raise Rejected("invalid", f"the reason is {len(reason)} characters long; at most {reason_max_chars} are allowed")
    confirm = payload.get("confirm_same", False)
    if not isinstance(confirm, bool):
        raise Rejected("invalid", "confirm_same must be true or false")
    return Answer(clip_id, key, reason=reason.strip(), confirm_same=confirm, **choices)


def check_most_least(answer: Answer, policy: str) -> bool:
    """Apply the study's most == least policy; returns whether the participant confirmed it."""
    if answer.most_natural != answer.least_natural:
        return False
    if policy == "block":
        raise Rejected("invalid", "the most natural and the least natural robot must be different")
    if policy == "warn" and not answer.confirm_same:
        raise Rejected(
            "confirm",
            "You chose the same robot as most and least natural. Please check your answer, "
            "or confirm that you mean it.",
        )
    return policy == "warn"
