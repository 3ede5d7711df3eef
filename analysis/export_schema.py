"""The responses export's schema (docs/responses.md) as one pydantic model over the frame's columns.

A CSV export arrives as text and a Parquet one typed, so both are validated
by the same model, one field per column holding the whole column: every cell
gets the same type, range and blank rules whichever file it came from, and a
violation is reported as the column and the first offending row with the
cell's value in plain Python types (`'x'`, `-1`, `1.5`), never numpy's.
Checks that need several columns or several rows (a participant's constants,
an answer before its start) follow the model in analysis/responses.py.
"""

from __future__ import annotations

import math
from datetime import datetime
from typing import Annotated, Any, Literal

import numpy as np
import pandas as pd
from pydantic import (
    AwareDatetime,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    NonNegativeInt,
    StringConstraints,
    TypeAdapter,
    ValidationError,
)
from pydantic_core import ErrorDetails

from contracts.responses import FAILED_ATTENTION_CHECKS, RESPONSE_COLUMNS
from spinestudy.errors import SpineStudyError

ID_PATTERN = r"^\S(?:.*\S)?$"  # not blank, no whitespace around it: " p1" is not p1, nor another participant


def _blank_is_missing(value: Any) -> Any:
    """A blank CSV cell, a Parquet null (None, or pandas' NA in a nullable column), NaN or NaT are the same
    missing value."""
    if value is None or value is pd.NA or value is pd.NaT or (isinstance(value, str) and value == ""):
        return None
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


Id = Annotated[str, StringConstraints(pattern=ID_PATTERN)]
Panel = Literal["L", "M", "R"]
Platform = Literal["prolific", "mturk", "anonymous"]
Seconds = Annotated[Annotated[float, Field(ge=0, allow_inf_nan=False)] | None, BeforeValidator(_blank_is_missing)]
Time = Annotated[AwareDatetime | None, BeforeValidator(_blank_is_missing)]


class ExportColumns(BaseModel):
    """Every column of the export the analysis reads, each a whole column (one list per field).

    Validated field by field (`validate_columns`), so only one column's Python values exist at a time.
    """

    model_config = ConfigDict(extra="ignore", frozen=True)

    participant_id: list[Id]
    platform: list[Platform]
    clip_id: list[Id]
    gait: list[Id]
    triad: list[Id]
    trial_index: list[NonNegativeInt]
    variant: list[NonNegativeInt]
    panels: list[Id]
    most_natural_panel: list[Panel]
    least_natural_panel: list[Panel]
    interact_panel: list[Panel]
    most_natural_strategy: list[Id]
    least_natural_strategy: list[Id]
    interact_strategy: list[Id]
    reason: list[str]
    watched_to_end: list[bool]
    replays: list[NonNegativeInt]
    answer_latency_s: list[Seconds]
    started_at: list[Time]
    answered_at: list[Time]
    completed: list[bool]
    excluded: list[bool]
    exclusion_reason: list[str]
    failed_attention_checks: list[NonNegativeInt]


SCHEMA_COLUMNS = tuple(ExportColumns.model_fields)
_COLUMN_ADAPTERS: dict[str, TypeAdapter[list[Any]]] = {
    name: TypeAdapter(field.annotation or list[Any]) for name, field in ExportColumns.model_fields.items()
}
assert set(SCHEMA_COLUMNS) == {*RESPONSE_COLUMNS, FAILED_ATTENTION_CHECKS}, "the schema covers the export's columns"


def validate_columns(frame: pd.DataFrame, source: str) -> pd.DataFrame:
    """The schema's columns of `frame`, validated and typed (times as UTC, missing ones NaT).

    `frame` holds every schema column (an older export's missing
    `failed_attention_checks` is filled with 0 by the caller).
    """
    out = {}
    for column in SCHEMA_COLUMNS:  # one column's Python values alive at a time: 10,000 participants fit in memory
        try:
            values = _COLUMN_ADAPTERS[column].validate_python(_cells(frame[column]))
        except ValidationError as err:
            raise SpineStudyError(first_violation(err.errors(), source, column)) from None
        if column in ("started_at", "answered_at"):
            out[column] = pd.to_datetime(pd.Series(values, dtype=object), utc=True)
        elif column == "answer_latency_s":
            out[column] = pd.Series(values, dtype=float)
        else:
            out[column] = pd.Series(values)
    return pd.DataFrame(out)


def _cells(column: pd.Series) -> list[Any]:
    """A column as plain Python values: datetimes as `datetime` (NaT as None), numbers as int and float."""
    if pd.api.types.is_datetime64_any_dtype(column):
        return [None if pd.isna(t) else t.to_pydatetime() for t in column]
    return column.tolist()


def first_violation(errors: list[ErrorDetails], source: str, column: str) -> str:
    """One line: the column's first row with a bad cell, and the value."""
    error = min(errors, key=lambda e: int(e["loc"][0]))
    return cell_error(source, column, int(error["loc"][0]), describe(error))


def cell_error(source: str, column: str, index: int, problem: str) -> str:
    """The one-line form of every export error: rows are counted from 1, the header not counted."""
    return f"{source}: column {column}, row {index + 1}: {problem}"


def plain(value: Any) -> Any:
    """A cell as the plain Python value a reader recognises: numpy scalars unwrapped, times as ISO text."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, datetime):
        return value.isoformat().replace("+00:00", "Z")
    return value


def describe(error: ErrorDetails) -> str:
    """What is wrong with one cell, in the export's terms."""
    shown = repr(plain(error["input"]))
    kind = error["type"]
    if kind == "string_pattern_mismatch":
        text = str(error["input"])
        return "blank; every row must name it" if not text.strip() else f"{shown} has whitespace around it"
    if kind in ("string_type", "missing") and error["input"] is None:
        return "blank; every row must name it"
    if kind == "literal_error":
        return f"{shown} is not one of {(error.get('ctx') or {}).get('expected', '')}"
    messages = {
        "int_parsing": "is not a whole number",
        "int_from_float": "is not a whole number",
        "int_type": "is not a whole number",
        "greater_than_equal": "is negative; it counts something, so it is at least 0",
        "finite_number": "is not a finite number",
        "float_parsing": "is not a number",
        "float_type": "is not a number",
        "bool_parsing": "is not true or false",
        "bool_type": "is not true or false",
        "timezone_aware": "has no time zone; the export's times are UTC (…Z)",
        "datetime_from_date_parsing": "is not an ISO 8601 time",
        "datetime_parsing": "is not an ISO 8601 time",
        "datetime_type": "is not an ISO 8601 time",
        "string_type": "is not text",
    }
    return f"{shown} {messages.get(kind, error['msg'])}"
