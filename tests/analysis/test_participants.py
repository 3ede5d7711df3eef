"""The simulated participants: Plackett-Luce choices, careless responders, the export they produce."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.participants import simulate_responses
from contracts.manifest import Clip, Manifest
from contracts.preferences import Preferences, choose_many, draw_choices, load_preferences, parse_preferences
from contracts.responses import RESPONSE_COLUMNS
from spinestudy.errors import SpineStudyError

N_DRAWS = 200_000


def _softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max())
    return e / e.sum()


@pytest.mark.parametrize("noise", [1.0, 2.0])
def test_most_natural_follows_luces_choice_rule(noise: float) -> None:
    # Gumbel-max: P(most = i) = exp(u_i / noise) / sum_j exp(u_j / noise)
    u = np.array([0.5, 0.0, -1.0])
    prefs = Preferences(utilities={"*": {}}, noise=noise, interact_agreement=1.0)
    most, least, interact = choose_many(
        np.tile(u, (N_DRAWS, 1)), prefs, np.zeros(N_DRAWS, bool), np.random.default_rng(0)
    )
    share = np.bincount(most, minlength=3) / N_DRAWS
    np.testing.assert_allclose(share, _softmax(u / noise), atol=0.005)
    # least natural is the top choice of the reversed PL: P(least = i) for the L panel is, by hand,
    # sum over rankings with L last: P(M first) P(R | {L,R}) + P(R first) P(M | {L,M})
    w = np.exp(u / noise)
    p_l_last = w[1] / w.sum() * w[2] / (w[0] + w[2]) + w[2] / w.sum() * w[1] / (w[0] + w[1])
    assert np.mean(least == 0) == pytest.approx(p_l_last, abs=0.005)
    assert np.all(most != least)
    assert np.array_equal(interact, most)


def test_position_bias_shifts_choices_like_a_utility() -> None:
    # equal strategies, +1 on the left panel: P(most = L) = e / (e + 2) = 0.5761
    prefs = Preferences(utilities={"*": {}}, position_bias=(1.0, 0.0, 0.0))
    most, _, _ = choose_many(np.zeros((N_DRAWS, 3)), prefs, np.zeros(N_DRAWS, bool), np.random.default_rng(1))
    assert np.mean(most == 0) == pytest.approx(np.e / (np.e + 2), abs=0.005)


def test_interact_agrees_with_most_natural_at_the_given_rate() -> None:
    prefs = Preferences(utilities={"*": {}}, interact_agreement=0.8)
    most, _, interact = choose_many(np.zeros((N_DRAWS, 3)), prefs, np.zeros(N_DRAWS, bool), np.random.default_rng(2))
    assert np.mean(interact == most) == pytest.approx(0.8, abs=0.005)


def test_careless_responders_click_one_panel_for_every_question() -> None:
    prefs = Preferences(utilities={"*": {}})
    n = 30_000
    careless = np.ones(n, bool)
    lining = np.where(np.arange(n) < n // 2, 2, -1)  # first half line up on R, the rest click at random
    most, least, interact = choose_many(np.zeros((n, 3)), prefs, careless, np.random.default_rng(3), lining=lining)
    assert np.array_equal(most, least) and np.array_equal(most, interact)
    assert np.all(most[: n // 2] == 2)
    np.testing.assert_allclose(np.bincount(most[n // 2 :], minlength=3) / (n // 2), 1 / 3, atol=0.015)


def test_draw_choices_names_panels_and_uses_the_gaits_utilities() -> None:
    clip = Clip("walk-b-c", "walk", "walk:b+c", 0, ("b", "a", "c"), Path("clips/walk-b-c.webm"), 10.0, 30, 10)
    prefs = Preferences(
        utilities={"*": {"a": 0.0, "b": 0.0, "c": 0.0}, "walk": {"a": 50.0}}, reason_share=1.0, interact_agreement=1.0
    )
    answer = draw_choices([clip], prefs, 1, np.random.default_rng(4)).answer(0, "walk-b-c")
    assert answer.most == "M" and answer.interact == "M"
    assert "the a one" in answer.reason
    careless = prefs.model_copy(update={"careless_share": 1.0, "careless_lining_share": 1.0})
    choices = draw_choices([clip], careless, 1, np.random.default_rng(4))
    liner = choices.answer(0, "walk-b-c")
    assert (liner.most, liner.least, liner.interact, liner.reason) == (choices.responders[0].lining_panel,) * 3 + ("",)


def test_simulated_export_follows_the_responses_contract(manifest: Manifest, prefs: Preferences) -> None:
    frame, truth = simulate_responses(manifest, prefs, 30, np.random.default_rng(5))
    assert tuple(frame.columns) == RESPONSE_COLUMNS
    assert len(frame) == 30 * 18 and frame["participant_id"].nunique() == 30
    # variants round-robin: 10 participants each, every one answering each clip of their variant once
    per_variant = frame.groupby("variant")["participant_id"].nunique()
    assert per_variant.tolist() == [10, 10, 10]
    clips = {c.clip_id: c for c in manifest.clips}
    assert all(clips[c].variant == v for c, v in zip(frame["clip_id"], frame["variant"], strict=True))
    assert frame.groupby("participant_id")["trial_index"].apply(sorted).map(list).eq([list(range(18))] * 30).all()
    # strategy columns name the strategy shown in the chosen panel
    for question in ("most_natural", "least_natural", "interact"):
        idx = frame[f"{question}_panel"].map("LMR".index)
        shown = [p.split("|")[k] for p, k in zip(frame["panels"], idx, strict=True)]
        assert shown == frame[f"{question}_strategy"].tolist()
    # each participant's trials follow one another in time
    times = frame.assign(start=pd.to_datetime(frame["started_at"]), end=pd.to_datetime(frame["answered_at"]))
    assert (times["end"] - times["start"]).dt.total_seconds().min() >= 10.0
    previous_end = times.groupby("participant_id")["end"].shift()
    assert (times["start"][previous_end.notna()] >= previous_end.dropna()).all()
    attentive = frame["participant_id"].isin(truth.loc[~truth["careless"], "participant_id"])
    assert (frame.loc[attentive, "most_natural_panel"] != frame.loc[attentive, "least_natural_panel"]).all()


PREFS_TOML = """
[participants]
noise = 0.5
position_bias = [0.1, 0.0, -0.1]
careless_share = 0.05

[utilities]
fixed = 0.0
foot = 0.5

[utilities.trot]
foot = -0.2
"""


def test_preferences_file_gives_defaults_and_per_gait_overrides(tmp_path: Path) -> None:
    path = tmp_path / "prefs.toml"
    path.write_text(PREFS_TOML, encoding="utf-8")
    prefs = load_preferences(path)
    assert prefs.utility("walk", "foot") == 0.5
    assert prefs.utility("trot", "foot") == -0.2
    assert prefs.utility("trot", "fixed") == 0.0
    assert prefs.pl_utility("trot", "foot", "fixed") == pytest.approx(-0.4)  # -0.2 / noise 0.5
    assert prefs.position_bias == (0.1, 0.0, -0.1) and prefs.careless_share == 0.05
    with pytest.raises(SpineStudyError, match="no utility for strategy 'stiffness' in gait 'walk'"):
        prefs.check_covers(["walk"], ["fixed", "stiffness"])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[participants]\nnoise = 0\n[utilities]\na = 1", "p.toml: participants.noise: Input should be greater than 0"),
        ("[participants]\nnoize = 1\n[utilities]\na = 1", "unknown key 'participants.noize'"),
        ("[participants]\nposition_bias = [1, 2]\n[utilities]\na = 1", "position_bias: needs at least 3 values"),
        (
            "[participants]\ncareless_share = 1.5\n[utilities]\na = 1",
            "careless_share: Input should be less than or equal to 1",
        ),
        ("[participants]\nnoise = '1'\n[utilities]\na = 1", "participants.noise: Input should be a valid number"),
        ("[utilities]\na = 'high'", "utilities: a must be a number, got 'high'"),
        ("[utilities.walk]\na = true", "utilities: walk.a must be a number, got True"),
        ("[participants]\nnoise = 1", "missing key 'utilities'"),
        ("[utilities]\n", "utilities: Dictionary should have at least 1 item"),
        ("[prefs]\n[utilities]\na = 1", "unknown key 'prefs'"),
    ],
)
def test_bad_preferences_are_refused_with_the_field_named(text: str, message: str) -> None:
    with pytest.raises(SpineStudyError, match=message):
        parse_preferences(tomllib.loads(text), "p.toml")


def test_missing_or_broken_preferences_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SpineStudyError, match=r"cannot read preferences file .*nope\.toml"):
        load_preferences(tmp_path / "nope.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[utilities\n", encoding="utf-8")
    with pytest.raises(SpineStudyError, match=r"broken\.toml is not valid TOML"):
        load_preferences(broken)


def test_simulation_refuses_preferences_that_miss_a_shown_strategy(manifest: Manifest) -> None:
    prefs = Preferences(utilities={"*": {"fixed": 0.0, "foot": 1.0}})
    with pytest.raises(SpineStudyError, match="no utility for strategy"):
        simulate_responses(manifest, prefs, 3, np.random.default_rng(6))
