"""Reading the survey's responses export (docs/responses.md) and checking it against the manifest.

Analysis trusts nothing it reads: a missing column, a clip the manifest does
not know or a panel answer that is not L/M/R stops the run with one line
saying what is wrong, before any score is computed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from contracts.manifest import Clip, Manifest
from contracts.responses import FAILED_ATTENTION_CHECKS, RESPONSE_COLUMNS
from spinestudy.constants import PANELS
from spinestudy.errors import SpineStudyError

_PANEL_COLUMNS = ["most_natural_panel", "least_natural_panel", "interact_panel"]
_STRATEGY_COLUMNS = ["most_natural_strategy", "least_natural_strategy", "interact_strategy"]
_TEXT_COLUMNS = [
    "participant_id",
    "platform",
    "clip_id",
    "gait",
    "triad",
    "panels",
    "reason",
    "exclusion_reason",
    *_PANEL_COLUMNS,
    *_STRATEGY_COLUMNS,
]
_MISSING_IDS = {"nan", "none", "null", "<na>", "nat"}  # what a missing value turns into as text
_BOOL_COLUMNS = ["watched_to_end", "completed", "excluded"]


def read_responses(path: Path) -> pd.DataFrame:
    """An export file, CSV or Parquet by its suffix."""
    path = Path(path)
    if not path.is_file():
        raise SpineStudyError(f"responses file not found: {path}")
    try:
        if path.suffix.lower() == ".parquet":
            frame = pd.read_parquet(path)
        elif path.suffix.lower() == ".csv":
            frame = pd.read_csv(path, dtype={c: str for c in _TEXT_COLUMNS}, keep_default_na=False)
        else:
            raise SpineStudyError(
                f"{path}: responses must be a .csv or .parquet export, not {path.suffix or 'no suffix'}"
            )
    except (ValueError, OSError, pd.errors.ParserError) as err:
        raise SpineStudyError(f"{path}: cannot read responses: {err}") from None
    return frame


def check_responses(frame: pd.DataFrame, manifest: Manifest) -> pd.DataFrame:
    """Validate an export against the schema and the manifest; return it with normalised types.

    Columns beyond the schema (a newer survey's extras) are ignored. The
    denormalised columns (gait, triad, variant, panels and the strategy named
    by each answer) must agree with the manifest and the panel answers: an
    export that contradicts itself would be analysed under one reading or the
    other without anyone noticing, so it is refused instead.
    """
    missing = [c for c in RESPONSE_COLUMNS if c not in frame.columns]
    if missing:
        raise SpineStudyError(f"responses lack column(s) {', '.join(missing)} (see `spinestudy docs responses`)")
    if frame.empty:
        raise SpineStudyError("responses are empty: no answered trials to analyse")
    optional = [FAILED_ATTENTION_CHECKS] if FAILED_ATTENTION_CHECKS in frame.columns else []  # older exports count 0
    frame = frame[[*RESPONSE_COLUMNS, *optional]].reset_index(drop=True)
    _check_participant_ids(frame["participant_id"])
    if FAILED_ATTENTION_CHECKS not in frame.columns:
        frame[FAILED_ATTENTION_CHECKS] = 0
    frame[FAILED_ATTENTION_CHECKS] = (
        pd.to_numeric(frame[FAILED_ATTENTION_CHECKS], errors="coerce").fillna(0).astype(int)
    )
    for column in _TEXT_COLUMNS:
        frame[column] = frame[column].fillna("").astype(str)
    for column in _BOOL_COLUMNS:
        frame[column] = _as_bool(frame[column], column)
    for column in ("started_at", "answered_at"):
        frame[column] = _as_time(frame[column], column)
    frame["variant"] = _as_int(frame["variant"], "variant")
    clips = {clip.clip_id: clip for clip in manifest.clips}
    unknown = sorted(set(frame["clip_id"]) - set(clips))
    if unknown:
        shown = ", ".join(unknown[:5]) + (" …" if len(unknown) > 5 else "")
        raise SpineStudyError(f"responses name {len(unknown)} clip id(s) not in the manifest: {shown}")
    for column in _PANEL_COLUMNS:
        bad = sorted(set(frame[column]) - set(PANELS))
        if bad:
            raise SpineStudyError(f"responses column {column} holds {bad[:5]}; only L, M, R are valid")
    for column, field in (("gait", "gait"), ("triad", "triad"), ("variant", "variant"), ("panels", "panels")):
        expected = frame["clip_id"].map({c: _field(clip, field) for c, clip in clips.items()})
        _agree(frame, column, expected, "the manifest says")
    shows = {f"{c}\t{p}": s for c, clip in clips.items() for p, s in zip(PANELS, clip.panels, strict=True)}
    for panel_column, strategy_column in zip(_PANEL_COLUMNS, _STRATEGY_COLUMNS, strict=True):
        expected = (frame["clip_id"] + "\t" + frame[panel_column]).map(shows)
        _agree(frame, strategy_column, expected, f"its {panel_column} shows")
    for column in ("platform", "variant", "completed"):
        varies = frame.groupby("participant_id")[column].nunique()
        if (varies > 1).any():
            raise SpineStudyError(
                f"participant {varies.index[varies > 1][0]} has more than one {column} "
                "in the responses; it is one value per participant"
            )
    duplicated = frame.duplicated(["participant_id", "clip_id"])
    if duplicated.any():
        row = frame[duplicated].iloc[0]
        raise SpineStudyError(f"participant {row['participant_id']} answered clip {row['clip_id']} more than once")
    return frame


def _check_participant_ids(ids: pd.Series) -> None:
    """A blank id would merge strangers into one participant (or, as NaN, make a new one): refuse it."""
    text = ids.astype(str).str.strip()
    blank = ids.isna() | (text == "") | text.str.lower().isin(_MISSING_IDS)
    if blank.any():
        rows = np.flatnonzero(blank.to_numpy())
        raise SpineStudyError(
            f"responses have {rows.size} row(s) without a participant_id (blank, NaN or whitespace), "
            f"the first at data row {rows[0] + 1}; every answered trial must name its participant"
        )


def _field(clip: Clip, field: str) -> str | int:
    return "|".join(clip.panels) if field == "panels" else getattr(clip, field)


def _agree(frame: pd.DataFrame, column: str, expected: pd.Series, source: str) -> None:
    wrong = frame.index[frame[column] != expected]
    if len(wrong):
        row = frame.loc[wrong[0]]
        raise SpineStudyError(
            f"responses row for {row['participant_id']}/{row['clip_id']} has {column} {row[column]!r}, "
            f"{source} {expected[wrong[0]]!r} ({len(wrong)} row(s) disagree)"
        )


def _as_int(column: pd.Series, name: str) -> pd.Series:
    numbers = pd.to_numeric(column, errors="coerce")
    if numbers.isna().any() or (numbers != numbers.round()).any():
        bad = column[numbers.isna() | (numbers != numbers.round())].iloc[0]
        raise SpineStudyError(f"responses column {name} must hold whole numbers, found {bad!r}")
    return numbers.astype(int)


def _as_time(column: pd.Series, name: str) -> pd.Series:
    """ISO 8601 text to UTC times; empty stays missing (NaT), anything else is an error."""
    text = column.fillna("").astype(str)
    times = pd.to_datetime(text, utc=True, format="ISO8601", errors="coerce")
    bad = text[times.isna() & (text.str.strip() != "")]
    if len(bad):
        raise SpineStudyError(f"responses column {name} holds {bad.iloc[0]!r}, not an ISO 8601 time")
    return times


def _as_bool(column: pd.Series, name: str) -> pd.Series:
    if column.dtype == bool:
        return column
    text = column.astype(str).str.strip().str.lower()
    mapping = {"true": True, "1": True, "false": False, "0": False}
    bad = sorted(set(text) - set(mapping))
    if bad:
        raise SpineStudyError(f"responses column {name} must be true/false, found {bad[:5]}")
    return text.map(mapping).astype(bool)
