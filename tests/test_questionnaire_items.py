"""The questionnaire items: what a study file may declare, and how each type's answers are checked and stored."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contracts.questionnaire import (
    CHECKED,
    PREFER_NOT,
    AnswersInvalid,
    ItemAnswer,
    form_fields,
    number_of,
    parse_answers,
)
from spinestudy.errors import SpineStudyError
from spinestudy.questionnaires import Block, Item, steps
from spinestudy.study import parse_study


def block(*items: dict[str, object]) -> Block:
    return Block.model_validate({"title": "T", "items": list(items)})


LIKERT = {"id": "q", "type": "likert", "text": "Agree?", "points": 7, "anchors": ["No", "Yes"]}
DIFFERENTIAL = {"id": "q", "type": "differential", "text": "It is", "left": "Dead", "right": "Alive"}
SINGLE = {"id": "q", "type": "single", "text": "Pick", "options": ["A", "B"], "self_describe": "Other"}
MULTIPLE = {"id": "q", "type": "multiple", "text": "Pick any", "options": ["A", "B", "C"]}
NUMBER = {"id": "q", "type": "number", "text": "Age", "min": 18, "max": 99}
TEXT = {"id": "q", "type": "text", "text": "Say", "max_chars": 5}


def answer(item: dict[str, object], **fields: str) -> ItemAnswer:
    return parse_answers(block(item), fields)[0]


def refusal(item: dict[str, object], **fields: str) -> dict[str, str]:
    with pytest.raises(AnswersInvalid) as err:
        parse_answers(block(item), fields)
    return err.value.errors


@pytest.mark.parametrize(
    ("item", "fields", "stored"),
    [
        (LIKERT, {"q": "7"}, ItemAnswer("q", "7")),
        (DIFFERENTIAL, {"q": "1"}, ItemAnswer("q", "1")),
        (SINGLE, {"q": "B"}, ItemAnswer("q", "B")),
        (SINGLE, {"q": "Other", "q:detail": "  my words "}, ItemAnswer("q", "Other", "my words")),
        (MULTIPLE, {"q:3": CHECKED, "q:1": CHECKED}, ItemAnswer("q", "A|C")),  # the file's order
        (NUMBER, {"q": "34"}, ItemAnswer("q", "34")),
        (NUMBER, {"q": "18"}, ItemAnswer("q", "18")),  # the bounds are inclusive
        ({**NUMBER, "integer": False, "min": 0.5, "max": 2}, {"q": "1.50"}, ItemAnswer("q", "1.5")),
        (TEXT, {"q": " hello "}, ItemAnswer("q", "hello")),
        ({**TEXT, "required": False}, {}, ItemAnswer("q", "")),
        ({**LIKERT, "prefer_not_to_say": True}, {"q": PREFER_NOT}, ItemAnswer("q", PREFER_NOT)),
        ({**NUMBER, "prefer_not_to_say": True}, {"q:prefer-not": CHECKED}, ItemAnswer("q", PREFER_NOT)),
        ({**MULTIPLE, "prefer_not_to_say": True}, {"q:prefer-not": CHECKED}, ItemAnswer("q", PREFER_NOT)),
    ],
)
def test_each_item_type_stores_its_answer_as_documented(item, fields, stored) -> None:
    assert answer(item, **fields) == stored


@pytest.mark.parametrize(
    ("item", "fields", "message"),
    [
        (LIKERT, {"q": "8"}, "must be a point from 1 to 7"),
        (LIKERT, {"q": "0"}, "must be a point from 1 to 7"),
        (LIKERT, {"q": PREFER_NOT}, "must be a point from 1 to 7"),  # not offered for this item
        (LIKERT, {}, "please answer this question"),
        (DIFFERENTIAL, {"q": "2.0"}, "must be a point from 1 to 5"),
        (SINGLE, {"q": "C"}, "must be one of the options shown"),
        (SINGLE, {"q": "Other", "q:detail": " "}, "please describe it in your own words, or choose another option"),
        (SINGLE, {"q": "Other", "q:detail": "x\x00"}, "holds a control character"),
        (MULTIPLE, {}, "please answer this question"),
        (MULTIPLE, {"q:1": "yes"}, "a box was sent with a value other than checked"),
        (NUMBER, {"q": "17"}, "must be between 18 and 99"),
        (NUMBER, {"q": "100"}, "must be between 18 and 99"),
        (NUMBER, {"q": "3e1"}, "must be a number (a whole number)"),
        (NUMBER, {"q": "nan"}, "must be a number (a whole number)"),
        (NUMBER, {"q": "20.5"}, "must be a whole number"),
        ({**NUMBER, "prefer_not_to_say": True}, {"q": "30", "q:prefer-not": CHECKED}, "not both"),
        (TEXT, {"q": "too long"}, "is 8 characters long; at most 5 are allowed"),
        (TEXT, {"q": "a\x7fb"}, "holds a control character"),
        (TEXT, {"q": "\ud800"}, "is not valid text"),
    ],
)
def test_a_bad_answer_is_refused_naming_its_item(item, fields, message) -> None:
    assert message in refusal(item, **fields)["q"]


def test_an_unknown_item_is_refused_for_the_page_and_every_problem_is_listed_at_once() -> None:
    errors = refusal({**NUMBER, "id": "age"}, nosuch="1", age="5")
    assert errors == {
        "": "unknown field 'nosuch': no such item in this questionnaire",
        "age": "must be between 18 and 99",
    }


def test_numbers_for_analysis_are_scale_points_and_number_items_only() -> None:
    assert number_of(Item.model_validate(LIKERT), "6") == 6.0
    assert number_of(Item.model_validate(NUMBER), "34") == 34.0
    assert math.isnan(number_of(Item.model_validate(LIKERT), PREFER_NOT))
    assert math.isnan(number_of(Item.model_validate(SINGLE), "A"))
    assert math.isnan(number_of(None, "3"))


def test_simulated_answers_pass_the_servers_check_and_lean_as_told() -> None:
    every = block(
        {**LIKERT, "id": "a"},
        {**DIFFERENTIAL, "id": "b"},
        {**SINGLE, "id": "c"},
        {**MULTIPLE, "id": "d"},
        {**NUMBER, "id": "e"},
        {**TEXT, "id": "f"},
    )
    rng = np.random.default_rng(3)
    for _ in range(50):
        parse_answers(every, form_fields(every, rng))
    high = [int(form_fields(every, rng, {"b": 1.5})["b"]) for _ in range(400)]
    low = [int(form_fields(every, rng, {"b": -1.5})["b"]) for _ in range(400)]
    assert np.mean(high) - np.mean(low) > 2.0  # a 3-point shift of the centre, clipped to 1..5


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ({**LIKERT, "anchors": ["a", "b", "c"]}, "anchors must label the two ends or all 7 points, not 3"),
        ({**DIFFERENTIAL, "right": None}, "needs both poles"),
        ({**SINGLE, "options": ["A"]}, "needs at least two distinct options"),
        ({**MULTIPLE, "options": ["A", "A"]}, "needs at least two distinct options"),
        ({**MULTIPLE, "options": ["A|B", "C"]}, "must not contain '|'"),
        ({**NUMBER, "max": 18}, "needs bounds min < max"),
        ({**NUMBER, "min": 0.5}, "whole-number bounds"),
        ({**TEXT, "options": ["A", "B"]}, "a text item takes no options"),
        ({**LIKERT, "left": "x"}, "a likert item takes no left"),
        ({**LIKERT, "id": "Q 1"}, "must be 1-40 lower-case letters"),
        ({**LIKERT, "type": "slider"}, "survey.questionnaires.b.items.0.type"),
    ],
)
def test_a_study_file_with_a_bad_item_is_refused_in_one_line(item, message) -> None:
    raw = {
        "study": {"name": "s", "seed": 1, "baseline": "fixed", "strategies": ["a", "b"]},
        "gaits": {"walk": {"vx": 0.3}},
        "survey": {"questionnaires": {"b": {"title": "T", "items": [item]}}},
    }
    with pytest.raises(SpineStudyError, match=message) as err:
        parse_study(raw, "study.toml")
    assert "\n" not in str(err.value)


def test_blocks_are_asked_in_the_files_order_when_enabled_and_placed() -> None:
    item = [{**TEXT, "required": False}]
    blocks = {
        "one": Block.model_validate({"title": "1", "placement": "both", "items": item}),
        "two": Block.model_validate({"title": "2", "placement": "after", "items": item}),
        "off": Block.model_validate({"title": "3", "placement": "before", "enabled": False, "items": item}),
    }
    assert steps(blocks, "before") == ["one"]
    assert steps(blocks, "after") == ["one", "two"]


def test_the_shipped_study_asks_familiarity_and_demographics_after_the_trials_each_switchable() -> None:
    from pathlib import Path

    from spinestudy.study import load_study
    from spinestudy.tomlfile import read_toml

    shipped = Path(__file__).resolve().parents[1] / "data" / "study.toml"
    blocks = load_study(shipped).survey.questionnaires
    assert steps(blocks, "after") == ["familiarity", "demographics"] and steps(blocks, "before") == []
    assert [item.id for item in blocks["familiarity"].items] == ["dog_owner", "dog_contact", "robot_experience"]
    assert [item.id for item in blocks["demographics"].items] == ["age_band", "gender", "country"]
    gender = blocks["demographics"].items[1]
    assert not gender.required and gender.prefer_not_to_say and gender.self_describe == "Prefer to self-describe"
    raw = read_toml(shipped, "study file")
    raw["survey"]["questionnaires"]["familiarity"]["enabled"] = False
    assert steps(parse_study(raw).survey.questionnaires, "after") == ["demographics"]
