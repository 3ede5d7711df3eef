"""The validation layer and the most == least policy, without web or database."""

import pytest

from survey_app.device import device_class, parse_user_agent
from survey_app.inputs import Answer, EntryQuery, EventBody, Rejected, ScreenForm, limit_reason, parse
from survey_app.store import check_most_least

GOOD = {
    "clip_id": "walk-a-b-v0",
    "idempotency_key": "k" * 32,
    "most_natural": "L",
    "least_natural": "R",
    "interact": "M",
}


def answer(payload: object, reason_max: int = 1000) -> Answer:
    return limit_reason(parse(Answer, payload), reason_max)


def test_a_good_answer_parses_and_strips_the_reason() -> None:
    parsed = answer({**GOOD, "reason": "  smooth  "})
    assert (parsed.most_natural, parsed.least_natural, parsed.interact, parsed.reason) == ("L", "R", "M", "smooth")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"most_natural": "X"}, "most_natural must be one of 'L', 'M' or 'R', not 'X'"),
        ({"interact": None}, "interact must be one of 'L', 'M' or 'R', not None"),
        ({"least_natural": "l"}, "least_natural must be one of 'L', 'M' or 'R'"),
        ({"idempotency_key": "short"}, "idempotency_key must be 16-64 letters"),
        ({"idempotency_key": "k" * 32 + "\n"}, "idempotency_key must be 16-64 letters"),  # `$` would let it in
        ({"clip_id": ""}, "clip_id must be a clip id"),
        ({"reason": "x" * 1001}, "the reason is 1001 characters long; at most 1000"),
        ({"reason": 5}, "reason must be text, not 5"),
        ({"reason": "nul \x00 inside"}, "reason holds a control character"),
        ({"reason": "lone \ud800 surrogate"}, "reason is not valid text"),
        ({"confirm_same": "yes"}, "confirm_same must be true or false"),
        ({"confirm_same": 1}, "confirm_same must be true or false"),
        ({"extra": 1}, "unknown field 'extra'"),
    ],
)
def test_bad_answers_are_refused_with_the_field_named(change: dict, message: str) -> None:
    with pytest.raises(Rejected, match=message.replace("(", r"\(").replace(")", r"\)")) as err:
        answer({**GOOD, **change})
    assert err.value.kind == "invalid"


def test_missing_fields_and_non_objects_are_refused() -> None:
    with pytest.raises(Rejected, match="clip_id is missing"):
        answer({k: v for k, v in GOOD.items() if k != "clip_id"})
    for body in (["L", "R"], "text", 3, None):
        with pytest.raises(Rejected, match="must be a JSON object"):
            answer(body)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({"clip_id": "a", "kind": "play", "media_time_s": 10**400}, "media_time_s"),
        ({"clip_id": "a", "kind": "play", "media_time_s": float("inf")}, "media_time_s"),
        ({"clip_id": "a", "kind": "play", "media_time_s": -1.0}, "media_time_s"),
        ({"clip_id": "a", "kind": "play", "media_time_s": True}, "media_time_s must be a number"),
        ({"clip_id": "a", "kind": "skip"}, "kind must be one of"),
    ],
)
def test_bad_events_are_refused(body: dict, message: str) -> None:
    with pytest.raises(Rejected, match=message):
        parse(EventBody, body)


def test_form_numbers_are_plain_digits_within_range() -> None:
    assert parse(ScreenForm, {"width": "1280", "height": "800"}).width == 1280
    for bad in ("-1", "0", " 800", "800\n", "8e2", "1" * 20, "２０００"):
        with pytest.raises(Rejected, match="width"):
            parse(ScreenForm, {"width": bad, "height": "800"})


def test_platform_ids_are_anchored_and_start_with_a_letter_or_digit() -> None:
    assert parse(EntryQuery, {"PROLIFIC_PID": "5f1e2d3c4b5a69788796a5b4"}).PROLIFIC_PID == "5f1e2d3c4b5a69788796a5b4"
    for bad in ("X\n", "-abc", "a b", "", "<script>", "x" * 101):
        with pytest.raises(Rejected, match="PROLIFIC_PID must be"):
            parse(EntryQuery, {"PROLIFIC_PID": bad})
    assert parse(EntryQuery, {"PROLIFIC_PID": "abc", "utm_source": "x"}).PROLIFIC_PID == "abc"  # ignored


def test_most_least_policies() -> None:
    same = answer({**GOOD, "least_natural": "L"})
    confirmed = answer({**GOOD, "least_natural": "L", "confirm_same": True})
    with pytest.raises(Rejected) as err:
        check_most_least(confirmed, "block")
    assert err.value.kind == "invalid"
    with pytest.raises(Rejected) as err:
        check_most_least(same, "warn")
    assert err.value.kind == "confirm"
    assert check_most_least(confirmed, "warn") is True
    assert check_most_least(same, "allow") is False
    assert check_most_least(answer(GOOD), "block") is False


@pytest.mark.parametrize(
    ("agent", "browser", "device"),
    [
        (
            "Mozilla/5.0 (X11; Linux x86_64) AppleWebKit/537.36 (KHTML, like Gecko) Chrome/130.0.0.0 Safari/537.36",
            "chrome",
            "desktop",
        ),
        ("Mozilla/5.0 (Windows NT 10.0; Win64; x64; rv:133.0) Gecko/20100101 Firefox/133.0", "firefox", "desktop"),
        (
            "Mozilla/5.0 (iPhone; CPU iPhone OS 17_0 like Mac OS X) AppleWebKit/605.1.15 (KHTML, like Gecko) "
            "Version/17.0 Mobile/15E148 Safari/604.1",
            "safari",
            "mobile",
        ),
        (
            "Mozilla/5.0 (Linux; Android 14; SM-X710) AppleWebKit/537.36 (KHTML, like Gecko) "
            "Chrome/130.0 Safari/537.36",
            "chrome",
            "tablet",
        ),
        (
            "Mozilla/5.0 (Windows NT 10.0) AppleWebKit/537.36 (KHTML, like Gecko) Chrome/130.0 Safari/537.36 Edg/130.0",
            "edge",
            "desktop",
        ),
        ("curl/8.0", "other", "desktop"),
    ],
)
def test_browser_and_device_class(agent: str, browser: str, device: str) -> None:
    assert (parse_user_agent(agent).browser, device_class(agent)) == (browser, device)
