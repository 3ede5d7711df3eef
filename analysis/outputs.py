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

from matplotlib.figure import Figure

from analysis import plots, report
from analysis.analyse import Results
from spinestudy.errors import SpineStudyError
from spinestudy.study import Study


def figures(results: Results, study: Study) -> dict[str, bytes]:
    drawn: dict[str, Figure] = {
        "naturalness.png": plots.score_bars(results.scores, "naturalness", "naturalness vs baseline"),
        "pl_utility.png": plots.score_bars(results.scores, "pl_utility", "Plackett-Luce utility"),
        "votes.png": plots.vote_counts(results.scores),
    }
    if results.cot is not None:
        drawn["cot.png"] = plots.cot_against_speed(results.cot, study)
    return {name: _png(fig) for name, fig in drawn.items()}


def _png(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return buffer.getvalue()


def write_outputs(
    results: Results, study: Study, out: Path, notes: list[str], extra_images: dict[str, bytes] | None = None
) -> list[str]:
    """Write every output file into `out` (with `extra_images`, e.g. Hildebrand plots); returns their names."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SpineStudyError(f"--out {out} exists and is not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    images = {**figures(results, study), **(extra_images or {})}
    temp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    try:
        results.scores.to_csv(temp / "scores.csv", index=False)
        results.position_bias.to_csv(temp / "position_bias.csv", index=False)
        results.exclusions.to_csv(temp / "exclusions.csv", index=False)
        (temp / "hypotheses.json").write_text(report.hypotheses_json(results), encoding="utf-8")
        for name, data in images.items():
            (temp / name).write_bytes(data)
        (temp / "report.html").write_text(report.render(results, images, notes), encoding="utf-8")
        out.mkdir(exist_ok=True)
        names = sorted(p.name for p in temp.iterdir())
        for name in names:
            os.replace(temp / name, out / name)
        return names
    finally:
        shutil.rmtree(temp, ignore_errors=True)
