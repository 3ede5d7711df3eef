"""Run logs on disk: `meta.json` + `timeseries.csv`, the contract with render/ and analysis/.

The schema (documented in docs/run-log.md) is defined here once; the writer
validates before anything reaches disk and writes into a hidden staging
directory that is renamed into place, so a run directory is either complete or
absent. The reader validates too, so a corrupt or foreign file is a clear
SpineStudyError rather than a KeyError three modules later.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.model import ACTUATED, LEGS
from spinestudy.errors import SpineStudyError

META_FILE = "meta.json"
TIMESERIES_FILE = "timeseries.csv"

BASE_COLUMNS = (
    "t",
    "base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw",
    "base_vx", "base_vy", "base_vz", "base_wx", "base_wy", "base_wz",
    "cmd_vx", "cmd_wz", "phase",
)  # fmt: skip
JOINT_COLUMNS = tuple(f"{kind}_{joint}" for kind in ("q", "dq", "tau") for joint in ACTUATED)
FOOT_COLUMNS = tuple(
    column
    for leg in LEGS
    for column in (
        f"contact_{leg}",
        f"grf_{leg}_x", f"grf_{leg}_y", f"grf_{leg}_z",
        f"foot_{leg}_x", f"foot_{leg}_y", f"foot_{leg}_z",
    )
)  # fmt: skip
POWER_COLUMNS = ("power_total", "power_spine", "power_legs")
REQUIRED_COLUMNS = BASE_COLUMNS + JOINT_COLUMNS + FOOT_COLUMNS + POWER_COLUMNS

_NUMBER = (int, float)
# field -> (accepted types, may be null)
META_FIELDS: dict[str, tuple[tuple[type, ...], bool]] = {
    "gait": ((str,), False),
    "strategy": ((str,), False),
    "compat": ((str,), False),
    "timing": ((str,), True),
    "cmd_vx": (_NUMBER, False),
    "cmd_wz": (_NUMBER, False),
    "duration": (_NUMBER, False),
    "dt_sim": (_NUMBER, False),
    "dt_control": (_NUMBER, False),
    "stable": ((bool,), False),
    "unstable_reason": ((str,), True),
    "unstable_detail": ((str,), True),
    "fall_time": (_NUMBER, True),
    "fall_reason": ((str,), True),
    "max_path_error_m": (_NUMBER, True),
    "steady_start": (_NUMBER, True),
    "mean_vx": (_NUMBER, True),
    "mean_wz": (_NUMBER, True),
    "cot_window_start": (_NUMBER, True),
    "cot": (_NUMBER, True),
    "cot_legs": (_NUMBER, True),
    "mean_power_w": (_NUMBER, True),
    "mean_power_spine_w": (_NUMBER, True),
    "mean_power_legs_w": (_NUMBER, True),
    "energy_j": (_NUMBER, True),
    "joint_limits": ((dict,), True),
    "foot_slip": ((dict,), True),
    "mass": (_NUMBER, False),
    "friction": (_NUMBER, False),
    "params": ((dict,), False),
    "digest": ((str,), False),
    "seed": ((int,), False),
    "version": ((str,), False),
    "git_revision": ((str,), True),
    "wall_time_s": (_NUMBER, False),
    "real_time_factor": (_NUMBER, False),
    "rows": ((int,), False),
    "search_cost": (_NUMBER, True),
}
# fields added after the first run logs: a log written before them reads with these values
OPTIONAL_META_FIELDS: dict[str, Any] = {
    "compat": "none", "timing": None, "unstable_reason": None, "unstable_detail": None, "max_path_error_m": None,
    "cot_window_start": None, "mean_power_w": None, "mean_power_spine_w": None, "mean_power_legs_w": None,
    "energy_j": None, "joint_limits": None, "foot_slip": None, "search_cost": None,
}  # fmt: skip


@dataclass(frozen=True)
class RunLog:
    run_dir: Path
    meta: dict[str, Any]
    timeseries: pd.DataFrame  # one row per control step, REQUIRED_COLUMNS first


def validate_meta(meta: Any, source: str) -> dict[str, Any]:
    if not isinstance(meta, dict):
        raise SpineStudyError(f"{source}: expected a JSON object")
    missing = [name for name in META_FIELDS if name not in meta and name not in OPTIONAL_META_FIELDS]
    if missing:
        raise SpineStudyError(f"{source}: missing fields {missing}")
    for name, default in OPTIONAL_META_FIELDS.items():
        meta.setdefault(name, default)
    for name, (types, nullable) in META_FIELDS.items():
        value = meta.get(name)
        if value is None and nullable:
            continue
        is_bool = isinstance(value, bool)
        if not isinstance(value, types) or (is_bool and bool not in types):
            raise SpineStudyError(f"{source}: field '{name}' has the wrong type ({type(value).__name__})")
        if isinstance(value, float) and not math.isfinite(value):
            raise SpineStudyError(f"{source}: field '{name}' is not finite")
    return meta


def validate_timeseries(table: pd.DataFrame, source: str) -> pd.DataFrame:
    missing = [c for c in REQUIRED_COLUMNS if c not in table.columns]
    if missing:
        shown = ", ".join(missing[:5]) + (" ..." if len(missing) > 5 else "")
        raise SpineStudyError(f"{source}: missing {len(missing)} required columns ({shown})")
    if table.empty:
        raise SpineStudyError(f"{source}: has no rows")
    numeric = table[list(REQUIRED_COLUMNS)]
    bad = [c for c in REQUIRED_COLUMNS if not pd.api.types.is_numeric_dtype(numeric[c])]
    if bad:
        raise SpineStudyError(f"{source}: non-numeric values in columns {bad[:5]}")
    if not np.all(np.isfinite(numeric.to_numpy(dtype=float))):
        raise SpineStudyError(f"{source}: required columns contain empty or non-finite values")
    if np.any(np.diff(table["t"].to_numpy(dtype=float)) <= 0):
        raise SpineStudyError(f"{source}: time column 't' is not strictly increasing")
    return table


def read_run(run_dir: Path) -> RunLog:
    """Read and validate a run directory."""
    run_dir = Path(run_dir)
    meta_path, table_path = run_dir / META_FILE, run_dir / TIMESERIES_FILE
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise SpineStudyError(f"{run_dir} is not a run directory: {META_FILE} is missing") from err
    except (OSError, UnicodeDecodeError) as err:
        raise SpineStudyError(f"cannot read {meta_path}: {err}") from err
    except json.JSONDecodeError as err:
        raise SpineStudyError(f"{meta_path} is not valid JSON: {err}") from err
    validate_meta(meta, str(meta_path))
    try:
        table = pd.read_csv(table_path)
    except FileNotFoundError as err:
        raise SpineStudyError(f"{run_dir} is incomplete: {TIMESERIES_FILE} is missing") from err
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise SpineStudyError(f"{table_path} is not a readable CSV: {err}") from err
    validate_timeseries(table, str(table_path))
    if len(table) != meta["rows"]:
        raise SpineStudyError(f"{table_path} has {len(table)} rows but {META_FILE} says {meta['rows']}: truncated?")
    return RunLog(run_dir, meta, table)


@contextlib.contextmanager
def staged_run_dir(out_dir: Path) -> Iterator[Path]:
    """Yield an empty staging directory that becomes `out_dir` when the block succeeds.

    The staging directory sits in the nearest existing ancestor, so the final
    rename is atomic; on any error it is removed and `out_dir` is untouched. An
    existing `out_dir` is replaced only if it is a run directory or empty.
    """
    out_dir = Path(out_dir).absolute()
    if out_dir.exists() and not _replaceable(out_dir):
        raise SpineStudyError(f"output directory {out_dir} exists and is not a run directory; choose another --out")
    ancestor = out_dir.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".partial", dir=ancestor))
        staging.chmod(0o755)  # mkdtemp makes it private; a run is for everyone to read
    except OSError as err:
        raise SpineStudyError(f"cannot write to output directory {out_dir}: {err.strerror}") from err
    try:
        yield staging
        try:
            out_dir.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise SpineStudyError(f"cannot create {out_dir.parent}: {err.strerror}") from err
        if out_dir.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".old", dir=out_dir.parent))
            os.replace(out_dir, old / "run")
            os.replace(staging, out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(staging, out_dir)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)


def _replaceable(path: Path) -> bool:
    return path.is_dir() and ((path / META_FILE).is_file() or not any(path.iterdir()))


def write_run(staging: Path, meta: dict[str, Any], timeseries: pd.DataFrame) -> None:
    """Validate and write both files into a staging directory from `staged_run_dir`."""
    validate_meta(meta, META_FILE)
    validate_timeseries(timeseries, TIMESERIES_FILE)
    if meta["rows"] != len(timeseries):
        raise SpineStudyError(f"meta says {meta['rows']} rows but the time series has {len(timeseries)}")
    timeseries.to_csv(staging / TIMESERIES_FILE, index=False, float_format="%.9g")
    (staging / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n", encoding="utf-8")
