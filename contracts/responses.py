"""The responses export's columns (docs/responses.md): the survey writes them, analysis reads them.

One row per answered trial. `RESPONSE_COLUMNS` are what analysis requires, in
order; the survey appends `FIELDING_COLUMNS`, added for fielding on Prolific, so
older exports without them still load (a missing `failed_attention_checks` counts as 0).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

RESPONSE_COLUMNS: tuple[str, ...] = (
    "participant_id",
    "platform",
    "clip_id",
    "gait",
    "triad",
    "trial_index",
    "variant",
    "panels",
    "most_natural_panel",
    "least_natural_panel",
    "interact_panel",
    "most_natural_strategy",
    "least_natural_strategy",
    "interact_strategy",
    "reason",
    "watched_to_end",
    "replays",
    "answer_latency_s",
    "started_at",
    "answered_at",
    "completed",
    "excluded",
    "exclusion_reason",
)
FAILED_ATTENTION_CHECKS = "failed_attention_checks"  # the attention-check rule needs it; analysis keeps it when present
FIELDING_COLUMNS: tuple[str, ...] = (FAILED_ATTENTION_CHECKS, "session_id", "device_class", "consent_sha256")
EXPORT_COLUMNS: tuple[str, ...] = (*RESPONSE_COLUMNS, *FIELDING_COLUMNS)  # what `spinestudy survey export` writes
# `DataFrame.attrs` key: participants of the study who withdrew (their rows are deleted), when the export knows it
WITHDRAWN = "withdrawn"


def csv_sidecar(path: Path) -> Path:
    """The JSON file beside a CSV export that carries what a CSV has no place for (`{"withdrawn": N}`);
    a Parquet export keeps it in the file's own metadata."""
    return path.with_name(f"{path.name}.meta.json")


EXPORT_DTYPES = {
    "trial_index": "int64",
    "variant": "int64",
    "replays": "int64",
    "answer_latency_s": "float64",
    FAILED_ATTENTION_CHECKS: "int64",
}

FORMULA_START = ("=", "+", "-", "@", "\t", "\r", "\n")  # what makes a spreadsheet run a cell as a formula


def csv_safe(frame: pd.DataFrame) -> pd.DataFrame:
    """A copy whose text cells cannot run as spreadsheet formulas: those starting with = + - @ or a
    control character get a leading apostrophe (OWASP's advice). Parquet keeps the text as typed.
    Every CSV holding participants' free text (the export, the analysis' reasons) is written through it."""
    safe = frame.copy()
    for column in safe.columns:
        if pd.api.types.is_string_dtype(safe[column]) or pd.api.types.is_object_dtype(safe[column]):
            safe[column] = safe[column].map(
                lambda v: f"'{v}" if isinstance(v, str) and v.startswith(FORMULA_START) else v
            )
    return safe
