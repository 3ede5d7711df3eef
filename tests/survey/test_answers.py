"""Answer validation and the most == least policy, without web or database."""

import pytest

from survey_app.answers import Rejected, check_most_least, parse_answer
from survey_app.device import browser_family, device_class

GOOD = {"clip_id": "walk-a-b-v0", "idempotency_key": "k" * 32, "most_natural": "L", "least_natural": "R", "interact": "M"}


def test_a_good_answer_parses_and_strips_the_reason() -> None:
    answer = parse_answer({**GOOD, "reason": "  smooth  "}, 1000)
    assert (answer.most_natural, answer.least_natural, answer.interact, answer.reason) == ("L", "R", "M", "smooth")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"most_natural": "X"}, "most_natural must be one of L, M, R"),
        ({"interact": None}, "interact must be one of L, M, R"),
        ({"least_natural": "l"}, "least_natural must be one of L, M, R"),
        ({"idempotency_key": "short"}, "idempotency_key must be"),
        ({"clip_id": ""}, "clip_id is missing"),
        ({"reason": "x" * 1001}, "the reason is 1001 characters long; at most 1000"),
        ({"reason": 5}, "reason must be text"),
        ({"confirm_same": "yes"}, "confirm_same must be true or false"),
    ],
)
def test_bad_answers_are_refused_with_the_field_named(change: dict, message: str) -> None:
    with pytest.raises(Rejected, match=message) as err:
        parse_answer({**GOOD, **change}, 1000)
    assert err.value.kind == "invalid"


def test_not_an_object_is_refused() -> None:
    with pytest.raises(Rejected, match="JSON object"):
        parse_answer(["L", "R"], 1000)


def test_most_least_policies() -> None:
    same = parse_answer({**GOOD, "least_natural": "L"}, 1000)
    confirmed = parse_answer({**GOOD, "least_natural": "L", "confirm_same": True}, 1000)
    with pytest.raises(Rejected) as err:
        check_most_least(confirmed, "block")
    assert err.value.kind == "invalid"
    with pytest.raises(Rejected) as err:
        check_most_least(same, "warn")
    assert err.value.kind == "confirm"
    assert check_most_least(confirmed, "warn") is True
    assert check_most_least(same, "allow") is False
    assert check_most_least(parse_answer(GOOD, 1000), "block") is False


@pytest.mark.parametrize(
    ("agent", "browser", "device"),
    [
        ("Mozilla/5.0 (X11; Linux x86_64) AppleWebKit/537.36 (KHTML, like Gecko) Chrome/130.0.0.0 Safari/537.36", "chrome", "desktop"),
        ("Mozilla/5.0 (Windows NT 10.0; Win64; x64; rv:133.0) Gecko/20100101 Firefox/133.0", "firefox", "desktop"),
        ("Mozilla/5.0 (iPhone; CPU iPhone OS 17_0 like Mac OS X) AppleWebKit/605.1.15 (KHTML, like Gecko) Version/17.0 Mobile/15E148 Safari/604.1", "safari", "mobile"),
        ("Mozilla/5.0 (Linux; Android 14; SM-X710) AppleWebKit/537.36 (KHTML, like Gecko) Chrome/130.0 Safari/537.36", "chrome", "tablet"),
        ("Mozilla/5.0 (Windows NT 10.0) AppleWebKit/537.36 (KHTML, like Gecko) Chrome/130.0 Safari/537.36 Edg/130.0", "edge", "desktop"),
        ("curl/8.0", "other", "desktop"),
    ],
)
def test_browser_and_device_class(agent: str, browser: str, device: str) -> None:
    assert (browser_family(agent), device_class(agent)) == (browser, device)
