"""The run-log schema: complete on a real run, validated on read, written atomically."""

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sim.control.model import ACTUATED, LEGS
from sim.runs.energy import joint_power
from sim.runs.run import RunSummary
from sim.runs.runlog import (
    CSV_FLOAT_FORMAT,
    META_FIELDS,
    REQUIRED_COLUMNS,
    RunMeta,
    read_run,
    staged_run_dir,
    write_csv,
)
from spinestudy.errors import SpineStudyError

# the columns and meta.json fields docs/run-log.md promises every run has
PROMISED_COLUMNS = (
    ["t", "base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw"]
    + ["base_vx", "base_vy", "base_vz", "base_wx", "base_wy", "base_wz", "cmd_vx", "cmd_wz", "phase"]
    + [f"{k}_{j}" for j in ACTUATED for k in ("q", "dq", "tau")]
    + [c for leg in LEGS for c in (f"contact_{leg}", f"grf_{leg}_z", f"foot_{leg}_x", f"foot_{leg}_y", f"foot_{leg}_z")]
    + ["power_total", "power_spine", "power_legs"]
)
PROMISED_META = ["gait", "strategy", "cmd_vx", "cmd_wz", "duration", "dt_sim", "dt_control", "stable", "fall_time",
              "mean_vx", "mean_wz", "cot", "cot_legs", "params", "seed", "version", "git_revision",
              "wall_time_s", "real_time_factor"]  # fmt: skip


@pytest.fixture()
def run_copy(short_run: RunSummary, tmp_path: Path) -> Path:
    target = tmp_path / "run"
    shutil.copytree(short_run.run_dir, target)
    return target


def test_schema_covers_every_promised_column_and_field() -> None:
    assert set(PROMISED_COLUMNS) <= set(REQUIRED_COLUMNS)
    assert set(PROMISED_META) <= set(META_FIELDS)
    assert len(ACTUATED) * 3 == sum(c.startswith(("q_", "dq_", "tau_")) for c in REQUIRED_COLUMNS)


@pytest.mark.slow
def test_a_real_run_has_the_complete_schema(stand_run: RunSummary) -> None:
    run = read_run(stand_run.run_dir)
    assert list(run.timeseries.columns[: len(REQUIRED_COLUMNS)]) == list(REQUIRED_COLUMNS)
    assert len(run.timeseries) == 2000  # one row per 5 ms control step over 10 s
    meta = run.meta
    assert (meta["gait"], meta["strategy"], meta["dt_sim"], meta["dt_control"]) == ("stand", "fixed", 0.0025, 0.005)
    assert meta["stable"] is True and meta["fall_time"] is None
    assert meta["cot"] is None  # no transport while standing
    assert abs(meta["mean_vx"]) < 1e-3 and abs(meta["mean_wz"]) < 1e-3
    assert meta["params"]["gait"] == "stand" and meta["params"]["params"]["height_m"] == 0.22
    assert len(meta["digest"]) == 64 and meta["real_time_factor"] > 0
    # the fixed spine is locked: no spine torque, no spine power
    assert run.timeseries[[f"tau_{j}" for j in ACTUATED[:4]]].abs().max().max() == 0.0
    assert run.timeseries["power_spine"].abs().max() == 0.0
    assert (run.timeseries["power_total"] - run.timeseries["power_legs"]).abs().max() < 1e-9


@pytest.mark.slow
def test_logged_power_is_the_motor_model_of_the_logged_torques(stand_run: RunSummary) -> None:
    """Row i's power is the interval after it: τ_i held over two physics steps, each with the joint velocity
    after it (the middle one is not logged), averaged. Its copper loss depends on τ_i alone; the shaft power
    of the last step is |τ_i · q̇_{i+1}|, so the row lies within half that of the copper loss plus it."""
    run = read_run(stand_run.run_dir)
    log = run.timeseries
    tau = log[[f"tau_{j}" for j in ACTUATED]].to_numpy()
    dq = log[[f"dq_{j}" for j in ACTUATED]].to_numpy()
    heat = joint_power(tau, np.zeros_like(dq)).sum(axis=1)
    shaft_last = np.abs(tau[:-1] * dq[1:]).sum(axis=1)
    power = log["power_total"].to_numpy()[:-1]
    assert np.all(power >= heat[:-1] + 0.5 * shaft_last - 1e-9)
    steady = log.t >= run.meta["steady_start"]
    np.testing.assert_allclose(power[steady[:-1]], (heat[:-1] + shaft_last)[steady[:-1]], rtol=1e-3, atol=1e-6)
    assert log["power_total"][steady].mean() == pytest.approx(run.meta["mean_power_w"], rel=1e-9)
    assert 1.0 < log["power_total"].mean() < 20.0  # holding 4.2 kg up costs a few watts of copper loss


def test_run_meta_is_typed_and_writes_the_file_it_read(run_copy: Path) -> None:
    raw = json.loads((run_copy / "meta.json").read_text())
    meta = read_run(run_copy).meta
    assert isinstance(meta, RunMeta) and meta.gait == raw["gait"] and meta.rows == raw["rows"]
    assert meta.to_json() == raw  # the same keys and values: the file format is unchanged
    old = {k: v for k, v in raw.items() if k not in ("arm", "foot_slip", "search_cost")}  # a log from before them
    assert RunMeta.from_json(old, "old").arm == "none" and RunMeta.from_json(old, "old").foot_slip is None
    with pytest.raises(SpineStudyError, match="field 'rows' has the wrong type"):
        RunMeta.from_json({**raw, "rows": True}, "meta.json")  # JSON true is not a row count
    with pytest.raises(SpineStudyError, match="field 'cot' has the wrong type"):
        RunMeta.from_json({**raw, "cot": "2.1"}, "meta.json")


def test_reading_a_corrupt_meta_is_a_clear_error(run_copy: Path) -> None:
    (run_copy / "meta.json").write_text("{not json")
    with pytest.raises(SpineStudyError, match=r"meta\.json is not valid JSON"):
        read_run(run_copy)


def test_reading_a_meta_without_fields_names_them(run_copy: Path) -> None:
    meta = json.loads((run_copy / "meta.json").read_text())
    del meta["stable"], meta["cot"]
    (run_copy / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(SpineStudyError, match=r"missing fields \['stable', 'cot'\]"):
        read_run(run_copy)


def test_reading_a_meta_with_a_wrong_type_names_the_field(run_copy: Path) -> None:
    meta = json.loads((run_copy / "meta.json").read_text())
    meta["stable"] = "yes"
    (run_copy / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(SpineStudyError, match="field 'stable' has the wrong type"):
        read_run(run_copy)


def test_reading_a_truncated_timeseries_is_a_clear_error(run_copy: Path) -> None:
    lines = (run_copy / "timeseries.csv").read_text().splitlines()
    (run_copy / "timeseries.csv").write_text("\n".join(lines[:100]) + "\n")
    with pytest.raises(SpineStudyError, match=r"has 99 rows but meta\.json says 200: truncated"):
        read_run(run_copy)


def test_reading_a_timeseries_without_columns_names_them(run_copy: Path) -> None:
    table = pd.read_csv(run_copy / "timeseries.csv").drop(columns=["base_z", "grf_fl_z"])
    table.to_csv(run_copy / "timeseries.csv", index=False)
    with pytest.raises(SpineStudyError, match="missing 2 required columns"):
        read_run(run_copy)


def test_reading_a_timeseries_with_garbage_values_is_a_clear_error(run_copy: Path) -> None:
    table = pd.read_csv(run_copy / "timeseries.csv")
    table["base_z"] = table["base_z"].astype(object)
    table.loc[5, "base_z"] = "oops"
    table.to_csv(run_copy / "timeseries.csv", index=False)
    with pytest.raises(SpineStudyError, match="non-numeric values in columns \\['base_z'\\]"):
        read_run(run_copy)


def test_reading_something_that_is_not_a_run(tmp_path: Path) -> None:
    with pytest.raises(SpineStudyError, match=r"is not a run directory: meta\.json is missing"):
        read_run(tmp_path)


def test_a_failed_write_leaves_no_directory(tmp_path: Path) -> None:
    out = tmp_path / "deep" / "run"
    with pytest.raises(RuntimeError), staged_run_dir(out) as staging:
        (staging / "half.csv").write_text("t\n0\n")
        raise RuntimeError("simulated crash")
    assert not out.exists() and not (tmp_path / "deep").exists()
    assert list(tmp_path.iterdir()) == []


def test_a_run_replaces_a_previous_run_but_never_other_data(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "meta.json").write_text("{}")
    with staged_run_dir(out) as staging:
        (staging / "meta.json").write_text('{"new": true}')
    assert json.loads((out / "meta.json").read_text()) == {"new": True}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("...")
    with pytest.raises(SpineStudyError, match="exists and is not a run directory"), staged_run_dir(precious):
        pass
    assert (precious / "thesis.tex").exists()


@pytest.mark.parametrize("odd", [None, "nan", "int"])
def test_the_time_series_file_is_byte_for_byte_what_pandas_writes(tmp_path: Path, odd: str | None) -> None:
    """Stimuli are keyed by the file's sha256, so the fast writer must not change a byte."""
    rng = np.random.default_rng(5)
    table = pd.DataFrame(rng.normal(scale=1e3, size=(50, 6)), columns=[f"c{i}" for i in range(6)])
    table.iloc[0] = [0.0, -0.0, 1e-300, 1.5e20, np.pi, -1.0]
    if odd == "nan":
        table.iloc[3, 2] = np.nan
        table.iloc[4, 1] = np.inf
    elif odd == "int":
        table["c5"] = np.arange(50)
    table.to_csv(tmp_path / "pandas.csv", index=False, float_format=CSV_FLOAT_FORMAT)
    write_csv(table, tmp_path / "fast.csv")
    assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()
