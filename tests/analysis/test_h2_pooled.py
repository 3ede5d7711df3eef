"""H2 pooled over the gaits: centred within gait, exact within-gait permutation p, CoT from the filmed runs."""

from __future__ import annotations

import json
import math
from itertools import permutations, product
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.analyse import analyse
from analysis.cot import cot_of_filmed_runs
from analysis.hypotheses import PooledEfficiency, PooledUntested, pooled_efficiency
from analysis.participants import simulate_responses
from contracts.manifest import Manifest, load_manifest
from contracts.preferences import Preferences
from spinestudy.study import load_study
from tests.analysis.study_data import STRATEGIES, TRUE_UTILITIES, make_clips, write_stimuli

GAITS = ("walk", "trot", "turn")


def _pooled(natural: np.ndarray, costs: np.ndarray) -> PooledEfficiency | PooledUntested:
    """No participant resamples needed for the point and the p-value: one copy of the point."""
    return pooled_efficiency(natural, natural[None], costs, GAITS[: natural.shape[0]], STRATEGIES[: natural.shape[1]])


def test_centring_removes_what_a_gait_shares() -> None:
    natural = np.array([[0.4, 0.1, -0.2, -0.5], [0.3, 0.2, 0.0, -0.1], [0.6, 0.0, -0.3, -0.4]])
    costs = np.array([[2.0, 2.2, 2.3, 2.9], [3.0, 3.5, 3.1, 3.6], [2.5, 2.6, 2.8, 2.7]])
    base = _pooled(natural, costs)
    shifted = _pooled(natural + np.array([[0.3], [-0.2], [0.0]]), costs + np.array([[5.0], [0.0], [-1.0]]))
    assert shifted.pearson_r == pytest.approx(base.pearson_r)
    assert shifted.p_one_sided == pytest.approx(base.p_one_sided)
    # by hand: centred walk naturalness (.45, .15, -.15, -.45) and -CoT (.35, .15, .05, -.55), etc.
    x = (natural - natural.mean(axis=1, keepdims=True)).ravel()
    y = (costs.mean(axis=1, keepdims=True) - costs).ravel()
    assert base.pearson_r == pytest.approx(x @ y / np.sqrt((x @ x) * (y @ y)))
    assert base.points == 12 and base.permutations == 24**3 and base.exact


def test_twelve_points_can_reach_significance_where_four_cannot() -> None:
    # naturalness and -CoT in the same order in every gait: only the identity reordering (1 of 13,824) is as extreme
    natural = np.array([[0.4, 0.1, -0.2, -0.5], [0.5, 0.3, 0.0, -0.2], [0.2, 0.1, -0.1, -0.6]])
    costs = np.array([[2.0, 2.2, 2.3, 2.9], [3.0, 3.1, 3.5, 3.6], [2.5, 2.6, 2.7, 2.8]])
    result = _pooled(natural, costs)
    assert result.p_one_sided == pytest.approx(1 / 13824)
    assert result.smallest_possible_p_one_sided == pytest.approx(1 / 13824)
    assert result.verdict == "supported"
    assert _pooled(natural, -costs).verdict == "not supported"


def test_permutation_p_matches_a_brute_force_count() -> None:
    natural = np.array([[0.3, -0.1, 0.2], [0.1, 0.4, -0.3]])
    costs = np.array([[2.1, 2.0, 2.6], [1.9, 2.5, 2.2]])
    result = _pooled(natural, costs)
    x = (natural - natural.mean(axis=1, keepdims=True)).ravel()

    def r(c: np.ndarray) -> float:
        y = (c.mean(axis=1, keepdims=True) - c).ravel()
        return float(x @ y / np.sqrt((x @ x) * (y @ y)))

    observed = r(costs)
    null = [r(np.array([costs[0][list(a)], costs[1][list(b)]])) for a, b in product(permutations(range(3)), repeat=2)]
    assert len(null) == math.factorial(3) ** 2
    assert result.pearson_r == pytest.approx(observed)
    assert result.p_one_sided == pytest.approx(np.mean(np.array(null) >= observed - 1e-12))
    assert result.p_two_sided == pytest.approx(np.mean(np.abs(null) >= abs(observed) - 1e-12))


def test_a_gait_without_enough_cot_is_left_out() -> None:
    natural = np.array([[0.4, 0.1, -0.2, -0.5], [0.3, 0.2, 0.0, -0.1]])
    costs = np.array([[2.0, 2.2, 2.3, 2.9], [np.nan, 3.5, np.nan, np.nan]])
    result = pooled_efficiency(natural, natural[None], costs, GAITS[:2], STRATEGIES)
    assert result.gaits == ["walk"] and result.points == 4 and result.permutations == 24


def test_no_spread_is_not_tested(manifest: Manifest) -> None:
    natural = np.array([[0.4, 0.1, -0.2, -0.5], [0.3, 0.2, 0.0, -0.1]])
    result = _pooled(natural, np.full((2, 4), 2.0))
    assert result.verdict == "not tested" and "does not vary" in result.note
    # every walk panel filmed from one run: one CoT for all, no correlation per gait either
    frame, _ = simulate_responses(manifest, Preferences(utilities=TRUE_UTILITIES), 12, np.random.default_rng(1))
    same = pd.DataFrame({"gait": "walk", "strategy": ["fixed", *STRATEGIES], "cot": 2.0})
    h2 = analyse(frame, manifest, load_study(Path("data/study.toml")), n_resamples=20, filmed_cot=same).hypotheses.H2
    assert "no rank correlation" in h2.per_gait["walk"].note and h2.verdict == "not tested"


def _meta(gait: str, strategy: str, cot: float | None, stable: bool = True) -> dict:
    return {
        "gait": gait,
        "strategy": strategy,
        "cmd_vx": 0.3,
        "cmd_wz": 0.0,
        "duration": 10.0,
        "dt_sim": 0.0025,
        "dt_control": 0.005,
        "stable": stable,
        "fall_time": None if stable else 3.0,
        "fall_reason": None if stable else "roll beyond 60°",
        "steady_start": 2.0,
        "mean_vx": 0.3,
        "mean_wz": 0.0,
        "cot": cot,
        "cot_legs": cot,
        "mass": 4.18,
        "friction": 1.0,
        "params": {},
        "digest": "x",
        "seed": 0,
        "version": "0",
        "git_revision": None,
        "wall_time_s": 1.0,
        "real_time_factor": 5.0,
        "rows": 10,
    }


def test_h2_reads_the_cot_of_the_filmed_runs_without_a_sweep(tmp_path: Path) -> None:
    """Every clip names its panels' runs; their meta.json CoT feeds H2 when no --cot sweep is given."""
    costs = {"fixed": 2.0, "time-opt": 2.1, "foot": 2.3, "stiffness": 2.6, "time-real": 3.4}
    clips = make_clips()
    for clip in clips:
        clip["runs"] = [f"runs/{clip['gait']}-{s}" for s in clip["panels"]]
    root = write_stimuli(tmp_path, clips)
    for gait in GAITS:
        for strategy, cot in costs.items():
            run = root / "runs" / f"{gait}-{strategy}"
            run.mkdir(parents=True)
            unstable = (gait, strategy) == ("turn", "time-real")
            (run / "meta.json").write_text(json.dumps(_meta(gait, strategy, None if unstable else cot, not unstable)))
    (root / "runs" / "trot-foot" / "meta.json").write_text("{broken")
    table, notes = cot_of_filmed_runs(root)
    assert table is not None
    by_cell = table.set_index(["gait", "strategy"])["cot"]
    assert by_cell[("walk", "foot")] == 2.3 and np.isnan(by_cell[("trot", "foot")])
    assert np.isnan(by_cell[("turn", "time-real")])
    assert any("trot/foot" in n for n in notes) and any("turn/time-real" in n and "fell" in n for n in notes)

    manifest = load_manifest(root)
    prefs = Preferences(utilities=TRUE_UTILITIES, noise=1.0)
    frame, _ = simulate_responses(manifest, prefs, 60, np.random.default_rng(3))
    h2 = analyse(frame, manifest, load_study(Path("data/study.toml")), n_resamples=100, filmed_cot=table).hypotheses.H2
    assert h2.cot_source == "the stimuli's filmed runs (their meta.json)"
    pooled = h2.pooled
    assert pooled.points == 4 + 3 + 3 and pooled.strategies["trot"] == ["stiffness", "time-real", "time-opt"]
    assert pooled.permutations == 24 * 6 * 6 and pooled.ci_low <= pooled.pearson_r <= pooled.ci_high
    assert set(h2.per_gait) == set(GAITS) and h2.per_gait["walk"].cot[0] == 2.0
    assert h2.verdict == pooled.verdict
    assert cot_of_filmed_runs(write_stimuli(tmp_path / "bare", make_clips())) == (None, [])


def test_without_any_cot_h2_is_not_tested(tmp_path: Path) -> None:
    manifest = load_manifest(write_stimuli(tmp_path, make_clips()))
    frame, _ = simulate_responses(manifest, Preferences(utilities=TRUE_UTILITIES), 12, np.random.default_rng(1))
    h2 = analyse(frame, manifest, load_study(Path("data/study.toml")), n_resamples=20).hypotheses.H2
    assert h2.verdict == "not tested" and "no CoT" in h2.note
