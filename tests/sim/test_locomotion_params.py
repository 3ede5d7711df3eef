"""The shipped controller parameters load; bad ones are refused with the key named."""

from pathlib import Path

import pytest

from sim.control.locomotion import LOCOMOTION_FILE, load_locomotion_params
from spinestudy.errors import SpineStudyError


def test_shipped_parameters_are_the_original_codes_values() -> None:
    params = load_locomotion_params()
    assert params.height_m == 0.22 and params.accel_mps2 == 0.5 and params.yaw_accel_radps2 == 1.0
    assert (params.mpc.horizon, params.mpc.dt_s, params.mpc.decay, params.mpc.mu) == (6, 0.08, 0.95, 0.5)
    weights = params.mpc.state_weights
    assert weights.position.as_tuple() == (1e5, 2e5, 3e5) and params.mpc.force_weights.as_tuple() == (0.1, 0.2, 0.1)
    assert weights.orientation.z == 1e4  # yaw: stronger than the original code's (docs/control.md)
    assert weights.q_x() == (
        1e5,
        2e5,
        3e5,
        5e2,
        1e3,
        1e3,
        1e4,
        2e4,
        1e4,
        40.0,
        40.0,
        40.0,
    )  # state order r, v, eta, omega
    assert params.swing.lift_m == (0.03, 0.05) and params.swing.clip_m == (0.055, 0.015)
    # inertia-shaped swing PD: every mode of the leg gets wn, zeta; wn dt and 2 zeta wn dt stay well below the
    # discrete limits (a 5 ms hold destabilises a mode once 2 zeta wn dt nears 2)
    assert 2 * params.swing_pd.damping_ratio * params.swing_pd.natural_frequency_radps * 0.005 < 1.0
    assert params.neutral_front_m == (0.114, 0.134) and params.neutral_rear_m == (0.174, 0.134)  # the original's
    assert params.mpc.fz_min_n > 0
    # the original code's swing PD, selectable: tau = 1.5 e + 0.02 (e / 5 ms - q') = 5.5 e - 0.02 q'
    assert params.swing_pd.law == "inertia"
    assert params.swing_pd.original.joint_gains() == pytest.approx((1.5 + 0.02 / 0.005, 0.02))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("damping_ratio = 0.8", "damping_ratio = -0.8"), "swing_pd.damping_ratio: Input should be greater than 0"),
        (
            ("natural_frequency_radps = 75.0", "natural_frequency_radps = 0.0"),
            "natural_frequency_radps: Input should be greater than 0",
        ),
        (("accel_mps2 = 0.5", "accel_mps2 = nan"), "accel_mps2: Input should be a finite number"),
        (("clip_m = [0.055, 0.015]", "clip_m = [0.055]"), "swing.clip_m: needs at least 2 values"),
        (("horizon = 6", "horizon = 0"), "mpc.horizon: Input should be greater than or equal to 1"),
        (("horizon = 6", "horizon = 6.0"), "mpc.horizon: Input should be a valid integer"),
        (("x = 0.1\ny = 0.2", "x = 0.1\n"), "missing key 'mpc.force_weights.y'"),
        (("velocity = { x = 5e2, ", "velocity = { "), "missing key 'mpc.state_weights.velocity.x'"),
        (("mu = 0.5", "mu = 0.5\nmue = 1.0"), "unknown key 'mpc.mue'"),
        (("leash_rad = 0.2", "# no leash"), "missing key 'leash_rad'"),
        (('law = "inertia"', 'law = "stiff"'), "swing_pd.law: Input should be 'inertia' or 'original'"),
        (("lead_s = 0.005", "lead_s = 0.0"), "swing_pd.original.lead_s: Input should be greater than 0"),
    ],
)
def test_bad_parameters_are_rejected(tmp_path: Path, edit: tuple[str, str], message: str) -> None:
    bad = tmp_path / "locomotion.toml"
    text = LOCOMOTION_FILE.read_text()
    assert edit[0] in text
    bad.write_text(text.replace(*edit, 1))
    with pytest.raises(SpineStudyError) as err:
        load_locomotion_params(bad)
    assert message in str(err.value)
