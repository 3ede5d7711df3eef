"""Every illegal value of an export is refused alike from CSV and Parquet: one line naming the file, the
column, the first offending row (counted from 1, the header not counted) and the value as plain Python."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from analysis.analyse import analyse
from analysis.exclusions import exclusions
from analysis.participants import simulate_responses
from analysis.responses import check_responses, read_responses
from contracts.manifest import Manifest
from contracts.preferences import Preferences
from spinestudy.errors import SpineStudyError
from spinestudy.study import Study, load_study
from tests.analysis.study_data import TRUE_UTILITIES

Change = Callable[[pd.DataFrame], pd.DataFrame]


@pytest.fixture(scope="module")
def study() -> Study:
    return load_study(Path("data/study.toml"))


@pytest.fixture(scope="module")
def frame(manifest: Manifest) -> pd.DataFrame:
    made = simulate_responses(manifest, Preferences(utilities=TRUE_UTILITIES), 6, np.random.default_rng(4))[0]
    return made.assign(failed_attention_checks=0)


def _write(frame: pd.DataFrame, path: Path) -> Path:
    if path.suffix == ".csv":
        frame.to_csv(path, index=False)
    else:
        frame.to_parquet(path, index=False)
    return path


def _set(column: str, row: int, value: object) -> Change:
    """One cell changed; a text value turns the whole column into text, as a CSV is (Parquet needs one type)."""

    def change(f: pd.DataFrame) -> pd.DataFrame:
        out = f.copy()
        if isinstance(value, str):
            out[column] = out[column].astype(str)
        else:
            out[column] = out[column].astype(object)
        out.at[row, column] = value
        if not isinstance(value, str):
            out[column] = pd.array(out[column].tolist())
        return out

    return change


def _answer_before_start(f: pd.DataFrame) -> pd.DataFrame:
    out = f.copy()
    out.at[4, "answered_at"] = "2026-01-01T00:00:00.000Z"
    return out


def _second_failed_count(f: pd.DataFrame) -> pd.DataFrame:
    out = f.copy()
    out.loc[out.index[out["participant_id"] == out.at[0, "participant_id"]][5], "failed_attention_checks"] = 2
    return out


def _repeated_trial_index(f: pd.DataFrame) -> pd.DataFrame:
    out = f.copy()
    out.at[3, "trial_index"] = out.at[2, "trial_index"]
    return out


CASES: list[tuple[str, Change, str, str]] = [
    ("attention count 'x'", _set("failed_attention_checks", 2, "x"), "failed_attention_checks, row 3", "not a whole"),
    ("attention count -1", _set("failed_attention_checks", 2, -1), "failed_attention_checks, row 3", "is negative"),
    ("attention count 1.5", _set("failed_attention_checks", 2, 1.5), "failed_attention_checks, row 3", "not a whole"),
    ("attention count varies", _second_failed_count, "failed_attention_checks, row 6", "one value per participant"),
    ("leading space", _set("participant_id", 7, " sim-000000"), "participant_id, row 8", "whitespace around it"),
    ("trailing tab", _set("clip_id", 7, "walk-foot-time-real-v0\t"), "clip_id, row 8", "whitespace around it"),
    ("trial_index 'abc'", _set("trial_index", 1, "abc"), "trial_index, row 2", "'abc' is not a whole number"),
    ("trial_index repeated", _repeated_trial_index, "trial_index, row 4", "repeats within the participant"),
    ("replays -3", _set("replays", 9, -3), "replays, row 10", "is negative"),
    ("latency inf", _set("answer_latency_s", 0, float("inf")), "answer_latency_s, row 1", "not a finite number"),
    ("latency -1", _set("answer_latency_s", 0, -1.0), "answer_latency_s, row 1", "is negative"),
    ("answer before start", _answer_before_start, "answered_at, row 5", "is before the trial's started_at"),
    ("blank clip_id", _set("clip_id", 5, ""), "clip_id, row 6", "blank; every row must name it"),
    ("unknown clip", _set("clip_id", 5, "walk-nope-v9"), "clip_id, row 6", "'walk-nope-v9' of participant"),
    ("variant off", _set("variant", 5, 2), "variant, row 6", "2 for clip"),
    ("naive time", _set("started_at", 0, "2026-01-05T09:00:00"), "started_at, row 1", "has no time zone"),
    ("panel 'X'", _set("interact_panel", 3, "X"), "interact_panel, row 4", "'X' is not one of 'L', 'M' or 'R'"),
    ("platform", _set("platform", 0, "reddit"), "platform, row 1", "'reddit' is not one of"),
]


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
@pytest.mark.parametrize(("name", "change", "where", "problem"), CASES, ids=[c[0] for c in CASES])
def test_each_illegal_value_is_one_line_naming_file_column_row_and_value(
    frame: pd.DataFrame,
    manifest: Manifest,
    tmp_path: Path,
    suffix: str,
    name: str,
    change: Change,
    where: str,
    problem: str,
) -> None:
    path = _write(change(frame), tmp_path / f"responses{suffix}")
    with pytest.raises(SpineStudyError) as caught:
        check_responses(read_responses(path), manifest)
    message = str(caught.value)
    assert message.startswith(f"{path}: column {where}: "), message
    assert problem in message and "\n" not in message and "np." not in message


def test_values_are_plain_python_in_a_parquet_message(frame: pd.DataFrame, manifest: Manifest, tmp_path: Path) -> None:
    """A typed column shows its value as Python prints it: 1.5, not np.float64(1.5)."""
    broken = frame.astype({"replays": float})
    broken.at[2, "replays"] = 1.5
    path = _write(broken, tmp_path / "responses.parquet")
    with pytest.raises(SpineStudyError, match=r"column replays, row 3: 1\.5 is not a whole number$"):
        check_responses(read_responses(path), manifest)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_header_naming_a_column_twice_is_refused(frame: pd.DataFrame, tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"responses{suffix}"
    if suffix == ".csv":
        pd.concat([frame, frame[["reason"]]], axis=1).to_csv(path, index=False)
    else:
        table = pa.Table.from_pandas(frame, preserve_index=False)
        pq.write_table(table.append_column("reason", table.column("reason")), path)
    with pytest.raises(SpineStudyError, match=rf"^{path}: the header names column reason more than once$"):
        read_responses(path)


@pytest.mark.parametrize(
    ("sidecar", "error"),
    [
        ('{"withdrawn": 2}', None),
        ('{"withdrawn": -1}', r"withdrawn must be a whole number of participants ≥ 0, not -1$"),
        ('{"withdrawn": 1.5}', r"withdrawn must be a whole number of participants ≥ 0, not 1\.5$"),
        ("[2]", r"the export's sidecar must be a JSON object"),
        ("{withdrawn", r"cannot read the export's sidecar: Expecting property name"),
    ],
)
def test_a_csv_export_reads_its_withdrawal_count_from_its_sidecar(
    frame: pd.DataFrame, tmp_path: Path, sidecar: str, error: str | None
) -> None:
    path = _write(frame, tmp_path / "responses.csv")
    (tmp_path / "responses.csv.meta.json").write_text(sidecar, encoding="utf-8")
    if error is None:
        assert read_responses(path).attrs["withdrawn"] == 2
    else:
        with pytest.raises(SpineStudyError, match=rf"^{tmp_path}/responses.csv.meta.json: {error}"):
            read_responses(path)


def test_a_csv_row_with_a_cell_missing_is_refused(frame: pd.DataFrame, tmp_path: Path) -> None:
    path = _write(frame, tmp_path / "responses.csv")
    lines = path.read_text(encoding="utf-8").splitlines()
    lines[3] = lines[3].rsplit(",", 1)[0]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(SpineStudyError, match=r"responses.csv: line 4 has 23 cell\(s\) where the header names 24"):
        read_responses(path)


def test_a_null_time_in_typed_parquet_is_missing_timing_as_a_blank_csv_cell(
    frame: pd.DataFrame, manifest: Manifest, study: Study, tmp_path: Path
) -> None:
    """NaT in a datetime column and an empty CSV cell are the same missing time: the participant is flagged."""
    blank = frame.copy()
    blank.at[3, "started_at"] = ""
    typed = frame.assign(
        started_at=pd.to_datetime(frame["started_at"], utc=True), answered_at=pd.to_datetime(frame["answered_at"])
    )
    typed.at[3, "started_at"] = pd.NaT
    person = frame.at[3, "participant_id"]
    for path in (_write(blank, tmp_path / "r.csv"), _write(typed, tmp_path / "r.parquet")):
        table = exclusions(check_responses(read_responses(path), manifest), manifest, study.exclusion)
        assert table.set_index("participant_id").at[person, "reason"] == "missing-timing"
        assert table["excluded"].sum() == 1


def test_every_participant_excluded_names_the_rules(frame: pd.DataFrame, manifest: Manifest, study: Study) -> None:
    untimed = frame.assign(started_at="")
    untimed.loc[untimed["participant_id"] == "sim-000000", "watched_to_end"] = False
    with pytest.raises(SpineStudyError) as caught:
        analyse(untimed, manifest, study, n_resamples=20)
    assert str(caught.value) == (
        "all 6 participants are excluded (missing-timing: 6, not-watched: 1); nothing left to analyse"
    )


BAD_CELLS: dict[str, list[object]] = {
    "failed_attention_checks": ["x", -1, 1.5],
    "participant_id": [" lead", "trail\t"],
    "clip_id": [""],
    "trial_index": ["abc", -2],
    "replays": [-3],
    "answer_latency_s": [float("inf"), "fast"],
    "watched_to_end": ["maybe"],
    "started_at": ["noon", "2026-02-01T10:00:00"],
    "most_natural_panel": ["X", ""],
}


def test_random_exports_with_one_violation_name_it(manifest: Manifest, tmp_path: Path) -> None:
    """Hypothesis breaks one cell (or one cross-row rule) of a random legal export, written as CSV or Parquet:
    the error is one line naming that file, that column and that row."""
    from hypothesis import HealthCheck, assume, given, settings
    from hypothesis import strategies as st

    from tests.analysis.test_legal_exports import exports

    @settings(
        max_examples=60,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    )
    @given(
        legal=exports(manifest),
        suffix=st.sampled_from([".csv", ".parquet"]),
        kind=st.sampled_from([*BAD_CELLS, "answer before start", "repeated trial_index", "attention count varies"]),
        data=st.data(),
    )
    def check(legal: pd.DataFrame, suffix: str, kind: str, data: st.DataObject) -> None:
        frame = legal.assign(failed_attention_checks=0)
        row = data.draw(st.integers(0, len(frame) - 1), label="row")
        same = frame.index[frame["participant_id"] == frame.at[row, "participant_id"]]
        if kind in BAD_CELLS:
            column, change = kind, _set(kind, row, data.draw(st.sampled_from(BAD_CELLS[kind]), label="value"))
        elif kind == "answer before start":
            assume(frame.at[row, "started_at"] != "" and frame.at[row, "answered_at"] != "")
            column = "answered_at"
            moment = pd.Timestamp(frame.at[row, "started_at"]) - pd.Timedelta(seconds=1)
            change = _set(column, row, moment.isoformat())
        else:
            assume(same[0] < row)
            column = "trial_index" if kind == "repeated trial_index" else "failed_attention_checks"
            value = frame.at[same[0], "trial_index"] if column == "trial_index" else 1
            change = _set(column, row, int(value))
        path = _write(change(frame), tmp_path / f"fuzzed{suffix}")
        with pytest.raises(SpineStudyError) as caught:
            check_responses(read_responses(path), manifest)
        message = str(caught.value)
        assert message.startswith(f"{path}: column {column}, row {row + 1}: "), message
        assert "\n" not in message and "np." not in message

    check()


def test_a_null_in_a_nullable_parquet_column_is_a_blank(
    frame: pd.DataFrame, manifest: Manifest, tmp_path: Path
) -> None:
    """pandas writes Float64 columns with their nulls as NA: a latency without an `ended` is legal, as in a CSV."""
    nullable = frame.astype({"answer_latency_s": "Float64"})
    nullable.loc[2, "answer_latency_s"] = pd.NA
    checked = check_responses(read_responses(_write(nullable, tmp_path / "responses.parquet")), manifest)
    assert np.isnan(checked.at[2, "answer_latency_s"]) and checked["answer_latency_s"].notna().sum() == len(frame) - 1
