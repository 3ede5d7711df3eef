"""Hildebrand plots of the filmed runs, for the report, drawn by sim/plots/hildebrand.py.

The manifest lists the run directories each clip's panels were filmed from;
each (gait, strategy)'s run gets sim's own footfall plots, saved beside its
log as `spinestudy simulate --plots` does, and read back for the report.
Missing or unreadable run logs only skip their plot, with a note saying why.
"""

from __future__ import annotations

from pathlib import Path

from contracts.manifest import read_manifest
from spinestudy.errors import SpineStudyError


def filmed_runs(stimuli_dir: Path) -> dict[tuple[str, str], Path]:
    """(gait, strategy) -> the run directory its panels were filmed from, per the manifest's `runs`."""
    runs: dict[tuple[str, str], Path] = {}
    for clip in read_manifest(stimuli_dir).clips:
        # strict=False: a clip without `runs` (only the analysis reads them, the survey does not) adds none
        for strategy, run in zip(clip.panels, clip.runs or (), strict=False):
            runs.setdefault((clip.gait, strategy), Path(stimuli_dir) / run)
    return runs


def hildebrand_pngs(stimuli_dir: Path) -> tuple[dict[str, bytes], list[str]]:
    """`hildebrand-<gait>-<strategy>.png` images, and notes on any that could not be drawn."""
    runs = filmed_runs(stimuli_dir)
    if not runs:
        return {}, ["Hildebrand plots skipped: the manifest lists no run logs for its clips."]
    from sim.plots.hildebrand import save_footfall_plots

    images: dict[str, bytes] = {}
    notes: list[str] = []
    for (gait, strategy), run_dir in sorted(runs.items()):
        try:
            saved = {path.name: path for path in save_footfall_plots(run_dir)}
            images[f"hildebrand-{gait}-{strategy}.png"] = saved["hildebrand.png"].read_bytes()
        except (SpineStudyError, OSError) as err:
            notes.append(f"Hildebrand plot for {gait}/{strategy} skipped: {err}")
    return images, notes
