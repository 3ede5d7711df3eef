"""Gait table, phase offsets and the contact schedule, against the paper's numbers."""

from pathlib import Path

import numpy as np
import pytest

from sim.control.gait import (
    GAITS_FILE,
    GaitSpec,
    PhaseClock,
    gait_presets,
    gait_table,
    leg_phases,
    load_gait,
    load_gaits,
    parse_gait,
    planned_stance,
)
from spinestudy.errors import SpineStudyError
from tests.sim.reference_impl import contact_schedule


def _trot(preset: str) -> GaitSpec:
    return parse_gait("trot", gait_table("trot", preset), "test")


def test_shipped_gaits_are_the_paper_table() -> None:
    gaits = load_gaits()
    assert set(gaits) == {"walk", "trot", "turn"}
    walk, trot = gaits["walk"], _trot("paper-table")
    assert (walk.stance_s, walk.swing_s, walk.offsets) == (0.3, 0.1, (0.0, 0.5, 0.75, 0.25))
    assert (trot.stance_s, trot.swing_s, trot.offsets) == (0.2, 0.1, (0.0, 0.5, 0.5, 0.0))
    assert gaits["turn"].offsets == walk.offsets and gaits["turn"].cycle_at(0.3) == walk.cycle_at(0.3)
    assert walk.duty_at(0.3) == pytest.approx(0.75)
    assert trot.duty_at(0.0) == pytest.approx(2 / 3)


def test_trot_timing_presets_and_the_default() -> None:
    # the default is the original code's timing, which produced the paper's figures (docs/control.md)
    assert gait_presets("trot") == ("original-code", "paper-table") and gait_presets("walk") == ()
    assert gait_table("trot") == gait_table("trot", "original-code") != gait_table("trot", "paper-table")
    code = load_gait("trot")
    # swing ratio 0.52: 0.2 * 0.52 / 0.48 = 0.21667 s at rest, duty 0.48 at every speed
    assert code.swing_at(0.0) == pytest.approx(0.2 * 0.52 / 0.48) == pytest.approx(0.21667, abs=1e-5)
    assert code.duty_at(0.0) == pytest.approx(0.48) and code.duty_at(1.2) == pytest.approx(0.48)
    # at 0.6 m/s the stance is capped to 0.11 / 0.6 = 0.18333 s and the swing follows: 0.19861 s
    assert (code.stance_at(0.6), code.swing_at(0.6)) == (
        pytest.approx(0.18333, abs=1e-5),
        pytest.approx(0.19861, abs=1e-5),
    )
    table = _trot("paper-table")
    assert table.swing_at(0.6) == 0.1 and table.cycle_at(0.6) == pytest.approx(0.11 / 0.6 + 0.1)
    with pytest.raises(SpineStudyError, match="unknown timing preset 'gallop'; presets: original-code, paper-table"):
        gait_table("trot", "gallop")
    with pytest.raises(SpineStudyError, match="unknown timing preset 'paper-table'; presets: none"):
        gait_table("walk", "paper-table")


def test_stance_is_capped_by_the_stride_at_speed() -> None:
    trot = _trot("paper-table")
    assert trot.stance_at(0.5) == pytest.approx(0.2)  # 0.11 / 0.5 = 0.22 > 0.2: table value
    assert trot.stance_at(0.6) == pytest.approx(0.11 / 0.6)
    assert trot.duty_at(1.1) == pytest.approx(0.1 / 0.2)


def test_leg_phases_and_stance_follow_the_offsets() -> None:
    walk = load_gait("walk")
    # at phi = 0.3: FL 0.3, FR 0.8, RL 0.05, RR 0.55; duty 0.75 -> FR swings
    np.testing.assert_allclose(leg_phases(0.3, walk), [0.3, 0.8, 0.05, 0.55])
    assert planned_stance(0.3, walk, 0.3).tolist() == [True, False, True, True]
    assert walk.touchdown_order() == ("fl", "rl", "fr", "rr")
    assert set(load_gait("trot").touchdown_order()[:2]) == {"fl", "rr"}


def test_phase_clock_is_a_sawtooth_of_the_cycle() -> None:
    clock = PhaseClock(load_gait("walk"))
    phis = [clock.advance(0.005, 0.3) for _ in range(100)]  # 0.5 s = 1.25 cycles of 0.4 s
    assert phis[39] == pytest.approx(0.5)  # 0.2 s
    assert phis[-1] == pytest.approx(0.25)
    assert all(0.0 <= p < 1.0 for p in phis)


def test_contact_schedule_samples_interval_middles() -> None:
    trot = _trot("paper-table")  # cycle 0.3 s at rest, duty 2/3
    schedule = contact_schedule(0.0, trot, 0.0, 6, 0.08)
    # step k >= 1 samples t = (k + 0.5) 0.08: phases 0.4, 0.667, 0.933, 0.2, 0.467 for FL
    assert schedule[:, 0].tolist() == [True, True, False, False, True, True]
    # FR half a cycle on: phases 0.5, 0.9, 0.167, 0.433, 0.7, 0.967
    assert schedule[:, 1].tolist() == [True, False, True, True, False, False]
    assert (schedule[:, 0] == schedule[:, 3]).all() and (schedule[:, 1] == schedule[:, 2]).all()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("swing_s = 0.1", "swing_s = nan"), "swing_s: Input should be a finite number"),
        (("swing_ratio = 0.52", "swing_ratio = 1.5"), "swing_ratio: Input should be less than 1"),
        (("swing_ratio = 0.52", "swing_ratio = 0.52\nswing_s = 0.2"), "give exactly one of swing_s and swing_ratio"),
        (('preset = "original-code"', 'preset = "fast"'), "unknown timing preset 'fast'"),
        (
            ("swing_ratio = 0.52", "offsets = { fl = 0.0, fr = 0.5, rl = 0.5, rr = 0.0 }"),
            "unknown key 'presets.original-code.offsets'",
        ),
        (("stance_s = 0.2", "stance_s = -0.2"), "stance_s: Input should be greater than 0"),
        (("rr = 0.0 }", "rr = 1.5 }"), "offsets.rr: Input should be less than 1"),
        (("max_stride_m = 0.11\n", "stride = 1\n"), "unknown key 'stride'"),
    ],
)
def test_bad_gait_file_is_rejected(tmp_path: Path, edit: tuple[str, str], message: str) -> None:
    from sim.control.gait import GAITS_FILE

    text = GAITS_FILE.read_text()
    bad = tmp_path / "gaits.toml"
    assert edit[0] in text.split("[trot]")[1].split("[turn]")[0]
    bad.write_text(_in_trot(text, edit))
    with pytest.raises(SpineStudyError) as err:
        load_gaits(bad)
    assert message in str(err.value)


def _in_trot(text: str, edit: tuple[str, str]) -> str:
    head, trot = text.split("[trot]")
    trot, tail = trot.split("[turn]")
    return head + "[trot]" + trot.replace(*edit, 1) + "[turn]" + tail


def test_unknown_gait_lists_the_valid_ones() -> None:
    with pytest.raises(SpineStudyError, match="unknown gait 'gallop'; valid gaits: trot, turn, walk"):
        load_gait("gallop")


def test_missing_or_broken_gait_file_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SpineStudyError, match="cannot read gaits file"):
        load_gaits(tmp_path / "nope.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[walk\nstance_s = 0.3")
    with pytest.raises(SpineStudyError, match="is not valid TOML"):
        load_gaits(broken)


def test_each_gait_has_the_papers_default_command_which_runs_do_not_hash() -> None:
    from sim.control.gait import gait_table
    from sim.runs.run import default_command

    assert {name: spec.command for name, spec in load_gaits().items()} == {
        "walk": (0.3, 0.0),
        "trot": (0.6, 0.0),
        "turn": (0.3, -0.5),
    }
    assert default_command("turn") == (0.3, -0.5) and default_command("stand") == (0.0, 0.0)
    assert "command" not in gait_table("walk")
    with pytest.raises(SpineStudyError, match="unknown gait 'gallop'; valid gaits: stand, limp, trot, turn, walk"):
        default_command("gallop")


@pytest.mark.parametrize(
    ("command", "message"),
    [
        ("{ vx = 0.6 }", "missing key 'command.wz'"),
        ('{ vx = "fast", wz = 0.0 }', "command.vx: Input should be a valid number"),
    ],
)
def test_bad_default_command_is_rejected(tmp_path: Path, command: str, message: str) -> None:
    bad = tmp_path / "gaits.toml"
    bad.write_text(_in_trot(GAITS_FILE.read_text(), ("{ vx = 0.6, wz = 0.0 }", command)))
    with pytest.raises(SpineStudyError) as err:
        load_gaits(bad)
    assert message in str(err.value)
