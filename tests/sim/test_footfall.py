"""Footfall statistics on contact sequences built by hand."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from sim.control.gait import load_gait
from sim.runs.footfall import analyse_footfall, commanded_pattern, debounce
from spinestudy.cli import cli

SAMPLES_PER_CYCLE = 80  # 0.4 s walk cycle at 200 Hz


def walk_log(cycles: int, jitter: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Phase and contacts of a walk with duty 0.75; each touchdown is ±jitter cycles late, alternately."""
    gait = load_gait("walk")
    u = np.arange(cycles * SAMPLES_PER_CYCLE) / SAMPLES_PER_CYCLE  # time in cycles
    contacts = np.zeros((len(u), 4), dtype=bool)
    for leg, psi in enumerate(gait.offsets):
        for k in range(-1, cycles + 1):
            start = k + (1.0 - psi) % 1.0 + (jitter if k % 2 == 0 else -jitter)
            contacts[:, leg] |= (u >= start) & (u < start + 0.75)
    return np.mod(u, 1.0), contacts


def test_perfect_walk_matches_the_commanded_pattern() -> None:
    phase, contacts = walk_log(10)
    ff = analyse_footfall(phase, contacts)
    assert ff.cycles == 8  # whole cycles between the first and last clock wrap
    np.testing.assert_allclose(ff.duty, 0.75)
    assert ff.touchdown_order() == ("fl", "rl", "fr", "rr") == load_gait("walk").touchdown_order()
    np.testing.assert_allclose(ff.touchdown_phase_mean, [0.0, 0.5, 0.25, 0.75], atol=1e-9)
    np.testing.assert_allclose(ff.touchdown_phase_std, 0.0, atol=1e-6)
    mismatch = np.abs(ff.stance_fraction - commanded_pattern(load_gait("walk"), 0.3))
    assert mismatch.mean() < 0.02  # only the edge bins the 200 Hz samples do not reach differ
    assert ff.stance_fraction[0, :70].min() == 1.0 and ff.stance_fraction[0, 80:98].max() == 0.0


def test_touchdown_spread_by_hand() -> None:
    # touchdowns at ±0.025 cycles: R = cos(2π·0.025), std = sqrt(-2 ln R) / 2π
    phase, contacts = walk_log(12, jitter=0.025)
    ff = analyse_footfall(phase, contacts, min_samples=1)
    expected = math.sqrt(-2 * math.log(math.cos(2 * math.pi * 0.025))) / (2 * math.pi)
    np.testing.assert_allclose(ff.touchdown_phase_std, expected, rtol=0.03)


def test_trot_duty_and_order() -> None:
    gait = load_gait("trot")
    n = 60
    phase = np.tile(np.arange(n) / n, 8)
    contacts = np.mod(phase[:, None] + np.array(gait.offsets)[None, :], 1.0) < 0.6
    ff = analyse_footfall(phase, contacts)
    np.testing.assert_allclose(ff.duty, 0.6)
    assert ff.touchdown_order() == ("fl", "rr", "fr", "rl") == gait.touchdown_order()
    early = contacts.copy()
    early[:, 3] = np.roll(contacts[:, 3], -1)  # RR lands one sample before FL: still the same beat
    assert analyse_footfall(phase, early).touchdown_order() == ("fl", "rr", "fr", "rl")


def test_flicker_is_not_a_step() -> None:
    flags = np.array([1, 1, 1, 0, 1, 1, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1, 1], dtype=bool)
    np.testing.assert_array_equal(debounce(flags, 3), [1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1])
    phase, contacts = walk_log(6)
    contacts[100, 0] = not contacts[100, 0]  # one-sample glitch on FL
    contacts[130, 1] = not contacts[130, 1]
    ff = analyse_footfall(phase, contacts)
    assert [len(td) for td in ff.touchdown_phases] == [
        len(td) for td in analyse_footfall(*walk_log(6)).touchdown_phases
    ]


def test_figures_have_both_panels() -> None:
    from sim.plots.hildebrand import consistency_figure, hildebrand_figure  # matplotlib only for this test

    phase, contacts = walk_log(6)
    ff = analyse_footfall(phase, contacts)
    fig = hildebrand_figure(ff, commanded_pattern(load_gait("walk"), 0.3), "walk 0.3")
    assert [ax.get_title() for ax in fig.axes][1] == "commanded"
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == ["FL", "FR", "RL", "RR"]
    assert len(consistency_figure(ff, "walk 0.3").axes) == 2


def test_plots_of_a_stand_run_are_refused_before_simulating(tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = CliRunner().invoke(cli, ["simulate", "--gait", "stand", "--duration", "1", "--plots", "--out", str(out)])
    assert result.exit_code != 0 and "give a walking gait, not stand" in result.output
    assert not out.exists()


def test_a_partner_landing_just_before_fl_shares_its_beat() -> None:
    from sim.runs.footfall import Footfall

    # RR lands 0.027 cycle before FL, RL 0.012 before FR: within the 0.05 tolerance of each other
    footfall = Footfall(np.zeros(4), np.zeros((4, 100)), (), np.array([0.03, 0.518, 0.506, 0.003]), np.zeros(4), 8)
    assert footfall.touchdown_order() == ("fl", "rr", "fr", "rl")
