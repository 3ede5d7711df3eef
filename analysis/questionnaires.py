"""The questionnaires' tidy table (docs/responses.md, *Questionnaires*): read, checked, and the demographics table.

The table is `spinestudy survey export --questionnaires`'s, one row per
participant and item; `analyse --db` reads the same table from the database.
A file without a column the analysis needs, or with a `value_number` that is
not a number, stops the run with one line.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from contracts.questionnaire import PREFER_NOT, PREFER_NOT_LABEL, QUESTIONNAIRE_COLUMNS
from spinestudy.errors import SpineStudyError
from spinestudy.questionnaires import Block, Item

DEMOGRAPHIC_COLUMNS = ["block", "item", "question", "answer", "participants", "share"]
NO_ANSWER = "(no answer)"
TEXT_VALUES = 10  # most frequent free-text answers listed per item (e.g. countries)


def read_questionnaires(path: Path) -> pd.DataFrame:
    """A questionnaires export, CSV or Parquet by its suffix."""
    path = Path(path)
    if not path.is_file():
        raise SpineStudyError(f"questionnaires file not found: {path}")
    if path.suffix.lower() not in (".csv", ".parquet"):
        raise SpineStudyError(f"{path}: questionnaires must be a .csv or .parquet export, not {path.suffix or 'none'}")
    try:
        if path.suffix.lower() == ".csv":
            frame = pd.read_csv(path, dtype=str, keep_default_na=False)
        else:
            frame = pd.read_parquet(path)
    except (ValueError, OSError, UnicodeDecodeError) as err:
        raise SpineStudyError(f"{path}: cannot read questionnaires: {str(err).splitlines()[0]}") from None
    return check_questionnaires(frame, str(path))


def check_questionnaires(frame: pd.DataFrame, source: str) -> pd.DataFrame:
    """The table with its types: text columns as text, `value_number` as float (blank: NaN)."""
    missing = [column for column in QUESTIONNAIRE_COLUMNS if column not in frame.columns]
    if missing:
        raise SpineStudyError(f"{source}: the questionnaires table lacks column(s) {', '.join(missing)}")
    checked = frame[list(QUESTIONNAIRE_COLUMNS)].copy()
    for column in QUESTIONNAIRE_COLUMNS:
        if column != "value_number":
            checked[column] = checked[column].fillna("").astype(str)
    numbers = pd.to_numeric(checked["value_number"].replace("", None), errors="coerce")
    bad = checked["value_number"].notna() & (checked["value_number"].astype(str) != "") & numbers.isna()
    bad &= checked["value_number"].astype(str).str.lower() != "nan"
    if bad.any():
        row = int(bad.to_numpy().argmax())
        shown = checked["value_number"].iloc[row]
        raise SpineStudyError(f"{source}: column value_number, row {row + 1}: {shown!r} is not a number")
    checked["value_number"] = numbers.astype("float64")
    return checked


def latest_answers(answers: pd.DataFrame, participants: set[str]) -> pd.DataFrame:
    """Each participant's answer to each item of the blocks not asked per strategy, the latest when a block
    was asked before and after the trials; only the analysed participants."""
    rows = answers[(answers["strategy"] == "") & answers["participant_id"].isin(participants)]
    order = rows.assign(_after=(rows["occasion"] == "after").astype(int)).sort_values(["_after", "answered_at"])
    return order.drop_duplicates(["participant_id", "block", "item"], keep="last").drop(columns="_after")


def demographics_table(answers: pd.DataFrame, participants: set[str], blocks: dict[str, Block]) -> pd.DataFrame:
    """Who the analysed participants are: per item, each answer's count and share of those who saw the item;
    a number item as its mean (SD) and range; a text item as its most frequent answers (case and spaces folded)."""
    latest = latest_answers(answers, participants)
    rows = []
    for (block_name, item_id), group in latest.groupby(["block", "item"], sort=False):
        block = blocks.get(str(block_name))
        item = None if block is None else block.item(str(item_id))
        kind = item.type if item is not None else str(group["item_type"].iloc[0])
        question = item.text if item is not None else str(item_id)
        n = group["participant_id"].nunique()
        if kind == "number":
            values = group["value_number"].dropna()
            if len(values):
                rows.append(
                    [
                        block_name,
                        item_id,
                        question,
                        "mean (SD)",
                        len(values),
                        f"{values.mean():.1f} ({values.std():.1f})",
                    ]
                )
                rows.append([block_name, item_id, question, "range", len(values), f"{values.min():g}-{values.max():g}"])
            answers_shown = group.loc[group["value_number"].isna(), "value"].map(_label)
        elif kind == "multiple":
            answers_shown = group["value"].str.split("|").explode().map(_label)
        elif kind == "text":
            folded = group["value"].str.strip().str.casefold().map(lambda v: v.title() if v else v)
            answers_shown = folded.map(_label)
            top = answers_shown.value_counts().index[:TEXT_VALUES]
            answers_shown = answers_shown.where(answers_shown.isin(top), "(other answers)")
        else:
            answers_shown = group["value"].map(_label)
        order = _answer_order(item)
        counts = answers_shown.value_counts()
        for answer in sorted(counts.index, key=lambda a: (order.get(a, len(order)), -counts[a], a)):
            rows.append([block_name, item_id, question, answer, int(counts[answer]), f"{counts[answer] / n:.0%}"])
    return pd.DataFrame(rows, columns=DEMOGRAPHIC_COLUMNS)


def _label(value: str) -> str:
    return PREFER_NOT_LABEL if value == PREFER_NOT else (value or NO_ANSWER)


def _answer_order(item: Item | None) -> dict[str, int]:
    """Answers in the order the page shows them (scale points, options, then prefer-not and no answer)."""
    if item is None:
        return {}
    shown = [str(p) for p in range(1, item.scale_points + 1)] if item.type in ("likert", "differential") else []
    shown += [*item.options, *([item.self_describe] if item.self_describe else [])]
    return {label: place for place, label in enumerate([*shown, PREFER_NOT_LABEL, NO_ANSWER])}
