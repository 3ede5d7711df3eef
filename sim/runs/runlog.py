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
from dataclasses import MISSING, asdict, dataclass, fields
from pathlib import Path
from types import UnionType
from typing import Any, Union, get_args, get_origin, get_type_hints

import numpy as np
import pandas as pd

from sim.control.model import ACTUATED, LEGS
from spinestudy.errors import SpineStudyError

META_FILE = "meta.json"
TIMESERIES_FILE = "timeseries.csv"
CSV_FLOAT_FORMAT = "%.9g"  # every value of the time series to nine significant digits

BASE_COLUMNS = (
    "t",
    "base_x",
    "base_y",
    "base_z",
    "base_roll",
    "base_pitch",
    "base_yaw",
    "base_vx",
    "base_vy",
    "base_vz",
    "base_wx",
    "base_wy",
    "base_wz",
    "cmd_vx",
    "cmd_wz",
    "phase",
)
JOINT_COLUMNS = tuple(f"{kind}_{joint}" for kind in ("q", "dq", "tau") for joint in ACTUATED)
FOOT_COLUMNS = tuple(
    column
    for leg in LEGS
    for column in (
        f"contact_{leg}",
        f"grf_{leg}_x",
        f"grf_{leg}_y",
        f"grf_{leg}_z",
        f"foot_{leg}_x",
        f"foot_{leg}_y",
        f"foot_{leg}_z",
    )
)
POWER_COLUMNS = ("power_total", "power_spine", "power_legs")
REQUIRED_COLUMNS = BASE_COLUMNS + JOINT_COLUMNS + FOOT_COLUMNS + POWER_COLUMNS


@dataclass(frozen=True, kw_only=True)
class RunMeta:
    """meta.json, typed: one attribute per JSON key, same names (docs/run-log.md is the schema).

    Fields with a default were added after the first run logs; a log written before them
    reads with that default. `meta["key"]` reads a field by its JSON key, for code that
    treats a run as a record.
    """

    gait: str
    strategy: str
    arm: str = "none"
    timing: str | None = None
    cmd_vx: float
    cmd_wz: float
    duration: float
    dt_sim: float
    dt_control: float
    stable: bool
    unstable_reason: str | None = None
    unstable_detail: str | None = None
    fall_time: float | None
    fall_reason: str | None
    max_path_error_m: float | None = None
    steady_start: float | None
    mean_vx: float | None
    mean_wz: float | None
    cot_window_start: float | None = None
    cot: float | None
    cot_legs: float | None
    mean_power_w: float | None = None
    mean_power_spine_w: float | None = None
    mean_power_legs_w: float | None = None
    energy_j: float | None = None
    joint_limits: dict[str, dict[str, float]] | None = None
    foot_slip: dict[str, float | None] | None = None
    mass: float
    friction: float
    params: dict[str, Any]
    digest: str
    seed: int
    version: str
    git_revision: str | None
    wall_time_s: float
    real_time_factor: float
    rows: int
    search_cost: float | None = None

    @classmethod
    def from_json(cls, raw: Any, source: str) -> RunMeta:
        """A validated RunMeta from a parsed meta.json; a missing field or a wrong type names the field."""
        if not isinstance(raw, dict):
            raise SpineStudyError(f"{source}: expected a JSON object")
        if "compat" in raw and "arm" not in raw:  # a log written when the arm's field was called compat
            raw = {**{k: v for k, v in raw.items() if k != "compat"}, "arm": raw["compat"]}
        missing = [f.name for f in fields(cls) if f.name not in raw and f.default is MISSING]
        if missing:
            raise SpineStudyError(f"{source}: missing fields {missing}")
        values = {f.name: raw.get(f.name, f.default) for f in fields(cls)}
        for name, value in values.items():
            if not _has_type(value, _HINTS[name]):
                raise SpineStudyError(f"{source}: field '{name}' has the wrong type ({type(value).__name__})")
            if isinstance(value, float) and not math.isfinite(value):
                raise SpineStudyError(f"{source}: field '{name}' is not finite")
        return cls(**values)

    def to_json(self) -> dict[str, Any]:
        """The JSON object meta.json holds."""
        return asdict(self)

    def __getitem__(self, key: str) -> Any:
        if key not in META_FIELDS:
            raise KeyError(key)
        return getattr(self, key)


META_FIELDS = tuple(f.name for f in fields(RunMeta))
_HINTS = get_type_hints(RunMeta)


def _has_type(value: object, hint: Any) -> bool:
    """Whether a JSON value fits a field's annotation: JSON has no int/float split, so an int is a
    number, but a bool is neither."""
    if get_origin(hint) in (Union, UnionType):
        return any(_has_type(value, arg) for arg in get_args(hint))
    if hint is type(None):
        return value is None
    expected = {float: (int, float)}.get(hint, get_origin(hint) or hint)
    return isinstance(value, expected) and (not isinstance(value, bool) or hint is bool)


@dataclass(frozen=True)
class RunLog:
    run_dir: Path
    meta: RunMeta
    timeseries: pd.DataFrame  # one row per control step, REQUIRED_COLUMNS first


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


def read_meta(run_dir: Path) -> RunMeta | None:
    """A run's validated meta.json, or None if the run has not completed (there is none)."""
    path = Path(run_dir) / META_FILE
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (FileNotFoundError, NotADirectoryError):
        return None
    except (OSError, UnicodeDecodeError) as err:
        raise SpineStudyError(f"cannot read {path}: {err}") from err
    except json.JSONDecodeError as err:
        raise SpineStudyError(f"{path} is not valid JSON: {err}") from err
    return RunMeta.from_json(raw, str(path))


def read_run(run_dir: Path) -> RunLog:
    """Read and validate a run directory."""
    run_dir = Path(run_dir)
    table_path = run_dir / TIMESERIES_FILE
    run_meta = read_meta(run_dir)
    if run_meta is None:
        raise SpineStudyError(f"{run_dir} is not a run directory: {META_FILE} is missing")
    try:
        table = pd.read_csv(table_path)
    except FileNotFoundError as err:
        raise SpineStudyError(f"{run_dir} is incomplete: {TIMESERIES_FILE} is missing") from err
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise SpineStudyError(f"{table_path} is not a readable CSV: {err}") from err
    validate_timeseries(table, str(table_path))
    if len(table) != run_meta.rows:
        raise SpineStudyError(f"{table_path} has {len(table)} rows but {META_FILE} says {run_meta.rows}: truncated?")
    return RunLog(run_dir, run_meta, table)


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


def write_run(staging: Path, meta: RunMeta, timeseries: pd.DataFrame) -> None:
    """Validate and write both files into a staging directory from `staged_run_dir`."""
    raw = meta.to_json()
    RunMeta.from_json(raw, META_FILE)  # a float field given NaN, or a mistyped value, never reaches disk
    validate_timeseries(timeseries, TIMESERIES_FILE)
    if meta.rows != len(timeseries):
        raise SpineStudyError(f"meta says {meta.rows} rows but the time series has {len(timeseries)}")
    write_csv(timeseries, staging / TIMESERIES_FILE)
    (staging / META_FILE).write_text(json.dumps(raw, indent=2, sort_keys=True) + "\n", encoding="utf-8")


def write_csv(table: pd.DataFrame, path: Path) -> None:
    """`table.to_csv(path, index=False, float_format=CSV_FLOAT_FORMAT)`, byte for byte, faster.

    pandas formats each value in a Python call of its own (a fifth of a 10 s run's cost); a table of
    finite floats with plain column names, which is what a run writes, is formatted one row per %.
    """
    values = table.to_numpy()
    plain = all(dtype == np.float64 for dtype in table.dtypes) and not any(
        set(str(name)) & set(',"\r\n') for name in table.columns
    )
    if not plain or not np.isfinite(values).all():  # pandas writes NaN as "" and quotes odd names
        table.to_csv(path, index=False, float_format=CSV_FLOAT_FORMAT)
        return
    row = ",".join([CSV_FLOAT_FORMAT] * table.shape[1])
    lines = [",".join(map(str, table.columns)), *(row % tuple(values_row) for values_row in values.tolist())]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
