"""Cost of transport at the filmed commands, from a sweep's `cot.csv` or the stimuli's own run logs.

Each gait is filmed at one velocity command (study.toml `[gaits]`); H2
compares naturalness with the CoT measured at that command: a sweep's row at
that command when a sweep is given, else the `cot` the filmed run's meta.json
recorded (docs/run-log.md), or, for a study of outside clips, the `cot` its clip
table gave each clip (docs/study-config.md), which the manifest carries.

A sweep's table holds one row set per simulation arm (`arm`: "none" or
"original", sim/runs/arms.py); the analysis takes the arm the study names
(study.toml `[study] arm`), since the other arm carries the original's
known biases and mixing them would average two different simulators.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from contracts.manifest import read_manifest
from spinestudy.errors import SpineStudyError
from spinestudy.study import Study

COT_COLUMNS = ["gait", "strategy", "cmd_vx", "cmd_wz", "stable", "cot", "cot_legs", "mean_vx", "mean_wz", "run_dir"]
_COMMAND_TOLERANCE = 1e-6
FILMED_RUNS = "the stimuli's filmed runs (their meta.json)"
OUTSIDE_CLIPS = "the cot column of the outside clips' table (clips.csv)"
_DEFAULT_ARM = "none"  # a table without an `arm` column predates the original arm: it is the plain simulator


def read_cot(path: Path) -> pd.DataFrame:
    path = Path(path)
    if not path.is_file():
        raise SpineStudyError(f"CoT table not found: {path}")
    try:
        frame = pd.read_csv(
            path, dtype={"gait": str, "strategy": str, "run_dir": str, "arm": str}, keep_default_na=False
        )
    except (ValueError, pd.errors.ParserError) as err:
        raise SpineStudyError(f"{path}: cannot read the CoT table: {err}") from None
    missing = [c for c in COT_COLUMNS if c not in frame.columns]
    if missing:
        raise SpineStudyError(f"{path}: CoT table lacks column(s) {', '.join(missing)}")
    if frame.empty:
        raise SpineStudyError(f"{path}: CoT table has no rows")
    for column in ("cmd_vx", "cmd_wz", "cot", "cot_legs", "mean_vx", "mean_wz"):
        frame[column] = pd.to_numeric(frame[column], errors="coerce")
        if frame[column].isna().any() and column in ("cmd_vx", "cmd_wz"):
            raise SpineStudyError(f"{path}: column {column} must be numeric")
    frame["stable"] = frame["stable"].astype(str).str.strip().str.lower().isin(["true", "1"])
    if "arm" not in frame.columns:
        frame["arm"] = _DEFAULT_ARM
    frame["arm"] = frame["arm"].str.strip()
    return frame


def rows_of_arm(cot: pd.DataFrame, arm: str) -> pd.DataFrame:
    """The rows of one simulation arm; an error naming the arms present when `arm` has none."""
    arms = cot["arm"] if "arm" in cot.columns else pd.Series(_DEFAULT_ARM, index=cot.index)
    chosen = cot[arms == arm]
    if chosen.empty:
        present = ", ".join(sorted(set(arms))) or "none at all"
        raise SpineStudyError(
            f"the CoT table has no rows for arm {arm!r} (the study's [study] arm); its arms: {present}"
        )
    return chosen


def cot_at_commands(cot: pd.DataFrame, study: Study) -> pd.DataFrame:
    """Per (gait, strategy): the stable run at the gait's filmed command, in the study's arm.

    The CoT is NaN where there is none.
    """
    cot = rows_of_arm(cot, study.study.arm)
    rows = []
    for gait, command in study.gaits.items():
        at_command = cot[
            (cot["gait"] == gait)
            & (np.abs(cot["cmd_vx"] - command.vx) < _COMMAND_TOLERANCE)
            & (np.abs(cot["cmd_wz"] - command.wz) < _COMMAND_TOLERANCE)
        ]
        for strategy in (study.baseline, *study.strategies):
            run = at_command[(at_command["strategy"] == strategy) & at_command["stable"]]
            rows.append(
                {
                    "gait": gait,
                    "strategy": strategy,
                    "cmd_vx": command.vx,
                    "cmd_wz": command.wz,
                    "cot": float(run["cot"].mean()) if len(run) else float("nan"),
                }
            )
    return pd.DataFrame(rows)


def cot_of_filmed_runs(stimuli_dir: Path) -> tuple[pd.DataFrame | None, list[str]]:
    """Per (gait, strategy): the CoT its filmed run recorded; None when the manifest lists no runs.

    An unstable run, a run without a CoT or an unreadable meta.json leaves that
    strategy out (NaN), with a note saying which and why.
    """
    from analysis.footfalls import filmed_runs
    from sim.runs.runlog import META_FILE, RunMeta

    runs = filmed_runs(stimuli_dir)
    if not runs:
        return None, []
    rows, notes = [], []
    for (gait, strategy), run_dir in sorted(runs.items()):
        cot = float("nan")
        try:
            path = run_dir / META_FILE
            meta = RunMeta.from_json(json.loads(path.read_text(encoding="utf-8")), str(path))
        except (OSError, ValueError, SpineStudyError) as err:
            notes.append(f"CoT of {gait}/{strategy} unknown: {err}")
        else:
            if not meta.stable or meta.cot is None:
                notes.append(
                    f"CoT of {gait}/{strategy} unknown: its filmed run "
                    f"{'fell' if not meta.stable else 'recorded no CoT'}"
                )
            else:
                cot = float(meta.cot)
        rows.append({"gait": gait, "strategy": strategy, "cot": cot})
    return pd.DataFrame(rows), notes


def cot_of_outside_clips(stimuli_dir: Path) -> tuple[pd.DataFrame | None, list[str]]:
    """Per (gait, condition): the cot the clip table gave its outside clip; None when the manifest's clips are
    not outside clips, or none was given a cot (then H2 is not tested, and the note says why)."""
    given: dict[tuple[str, str], float | None] = {}
    for clip in read_manifest(stimuli_dir).clips:
        # strict=False: a simulated clip has no `sources`, and adds none
        for condition, source in zip(clip.panels, clip.sources or (), strict=False):
            given.setdefault((clip.gait, condition), source.cot)
    if not given:
        return None, []
    missing = [f"{gait}/{condition}" for (gait, condition), cot in sorted(given.items()) if cot is None]
    if len(missing) == len(given):
        return None, ["H2 not tested: the outside clips' table (clips.csv) gives no cot for any clip."]
    rows = [
        {"gait": gait, "strategy": condition, "cot": float("nan") if cot is None else float(cot)}
        for (gait, condition), cot in sorted(given.items())
    ]
    notes = [f"CoT of {name} unknown: the outside clips' table (clips.csv) gives it no cot" for name in missing]
    return pd.DataFrame(rows), notes
