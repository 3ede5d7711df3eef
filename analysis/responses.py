"""Reading the survey's responses export (docs/responses.md) and checking it against the manifest.

Analysis trusts nothing it reads: a missing column, a clip the manifest does
not know or a panel answer that is not L/M/R stops the run with one line
saying what is wrong, before any score is computed.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from analysis.export_schema import cell_error, plain, validate_columns
from contracts.manifest import Clip, Manifest
from contracts.responses import FAILED_ATTENTION_CHECKS, RESPONSE_COLUMNS, WITHDRAWN, csv_sidecar
from spinestudy.constants import PANELS
from spinestudy.errors import SpineStudyError

_PANEL_COLUMNS = ["most_natural_panel", "least_natural_panel", "interact_panel"]
_STRATEGY_COLUMNS = ["most_natural_strategy", "least_natural_strategy", "interact_strategy"]
_MISSING_IDS = ("nan", "none", "null", "<na>", "nat")
_PER_PARTICIPANT = ("platform", "variant", "completed", FAILED_ATTENTION_CHECKS)  # one value per participant


def read_responses(path: Path) -> pd.DataFrame:
    """An export file, CSV or Parquet by its suffix; CSV cells stay text, for the schema to read alike.

    The frame's `attrs["source"]` is the file, so every later error names it.
    """
    path = Path(path)
    if not path.is_file():
        raise SpineStudyError(f"responses file not found: {path}")
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise SpineStudyError(f"{path}: responses must be a .csv or .parquet export, not {path.suffix or 'no suffix'}")
    try:
        frame = pq.ParquetFile(path).read().to_pandas() if suffix == ".parquet" else _read_csv(path)
    except (ValueError, OSError, csv.Error, UnicodeDecodeError, pa.ArrowException) as err:
        raise SpineStudyError(f"{path}: cannot read responses: {str(err).splitlines()[0]}") from None
    duplicated = frame.columns[frame.columns.duplicated()]
    if len(duplicated):
        raise SpineStudyError(f"{path}: the header names column {duplicated[0]} more than once")
    frame.attrs["source"] = str(path)
    if suffix == ".csv" and csv_sidecar(path).is_file():
        frame.attrs.update(_sidecar(csv_sidecar(path)))
    return frame


def _sidecar(path: Path) -> dict[str, int]:
    """The CSV export's sidecar: the number of participants who withdrew, a whole number ≥ 0 if given."""
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise SpineStudyError(f"{path}: cannot read the export's sidecar: {str(err).splitlines()[0]}") from None
    if not isinstance(meta, dict):
        raise SpineStudyError(f'{path}: the export\'s sidecar must be a JSON object such as {{"withdrawn": 0}}')
    count = meta.get(WITHDRAWN, 0)
    if type(count) is not int or count < 0:
        raise SpineStudyError(f"{path}: {WITHDRAWN} must be a whole number of participants ≥ 0, not {count!r}")
    return {WITHDRAWN: count} if WITHDRAWN in meta else {}


def _read_csv(path: Path) -> pd.DataFrame:
    """Every cell as text (Arrow's parser: compact strings, no per-cell Python objects); a row with more or
    fewer cells than the header is an error, not a shifted row."""
    with path.open(newline="", encoding="utf-8-sig") as handle:
        header = next(csv.reader(handle), None)
    if header is None:
        raise SpineStudyError(f"{path}: the file is empty; an export starts with a header row")
    misshapen: list[Any] = []

    def refuse(row: Any) -> str:
        misshapen.append(row)
        return "skip"

    table = pa_csv.read_csv(
        path,
        parse_options=pa_csv.ParseOptions(newlines_in_values=True, invalid_row_handler=refuse),
        convert_options=pa_csv.ConvertOptions(
            column_types=dict.fromkeys(header, pa.string()), strings_can_be_null=False, quoted_strings_can_be_null=False
        ),
    )
    if misshapen:
        row = misshapen[0]
        content = path.read_text(encoding="utf-8-sig")
        line = content.count("\n", 0, max(content.find(row.text), 0)) + 1  # Arrow does not count lines here
        raise SpineStudyError(
            f"{path}: line {line} has {row.actual_columns} cell(s) where the header names "
            f"{row.expected_columns} columns"
        )
    frame: pd.DataFrame = table.to_pandas()
    return frame


def check_responses(frame: pd.DataFrame, manifest: Manifest) -> pd.DataFrame:
    """Validate an export against the schema and the manifest; return it with normalised types.

    Columns beyond the schema (a newer survey's extras) are ignored. The
    denormalised columns (gait, triad, variant, panels and the strategy named
    by each answer) must agree with the manifest and the panel answers: an
    export that contradicts itself would be analysed under one reading or the
    other without anyone noticing, so it is refused instead.
    """
    source = str(frame.attrs.get("source", "responses"))
    missing = [c for c in RESPONSE_COLUMNS if c not in frame.columns]
    if missing:
        raise SpineStudyError(f"{source}: lacks column(s) {', '.join(missing)} (see `spinestudy docs responses`)")
    if frame.empty:
        raise SpineStudyError(f"{source}: no answered trials to analyse")
    frame = frame.reset_index(drop=True)
    if FAILED_ATTENTION_CHECKS not in frame.columns:  # an older export: no check failed
        frame = frame.assign(**{FAILED_ATTENTION_CHECKS: 0})
    frame = validate_columns(frame, source)
    check = _Checker(frame, source)
    marker = frame["participant_id"].str.lower().isin(_MISSING_IDS)
    check.rows("participant_id", marker, "is what a missing value turns into as text, not an id")
    clips = {clip.clip_id: clip for clip in manifest.clips}
    check.rows("clip_id", ~frame["clip_id"].isin(list(clips)), "is not a clip in the manifest")
    for column in ("gait", "triad", "variant", "panels"):
        expected = frame["clip_id"].map({c: _field(clip, column) for c, clip in clips.items()})
        check.agrees(column, expected, "the manifest says")
    shows = {f"{c}\t{p}": s for c, clip in clips.items() for p, s in zip(PANELS, clip.panels, strict=True)}
    for panel_column, strategy_column in zip(_PANEL_COLUMNS, _STRATEGY_COLUMNS, strict=True):
        expected = (frame["clip_id"] + "\t" + frame[panel_column]).map(shows)
        check.agrees(strategy_column, expected, f"its {panel_column} shows")
    both = frame["started_at"].notna() & frame["answered_at"].notna()
    before = both & (frame["answered_at"] < frame["started_at"])
    check.rows("answered_at", before, "is before the trial's started_at; an answer follows its page")
    for column in _PER_PARTICIPANT:
        first = frame.groupby("participant_id")[column].transform("first")
        check.rows(
            column,
            frame[column] != first,
            "differs from the participant's earlier rows; it is one value per participant",
        )
    for key in ("clip_id", "trial_index"):
        check.rows(
            key, frame.duplicated(["participant_id", key]), "repeats within the participant; each is answered once"
        )
    return frame


class _Checker:
    """Refuses the first offending row of a check, in the schema's one-line form."""

    def __init__(self, frame: pd.DataFrame, source: str) -> None:
        self.frame, self.source = frame, source

    def rows(self, column: str, bad: pd.Series, problem: str) -> None:
        if bad.any():
            index = int(np.flatnonzero(bad.to_numpy())[0])
            value = self.frame.at[index, column]
            whose = (
                "" if column == "participant_id" else " of participant " + str(self.frame.at[index, "participant_id"])
            )
            raise SpineStudyError(cell_error(self.source, column, index, f"{plain(value)!r}{whose} {problem}"))

    def agrees(self, column: str, expected: pd.Series, says: str) -> None:
        wrong = self.frame[column] != expected
        if wrong.any():
            index = int(np.flatnonzero(wrong.to_numpy())[0])
            row = self.frame.loc[index]
            raise SpineStudyError(
                cell_error(
                    self.source,
                    column,
                    index,
                    f"{plain(row[column])!r} for clip {row['clip_id']}, but {says} {plain(expected[index])!r} "
                    f"({int(wrong.sum())} row(s) disagree)",
                )
            )


def _field(clip: Clip, field: str) -> str | int:
    return "|".join(clip.panels) if field == "panels" else getattr(clip, field)
