"""The analysis stage from files: responses in, the output folder (scores, hypotheses, plots, report) out.

`spinestudy analyse` and `spinestudy run --demo` call `analyse_to_folder` with
the responses already read (from an export file, or from the survey's database
by the survey's own export), so analysis never imports the survey.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from analysis.analyse import analyse
from analysis.cot import FILMED_RUNS, OUTSIDE_CLIPS, cot_of_filmed_runs, cot_of_outside_clips, read_cot
from analysis.defaults import DEFAULT_RESAMPLES, REAL_DOG
from analysis.footfalls import hildebrand_pngs
from analysis.outputs import write_outputs
from contracts.manifest import load_manifest
from contracts.responses import WITHDRAWN
from spinestudy.study import Study


@dataclass(frozen=True)
class AnalysisRun:
    """What an analysis wrote, and whom it counted."""

    out: Path
    files: tuple[str, ...]
    participants: int
    included: int
    excluded: int


def analyse_to_folder(
    responses: pd.DataFrame,
    stimuli_dir: Path,
    study: Study,
    out: Path,
    cot_file: Path | None = None,
    resamples: int = DEFAULT_RESAMPLES,
    seed: int | None = None,
    real_dog: str = REAL_DOG,
    questionnaires: pd.DataFrame | None = None,
) -> AnalysisRun:
    """Score the responses against the stimuli's manifest, test H1-H4 and write every output into `out`;
    with the questionnaires' answers, also the demographics and the familiarity groups."""
    manifest = load_manifest(stimuli_dir)
    cot = read_cot(cot_file) if cot_file else None
    filmed_cot, cot_notes = (None, []) if cot is not None else cot_of_filmed_runs(stimuli_dir)
    source = FILMED_RUNS
    if cot is None and filmed_cot is None:
        (filmed_cot, cot_notes), source = cot_of_outside_clips(stimuli_dir), OUTSIDE_CLIPS
    results = analyse(
        responses,
        manifest,
        study,
        cot=cot,
        n_resamples=resamples,
        seed=seed,
        real_dog=real_dog,
        filmed_cot=filmed_cot,
        filmed_source=source,
        questionnaires=questionnaires,
    )
    footfalls, notes = hildebrand_pngs(stimuli_dir)
    if WITHDRAWN in responses.attrs:
        notes = [
            f"{responses.attrs[WITHDRAWN]} participant(s) withdrew; their data were deleted and are not here.",
            *notes,
        ]
    names = write_outputs(results, study, out, notes=[*notes, *cot_notes], extra_images=footfalls)
    counts = results.hypotheses.participants
    return AnalysisRun(out, tuple(names), counts.total, counts.included, counts.excluded)
