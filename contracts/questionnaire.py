"""A questionnaire page's answers: the form fields a block's page posts, checked and turned into stored values.

The survey validates every post with `parse_answers` before it writes
anything; the simulated participants build their posts with `form_fields`, so
both go through the one rule. The stored value of an item is text:

| type | stored value |
|---|---|
| likert, differential | the point chosen, `1` … `points` |
| single | the option's label (a self-description's words go to `detail`) |
| multiple | the chosen options' labels in the file's order, `|`-joined |
| number | the number as typed, canonical (`34`, `1.5`) |
| text | the text, stripped |

"Prefer not to say" is stored as `prefer-not-to-say`, an optional item left
blank as an empty value. The export's tidy table (docs/survey.md,
*Questionnaires*) has these columns.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from spinestudy.questionnaires import Block, Item

PREFER_NOT = "prefer-not-to-say"
PREFER_NOT_LABEL = "Prefer not to say"
DETAIL = ":detail"  # field suffix: the words of a self-description
DECLINE = ":prefer-not"  # field suffix: the "Prefer not to say" box of a multiple, number or text item
CHECKED = "on"
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")
_NUMBER = re.compile(r"-?[0-9]{1,12}(\.[0-9]{1,9})?")
QUESTIONNAIRE_COLUMNS: tuple[str, ...] = (
    "participant_id",
    "platform",
    "block",
    "occasion",
    "strategy",
    "item",
    "item_type",
    "value",
    "value_number",
    "detail",
    "answered_at",
)


@dataclass(frozen=True)
class ItemAnswer:
    item: str
    value: str
    detail: str = ""


class AnswersInvalid(ValueError):
    """A page's answers that cannot be stored: one message per item (`""` for the page as a whole)."""

    def __init__(self, errors: dict[str, str]) -> None:
        super().__init__("; ".join(f"{key}: {message}" if key else message for key, message in errors.items()))
        self.errors = errors


def option_field(item: Item, index: int) -> str:
    """A multiple-choice box's field name: the item id and the option's 1-based place."""
    return f"{item.id}:{index + 1}"


def _clean_text(value: str, limit: int) -> str:
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError("is not valid text") from None
    if _CONTROL.search(value):
        raise ValueError("holds a control character")
    stripped = value.strip()
    if len(stripped) > limit:
        raise ValueError(f"is {len(stripped)} characters long; at most {limit} are allowed")
    return stripped


def _number(item: Item, given: str) -> str:
    text = given.strip()
    if not _NUMBER.fullmatch(text):
        raise ValueError("must be a number" + (" (a whole number)" if item.integer else ""))
    if item.integer and "." in text:
        raise ValueError("must be a whole number")
    value = float(text)
    low, high = item.bounds
    if not low <= value <= high:
        raise ValueError(f"must be between {_shown(low)} and {_shown(high)}")
    return _shown(value)


def _shown(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def _one(item: Item, fields: Mapping[str, str]) -> ItemAnswer:
    """The answer to one item from its fields; raises ValueError saying what is wrong."""
    given = fields.get(item.id, "")
    declined = fields.get(item.id + DECLINE, "") == CHECKED
    if item.type in ("likert", "differential"):
        if given == PREFER_NOT and item.prefer_not_to_say:
            return ItemAnswer(item.id, PREFER_NOT)
        if given and given not in [str(point) for point in range(1, item.scale_points + 1)]:
            raise ValueError(f"must be a point from 1 to {item.scale_points}")
        value = given
    elif item.type == "single":
        if given == PREFER_NOT and item.prefer_not_to_say:
            return ItemAnswer(item.id, PREFER_NOT)
        if given and given not in item.options and given != item.self_describe:
            raise ValueError("must be one of the options shown")
        if given and given == item.self_describe:
            words = _clean_text(fields.get(item.id + DETAIL, ""), item.max_chars)
            if not words:
                raise ValueError("please describe it in your own words, or choose another option")
            return ItemAnswer(item.id, given, words)
        value = given
    elif item.type == "multiple":
        chosen = [label for index, label in enumerate(item.options) if fields.get(option_field(item, index))]
        if any(fields.get(option_field(item, index), CHECKED) != CHECKED for index in range(len(item.options))):
            raise ValueError("a box was sent with a value other than checked")
        if declined and item.prefer_not_to_say:
            if chosen:
                raise ValueError("choose options or 'Prefer not to say', not both")
            return ItemAnswer(item.id, PREFER_NOT)
        value = "|".join(chosen)
    else:
        if declined and item.prefer_not_to_say:
            if given.strip():
                raise ValueError("give an answer or tick 'Prefer not to say', not both")
            return ItemAnswer(item.id, PREFER_NOT)
        value = _number(item, given) if item.type == "number" and given.strip() else _clean_text(given, item.max_chars)
    if not value and item.required:
        offer = " (or choose 'Prefer not to say')" if item.prefer_not_to_say else ""
        raise ValueError(f"please answer this question{offer}")
    return ItemAnswer(item.id, value)


def known_fields(block: Block) -> set[str]:
    """Every field name a block's page may post."""
    names: set[str] = set()
    for item in block.items:
        names.update({item.id, item.id + DECLINE, item.id + DETAIL})
        names.update(option_field(item, index) for index in range(len(item.options)))
    return names


def parse_answers(block: Block, fields: Mapping[str, str]) -> list[ItemAnswer]:
    """Every item's answer, in the block's order; any problem raises AnswersInvalid naming each item at fault."""
    errors: dict[str, str] = {}
    unknown = sorted(set(fields) - known_fields(block))
    if unknown:
        shown = ", ".join(repr(name[:40]) for name in unknown[:5])
        errors[""] = f"unknown field{'s' if len(unknown) > 1 else ''} {shown}: no such item in this questionnaire"
    answers = []
    for item in block.items:
        try:
            answers.append(_one(item, fields))
        except ValueError as err:
            errors[item.id] = str(err)
    if errors:
        raise AnswersInvalid(errors)
    return answers


def number_of(item: Item | None, value: str) -> float:
    """An answer as a number for analysis: a scale point or a number item's value; NaN for anything else."""
    if item is None or item.type not in ("likert", "differential", "number") or value in ("", PREFER_NOT):
        return math.nan
    return float(value)


def form_fields(block: Block, rng: np.random.Generator, lean: Mapping[str, float] | None = None) -> dict[str, str]:
    """A simulated participant's post of a block: every item answered at random, scale items leaning by `lean`.

    `lean` maps an item id to a shift of the scale's centre in points (a
    latent liking of what the item rates); the point is the centre plus the
    shift plus unit normal noise, rounded and clipped to the scale.
    """
    fields: dict[str, str] = {}
    for item in block.items:
        if item.type in ("likert", "differential"):
            centre = (1 + item.scale_points) / 2 + (lean or {}).get(item.id, 0.0)
            point = int(np.clip(round(centre + rng.normal()), 1, item.scale_points))
            fields[item.id] = str(point)
        elif item.type == "single":
            fields[item.id] = str(rng.choice(list(item.options)))
        elif item.type == "multiple":
            picks = rng.random(len(item.options)) < 0.4
            if not picks.any():
                picks[int(rng.integers(len(item.options)))] = True
            fields.update({option_field(item, i): CHECKED for i, picked in enumerate(picks) if picked})
        elif item.type == "number":
            low, high = item.bounds
            value = float(rng.uniform(low, high))
            fields[item.id] = _shown(float(round(value)) if item.integer else round(value, 2))
        elif item.required:
            fields[item.id] = "none"[: item.max_chars]
    return fields
