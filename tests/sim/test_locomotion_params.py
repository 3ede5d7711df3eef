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
    assert params.swing_pd.kd[2] < 2 * 2e-4 / 0.005  # stable under the 5 ms torque hold


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("kp = [5.0, 10.0, 8.0]", "kp = [5.0, -10.0, 8.0]"), "'kp' must be non-negative finite"),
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
