"""Writing an analysis to its output folder: all files or none.

Everything is written into a temporary sibling folder first and moved into
place only when every table, figure and the report exist, so a failure never
leaves a mix of new and stale results.
"""

from __future__ import annotations

import io
import os
import shutil
import tempfile
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from analysis import plots, report
from analysis.analyse import Results
from analysis.godspeed_plot import rating_means
from analysis.hypotheses import H2Result
from contracts.responses import csv_safe
from spinestudy.errors import SpineStudyError
from spinestudy.study import Study


def figures(results: Results, study: Study) -> dict[str, bytes]:
    drawn: dict[str, Figure] = {
        "naturalness.png": plots.score_bars(results.scores, "naturalness", "naturalness vs baseline", (-1.05, 1.05)),
        "pl_utility.png": plots.score_bars(results.scores, "pl_utility", "Plackett-Luce utility"),
        "votes.png": plots.vote_counts(results.scores),
    }
    if isinstance(h2 := results.hypotheses.H2, H2Result):
        drawn["h2_cot.png"] = plots.naturalness_against_cot(pd.DataFrame(h2.cot_used))
    if results.cot is not None:
        drawn["cot.png"] = plots.cot_against_speed(results.cot, study)
    if results.godspeed is not None and not results.godspeed[1].empty:
        drawn["godspeed.png"] = rating_means(results.godspeed[1])
    return {name: png(fig) for name, fig in drawn.items()}


def png(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return buffer.getvalue()


def write_outputs(
    results: Results, study: Study, out: Path, notes: list[str], extra_images: dict[str, bytes] | None = None
) -> list[str]:
    """Write every output file into `out` (with `extra_images`, e.g. Hildebrand plots); returns their names."""
    images = {**figures(results, study), **(extra_images or {})}
    files: dict[str, bytes | str] = {
        "scores.csv": results.scores.to_csv(index=False),
        "headline.csv": report.headline_table(results).to_csv(index=False),
        "position_bias.csv": results.position_bias.to_csv(index=False),
        "exclusions.csv": results.exclusions.to_csv(index=False),
        "hypotheses.json": report.hypotheses_json(results),
        "reasons.csv": csv_safe(results.reasons).to_csv(index=False),
        "reason_examples.csv": csv_safe(results.reason_examples).to_csv(index=False),
        **questionnaire_tables(results),
        **images,
        "report.html": report.render(results, images, notes),
    }
    return write_folder(out, files)


def questionnaire_tables(results: Results) -> dict[str, bytes | str]:
    """demographics.csv and familiarity.csv, when the analysis had questionnaire answers."""
    tables = {"demographics.csv": results.demographics, "familiarity.csv": results.familiarity}
    if results.godspeed is not None:
        names = ("godspeed_reliability.csv", "godspeed.csv", "godspeed_correlation.csv")
        tables.update(zip(names, results.godspeed, strict=True))
    return {name: csv_safe(frame).to_csv(index=False) for name, frame in tables.items() if frame is not None}


def write_folder(out: Path, files: dict[str, bytes | str]) -> list[str]:
    """Write `files` (name -> content) into `out` all together: staged in a sibling folder, then moved in."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SpineStudyError(f"--out {out} exists and is not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    temp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    try:
        for name, content in files.items():
            if isinstance(content, str):
                (temp / name).write_text(content, encoding="utf-8")
            else:
                (temp / name).write_bytes(content)
        out.mkdir(exist_ok=True)
        names = sorted(p.name for p in temp.iterdir())
        for name in names:
            os.replace(temp / name, out / name)
        return names
    finally:
        shutil.rmtree(temp, ignore_errors=True)
