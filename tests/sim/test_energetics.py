"""The energetics on real DART runs: no low-speed chatter, per-step energy, limits, slip, the original arm.

Short runs (4 s: ramp, 1 s settling, a steady window of 2.4 s or more), made once per session.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim.control.model import ACTUATED, LEGS, load_robot
from sim.defaults import STRATEGY_NAMES
from sim.runs.run import RunConfig, simulate
from sim.runs.runlog import read_run
from spinestudy.constants import GRAVITY_MPS2

pytestmark = pytest.mark.slow
DURATION_S = 4.0
KNEES = [j for j in ACTUATED if j.endswith("_knee")]
PAPER_SPEEDS = {"walk": 0.3, "trot": 0.6}
SPINE_STRATEGIES = [s for s in STRATEGY_NAMES if s != "fixed"]


@pytest.fixture(scope="session")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    """meta.json of each run, keyed by a short name."""
    root = tmp_path_factory.mktemp("energetics")
    configs = {
        "walk-0.1": RunConfig.create(gait="walk", cmd_vx=0.1, duration=DURATION_S),
        "walk-0.3": RunConfig.create(gait="walk", cmd_vx=0.3, duration=DURATION_S),
        "trot-0.6": RunConfig.create(gait="trot", cmd_vx=0.6, duration=DURATION_S),
        "walk-0.3-original": RunConfig.create(gait="walk", cmd_vx=0.3, duration=DURATION_S, arm="original"),
        **{
            f"{gait}-{vx}-{strategy}": RunConfig.create(gait=gait, strategy=strategy, cmd_vx=vx, duration=DURATION_S)
            for gait, vx in PAPER_SPEEDS.items()
            for strategy in SPINE_STRATEGIES
        },
    }
    for name, config in configs.items():
        simulate(config, root / name)
    return {name: {**json.loads((root / name / "meta.json").read_text()), "dir": root / name} for name in configs}


def test_a_slow_walk_does_not_chatter(runs: dict[str, dict]) -> None:
    """Before the inertia-shaped swing PD, walk 0.1 drew 48 W per physics step (80 W in the 5 ms log) against
    22 W at 0.3 m/s, its knees at the 46.9 rad/s velocity limit in every swing (docs/control.md)."""
    slow, normal = runs["walk-0.1"], runs["walk-0.3"]
    limit = load_robot().velocity_limits[ACTUATED.index("fl_knee")]
    for knee in KNEES:
        assert slow["joint_limits"][knee]["peak_velocity"] < 0.6 * limit
        assert slow["joint_limits"][knee]["velocity"] == 0.0
    assert 0.4 * normal["mean_power_w"] < slow["mean_power_w"] <= normal["mean_power_w"]


def test_power_and_cot_come_from_the_physics_steps(runs: dict[str, dict]) -> None:
    meta = runs["walk-0.3"]
    log = read_run(meta["dir"]).timeseries
    window = log[log.t >= meta["steady_start"]]
    # each log row holds the mean over its two physics steps, so the log's mean is the per-step integral
    assert window.power_total.mean() == pytest.approx(meta["mean_power_w"], rel=1e-9)
    assert meta["energy_j"] == pytest.approx(meta["mean_power_w"] * len(window) * 0.005, rel=1e-9)
    assert meta["cot"] == pytest.approx(meta["mean_power_w"] / (meta["mass"] * GRAVITY_MPS2 * 0.3), rel=1e-12)
    assert meta["mean_power_spine_w"] == 0.0 and meta["cot_legs"] == meta["cot"]
    assert set(meta["joint_limits"]) == set(ACTUATED)
    assert all(
        0.0 <= share["torque"] <= 1.0 and 0.0 <= share["velocity"] <= 1.0 for share in meta["joint_limits"].values()
    )


@pytest.mark.parametrize("gait, strategy", [(gait, strategy) for gait in PAPER_SPEEDS for strategy in STRATEGY_NAMES])
def test_stance_feet_hold_their_ground(runs: dict[str, dict], gait: str, strategy: str) -> None:
    """At the paper's speeds no foot slides faster than 50 mm/s in more than 5 % of its contact steps, with
    every strategy (on main before the energetics issue: 25-27 % for the front feet in the fixed walk; the
    real-dog trot's front feet 6-9 % until the swing legs carried the trunk's acceleration, docs/control.md)."""
    name = f"{gait}-{PAPER_SPEEDS[gait]}" + ("" if strategy == "fixed" else f"-{strategy}")
    slip = runs[name]["foot_slip"]
    assert set(slip) == set(LEGS)
    assert all(share <= 0.05 for share in slip.values()), slip


def test_the_original_arm_averages_from_the_start(runs: dict[str, dict]) -> None:
    meta, corrected = runs["walk-0.3-original"], runs["walk-0.3"]
    assert meta["arm"] == "original" and meta["cot_window_start"] == 0.0
    assert corrected["arm"] == "none" and corrected["cot_window_start"] == corrected["steady_start"] > 1.0
    log = read_run(meta["dir"]).timeseries
    assert meta["cot"] == pytest.approx(log.power_total.mean() / (meta["mass"] * GRAVITY_MPS2 * 0.3), rel=1e-9)


def test_a_run_that_falls_says_so(tmp_path: Path) -> None:
    config = RunConfig.create(gait="walk", cmd_vx=0.3, duration=2.0)
    params = json.loads(json.dumps(config.params))
    params["locomotion"]["mpc"]["fz_max_factor"] = 0.05  # the stance legs cannot carry the weight
    summary = simulate(RunConfig.create(gait="walk", cmd_vx=0.3, duration=2.0, params=params), tmp_path / "fell")
    meta = json.loads((tmp_path / "fell" / "meta.json").read_text())
    assert not summary.stable and summary.unstable_reason == meta["unstable_reason"] == "fell"
    assert meta["fall_reason"] == meta["unstable_detail"] and meta["cot"] is None
