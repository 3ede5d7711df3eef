"""The shipped controller parameters load; bad ones are refused with the key named."""

from pathlib import Path

import pytest

from sim.locomotion import LOCOMOTION_FILE, load_locomotion_params
from spinestudy.errors import SpineStudyError


def test_shipped_parameters_are_the_fact_sheet_values() -> None:
    params = load_locomotion_params()
    assert params.height_m == 0.22 and params.accel_mps2 == 0.5 and params.yaw_accel_radps2 == 1.0
    assert (params.mpc.horizon, params.mpc.dt_s, params.mpc.decay, params.mpc.mu) == (6, 0.08, 0.95, 0.5)
    assert params.mpc.q_x[:3] == (1e5, 2e5, 3e5) and params.mpc.q_u == (0.1, 0.2, 0.1)
    assert params.mpc.q_x[8] == 1e4  # yaw: stronger than the fact sheet (docs/control.md)
    assert params.swing.lift_m == (0.03, 0.05) and params.swing.clip_m == (0.055, 0.015)
    # inertia-shaped swing PD: every mode of the leg gets wn, zeta; wn dt and 2 zeta wn dt stay well below the
    # discrete limits (a 5 ms hold destabilises a mode once 2 zeta wn dt nears 2)
    assert 2 * params.swing_pd.damping_ratio * params.swing_pd.natural_frequency_radps * 0.005 < 1.0
    assert params.neutral_front_m == (0.114, 0.134) and params.neutral_rear_m == (0.174, 0.134)  # fact sheet §2
    assert params.mpc.fz_min_n > 0


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("damping_ratio = 0.8", "damping_ratio = -0.8"), "'damping_ratio' must be non-negative finite"),
        (("natural_frequency_radps = 75.0", "natural_frequency_radps = 0.0"), "must be positive"),
        (("accel_mps2 = 0.5", "accel_mps2 = nan"), "'accel_mps2' must be non-negative finite"),
        (("clip_m = [0.055, 0.015]", "clip_m = [0.055]"), "'clip_m' must be a list of 2 numbers"),
        (("horizon = 6", "horizon = 0"), "'horizon' must be a positive integer"),
        (("q_u = [0.1, 0.2, 0.1]", "q_u = [0.1, 0.2]"), "'q_u' must be a list of 3 numbers"),
        (("q_x = [1e5, ", "q_x = ["), "q_x needs 12 weights"),
        (("mu = 0.5", "mu = 0.5\nmue = 1.0"), "unknown key(s) mue"),
        (("leash_rad = 0.2", "# no leash"), "missing 'leash_rad'"),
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
