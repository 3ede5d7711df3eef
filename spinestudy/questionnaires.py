"""The questionnaire blocks a study file declares (`[survey.questionnaires.NAME]`, docs/study-config.md).

A block is a page of items asked before the trials, after them, or both. The
models only describe the items; checking a participant's answers against them
is `contracts.questionnaire`'s job, so the survey and the simulated
participants apply one rule.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Literal

from pydantic import AfterValidator, Field, model_validator

from spinestudy.config import Bool, ConfigModel, Float, Int, Str

ITEM_ID = re.compile(r"[a-z][a-z0-9_]{0,39}")
BLOCK_NAME = ITEM_ID
ItemType = Literal["likert", "differential", "single", "multiple", "number", "text"]
CHOICE_TYPES = ("single", "multiple")
SCALE_TYPES = ("likert", "differential")
Placement = Literal["before", "after", "both"]


def _item_id(value: str) -> str:
    if not ITEM_ID.fullmatch(value):
        raise ValueError(f"{value!r} must be 1-40 lower-case letters, digits or '_', starting with a letter")
    return value


ItemId = Annotated[Str, AfterValidator(_item_id)]
Label = Annotated[Str, Field(min_length=1, max_length=200)]


class Item(ConfigModel):
    """One question. The keys that do not apply to its `type` must be left out."""

    id: ItemId
    type: ItemType
    text: Annotated[Str, Field(min_length=1, max_length=1000)]
    required: Bool = True
    prefer_not_to_say: Bool = False  # offer "Prefer not to say", stored as its own value
    points: Int | None = Field(None, ge=2, le=11)  # likert, differential: the scale's points (default 5)
    anchors: tuple[Label, ...] = ()  # likert: a label per point, or the two ends
    left: Label | None = None  # differential: the pole at 1
    right: Label | None = None  # differential: the pole at `points`
    options: tuple[Label, ...] = ()  # single, multiple
    self_describe: Label | None = None  # single: an option whose choice asks for the participant's own words
    min: Float | None = None  # number: inclusive bounds, both required
    max: Float | None = None
    integer: Bool = True  # number: whole numbers only
    max_chars: Int = Field(200, ge=1, le=2000)  # text, and the self-description
    scale: ItemId | None = None  # the sub-scale the item belongs to (e.g. Godspeed's "animacy"), for the analysis

    @model_validator(mode="after")
    def _fits_its_type(self) -> Item:
        used = {
            "points": self.points is not None,
            "anchors": bool(self.anchors),
            "left": self.left is not None,
            "right": self.right is not None,
            "options": bool(self.options),
            "self_describe": self.self_describe is not None,
            "min": self.min is not None,
            "max": self.max is not None,
        }
        allowed = {
            "likert": {"points", "anchors"},
            "differential": {"points", "left", "right"},
            "single": {"options", "self_describe"},
            "multiple": {"options"},
            "number": {"min", "max"},
            "text": set(),
        }[self.type]
        stray = sorted(key for key, given in used.items() if given and key not in allowed)
        if stray:
            raise ValueError(f"item {self.id!r}: a {self.type} item takes no {', '.join(stray)}")
        if self.type == "differential" and (self.left is None or self.right is None):
            raise ValueError(f"item {self.id!r}: a differential item needs both poles, left and right")
        if self.type == "likert" and len(self.anchors) not in (0, 2, self.scale_points):
            raise ValueError(
                f"item {self.id!r}: anchors must label the two ends or all {self.scale_points} points, "
                f"not {len(self.anchors)}"
            )
        if self.type in CHOICE_TYPES:
            labels = [*self.options, *([self.self_describe] if self.self_describe else [])]
            if len(self.options) < 2 or len(set(labels)) != len(labels):
                raise ValueError(f"item {self.id!r}: a {self.type} item needs at least two distinct options")
            if any("|" in label for label in labels):
                raise ValueError(f"item {self.id!r}: an option must not contain '|' (it joins multiple choices)")
        if self.type == "number":
            if self.min is None or self.max is None or not self.min < self.max:
                raise ValueError(f"item {self.id!r}: a number item needs bounds min < max")
            if self.integer and not (float(self.min).is_integer() and float(self.max).is_integer()):
                raise ValueError(f"item {self.id!r}: a whole-number item needs whole-number bounds")
        return self

    @property
    def scale_points(self) -> int:
        return self.points if self.points is not None else 5

    @property
    def bounds(self) -> tuple[float, float]:
        """A number item's bounds (the model checked both are set)."""
        return (self.min if self.min is not None else -math.inf, self.max if self.max is not None else math.inf)


class Block(ConfigModel):
    """A page of items; `enabled = false` keeps it in the file without asking it."""

    title: Annotated[Str, Field(min_length=1, max_length=200)]
    intro: Str = ""  # shown above the items
    enabled: Bool = True
    placement: Placement = "after"  # before the trials (after consent), after them, or both
    per_strategy: Bool = False  # asked once per strategy after the trials, beside its robot filmed alone
    gait: Str | None = None  # per_strategy: the gait the robots are filmed in alone; default the study's first
    items: tuple[Item, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _distinct_ids(self) -> Block:
        if self.per_strategy and self.placement != "after":
            raise ValueError("a block asked per strategy shows each robot after the trials: placement must be after")
        if self.gait is not None and not self.per_strategy:
            raise ValueError("gait applies to a block asked per strategy (per_strategy = true)")
        ids = [item.id for item in self.items]
        repeated = sorted({name for name in ids if ids.count(name) > 1})
        if repeated:
            raise ValueError(f"item ids must be distinct within a block; repeated: {', '.join(repeated)}")
        return self

    def occasions(self) -> tuple[str, ...]:
        """When the block is asked: `before` the trials, `after` them, or both."""
        return ("before", "after") if self.placement == "both" else (self.placement,)

    def item(self, item_id: str) -> Item | None:
        return next((item for item in self.items if item.id == item_id), None)


def _block_names(blocks: dict[str, Block]) -> dict[str, Block]:
    bad = sorted(name for name in blocks if not BLOCK_NAME.fullmatch(name))
    if bad:
        raise ValueError(
            f"block names must be 1-40 lower-case letters, digits or '_', starting with a letter: {', '.join(bad)}"
        )
    return blocks


Blocks = Annotated[dict[Str, Block], AfterValidator(_block_names)]


def steps(blocks: dict[str, Block], occasion: str) -> list[str]:
    """The enabled blocks asked once at `occasion` (`before` or `after` the trials), in the file's order; the
    blocks asked per strategy come after the trials, before these (`strategy_blocks`)."""
    return [
        name
        for name, block in blocks.items()
        if block.enabled and not block.per_strategy and occasion in block.occasions()
    ]


def strategy_blocks(blocks: dict[str, Block]) -> list[str]:
    """The enabled blocks asked once per strategy, in the file's order."""
    return [name for name, block in blocks.items() if block.enabled and block.per_strategy]


def asked_after(blocks: dict[str, Block]) -> bool:
    """Whether questionnaire pages follow the trials: then the last of them, not the last trial, ends the study."""
    return bool(steps(blocks, "after") or strategy_blocks(blocks))
