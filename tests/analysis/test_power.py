"""`spinestudy power`: simulated studies of the project's participants, analysed by the project's naturalness CI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from analysis.participants import expected_scores, simulate_responses
from analysis.power import Effect, _crossing, _grid, detection_power, power_curve, with_effect
from contracts.manifest import Manifest
from contracts.preferences import Preferences, load_preferences
from spinestudy.cli import cli
from spinestudy.study import Study, load_study

STUDY = "data/study.toml"


@pytest.fixture(scope="module")
def study() -> Study:
    return load_study(Path(STUDY))


@pytest.fixture(scope="module")
def prefs() -> Preferences:
    return load_preferences(Path("data/preferences.toml"))


@pytest.mark.parametrize(("gait", "delta"), [("walk", 0.25), ("trot", -0.1), ("all", 0.15)])
def test_the_effect_is_placed_exactly(
    manifest: Manifest, study: Study, prefs: Preferences, gait: str, delta: float
) -> None:
    moved = with_effect(manifest, study, prefs, Effect(gait, "foot", delta))
    expected = expected_scores(manifest, moved, study.strategies, list(study.gaits))["naturalness"].mean(axis=0)
    row = [*study.gaits, "all"].index(gait)
    assert expected[row, 1 + study.strategies.index("foot")] == pytest.approx(delta, abs=1e-9)
    other = expected_scores(manifest, prefs, study.strategies, list(study.gaits))["naturalness"].mean(axis=0)
    stiffness = 1 + study.strategies.index("stiffness")
    if gait != "all":  # the other gaits and strategies keep their preferences
        untouched = [i for i, g in enumerate(study.gaits) if g != gait]
        np.testing.assert_allclose(expected[untouched, stiffness], other[untouched, stiffness], atol=0.02)


def test_no_effect_is_found_about_five_percent_of_the_time(
    manifest: Manifest, study: Study, prefs: Preferences
) -> None:
    """Δ = 0: the detection rate is the CI's false-positive rate, nominally 5 %."""
    null = with_effect(manifest, study, prefs, Effect("walk", "foot", 0.0))
    rate = detection_power(manifest, study, null, 30, 400, 200, np.random.default_rng(1))
    walk_foot = rate[0, 1 + study.strategies.index("foot")]
    assert 0.02 <= walk_foot <= 0.085  # 400 studies: 5 % ± 2.2 % is two standard errors either way


def test_power_grows_with_participants_and_effect(manifest: Manifest, study: Study, prefs: Preferences) -> None:
    rng = np.random.default_rng(2)
    cell = (0, 1 + study.strategies.index("foot"))
    small = with_effect(manifest, study, prefs, Effect("walk", "foot", 0.2))
    large = with_effect(manifest, study, prefs, Effect("walk", "foot", 0.4))
    p_small = [detection_power(manifest, study, small, n, 100, 200, rng)[cell] for n in (12, 48)]
    p_large = detection_power(manifest, study, large, 12, 100, 200, rng)[cell]
    assert p_small[0] < p_small[1] and p_small[0] < p_large
    # the normal approximation for a mean of participant scores (SD about 0.55 for 3 trials) puts 48 near 70-80 %
    assert 0.55 <= p_small[1] <= 0.95


def test_grid_and_crossing() -> None:
    assert _grid(3, 100) == [6, 9, 12, 18, 27, 42, 63, 96, 100]
    assert _crossing([10, 20, 40], [0.3, 0.7, 0.9]) == 30  # 20 + (0.8 - 0.7) / 0.2 x 20
    assert _crossing([10, 20], [0.85, 0.9]) == 10 and _crossing([10, 20], [0.1, 0.5]) is None


def _power(*args: str) -> object:
    return CliRunner().invoke(cli, ["power", *args])


def test_power_from_a_preferences_file(stimuli: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = _power(
        "--preferences",
        "data/preferences.toml",
        "--stimuli",
        str(stimuli),
        "--study",
        STUDY,
        "--delta",
        "0.4",
        "--gait",
        "all",
        "--strategy",
        "foot",
        "--studies",
        "40",
        "--resamples",
        "100",
        "--max-participants",
        "60",
        "--out",
        str(out),
    )
    assert result.exit_code == 0, result.output
    assert {p.name for p in out.iterdir()} == {"power.csv", "power.png", "power.json"}
    table = pd.read_csv(out / "power.csv")
    assert (table["participants"] % 3 == 0).all() and table["power"].between(0, 1).all()
    summary = json.loads((out / "power.json").read_text())
    effect = summary["effects"][0]
    assert effect["gait"] == "all" and effect["delta"] == 0.4 and summary["excluded_share"] == 0.05
    assert effect["recruit"] == int(np.ceil(effect["analysed_participants_needed"] / 0.95))
    assert f"80% power at {effect['analysed_participants_needed']} analysed participants" in result.output
    assert (out / "power.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_power_from_a_pilot_export(manifest: Manifest, stimuli: Path, tmp_path: Path) -> None:
    """A pilot of 30 with 10 % careless: its fitted utilities price every cell, its exclusion rate sets recruiting."""
    truth = Preferences(
        utilities={"*": {"fixed": 0.0, "foot": 0.8, "stiffness": -0.4, "time-real": -0.8, "time-opt": 0.5}},
        careless_share=0.1,
    )
    frame, people = simulate_responses(manifest, truth, 30, np.random.default_rng(9))
    pilot = tmp_path / "pilot.csv"
    frame.to_csv(pilot, index=False)
    result = _power(
        "--responses",
        str(pilot),
        "--stimuli",
        str(stimuli),
        "--study",
        STUDY,
        "--delta",
        "0.5",
        "--studies",
        "40",
        "--resamples",
        "100",
        "--max-participants",
        "40",
        "--out",
        str(tmp_path / "o"),
    )
    assert result.exit_code == 0, result.output
    assert "fitted to the pilot" in result.output
    summary = json.loads((tmp_path / "o" / "power.json").read_text())
    assert people["careless"].sum() > 0
    assert summary["excluded_share"] == pytest.approx(people["careless"].mean())  # the careless are the excluded


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--delta", "0.2"], "give exactly one of --preferences FILE or --responses FILE"),
        (["--preferences", "data/preferences.toml", "--delta", "1.0"], "--delta must lie strictly between -1 and 1"),
        (["--preferences", "data/preferences.toml", "--delta", "0.2", "--gait", "gallop"], "unknown gait 'gallop'"),
        (["--preferences", "data/preferences.toml", "--delta", "0.2", "--strategy", "wolf"], "unknown strategy 'wolf'"),
        (["--preferences", "{tmp}/none.toml", "--delta", "0.2"], "cannot read preferences file"),
        (["--responses", "{tmp}/pilot.csv", "--delta", "0.2"], "is not estimable"),
    ],
)
def test_bad_power_requests_are_one_line_errors(
    manifest: Manifest, stimuli: Path, tmp_path: Path, args: list[str], message: str
) -> None:
    certain = {"fixed": 0.0, "foot": 60.0, "stiffness": 45.0, "time-real": 30.0, "time-opt": 15.0}
    frame, _ = simulate_responses(manifest, Preferences(utilities={"*": certain}), 1, np.random.default_rng(0))
    frame.to_csv(tmp_path / "pilot.csv", index=False)  # one participant who always ranks alike: no finite utility
    filled = [a.format(tmp=tmp_path) for a in args]
    result = _power(*filled, "--stimuli", str(stimuli), "--study", STUDY, "--out", str(tmp_path / "out"))
    assert result.exit_code != 0
    assert message in result.output, result.output
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_the_answer_is_within_3_percent_of_a_design_point_simulated_here(
    manifest: Manifest, study: Study, prefs: Preferences
) -> None:
    """The design point by brute force: 2500 studies at every sixth size from 48 to 84, power against size fitted
    by a straight line (over ±30 % the curve is close to straight), solved for 80 %. The refined answer of
    `power_curve` (200 studies per grid point, as the command's default) lies within 3 % of it."""
    effect = Effect("walk", "stiffness", 0.2)
    curve = power_curve(manifest, study, prefs, effect, 200, 200, 1000, 0.0, np.random.default_rng(11))
    simulated = with_effect(manifest, study, prefs, effect)
    cell = ((*study.gaits, "all").index("walk"), (study.baseline, *study.strategies).index("stiffness"))
    rng = np.random.default_rng(12)
    sizes = np.arange(48, 85, 6)
    power = np.array(
        [detection_power(manifest, study, simulated, int(n), 2500, 200, rng, cell=cell)[cell] for n in sizes]
    )
    slope, intercept = np.polyfit(sizes, power, 1)
    design = (0.8 - intercept) / slope
    assert curve.needed is not None and abs(curve.needed - design) <= 0.03 * design, (curve.needed, design)
