"""`spinestudy analyse`: responses in, scores, hypothesis tests and report.html out."""

from __future__ import annotations

from pathlib import Path

import click

from analysis.analyse import DEFAULT_RESAMPLES, REAL_DOG, analyse as run_analysis
from analysis.cot import cot_of_filmed_runs, read_cot
from analysis.footfalls import hildebrand_pngs
from analysis.outputs import write_outputs
from analysis.responses import read_responses, read_responses_db
from spinestudy.errors import SpineStudyError
from spinestudy.study import DEFAULT_STUDY_FILE, load_study
from survey_app.manifest import load_manifest


@click.command()
@click.option("--db", "database_url", help="Survey database URL (sqlite:///… or postgresql://…).")
@click.option("--responses", "responses_file", type=click.Path(path_type=Path),
              help="An export from `spinestudy survey export` (.csv or .parquet).")
@click.option("--stimuli", "stimuli_dir", type=click.Path(path_type=Path), required=True,
              help="The stimuli folder holding manifest.json.")
@click.option("--cot", "cot_file", type=click.Path(path_type=Path), help="A sweep's cot.csv, for H2 and the CoT plot.")
@click.option("--study", "study_file", type=click.Path(path_type=Path), default=DEFAULT_STUDY_FILE, show_default=True)
@click.option("--out", type=click.Path(path_type=Path), required=True, help="Output folder.")
@click.option("--resamples", type=click.IntRange(10), default=DEFAULT_RESAMPLES, show_default=True,
              help="Bootstrap resamples (participants).")
@click.option("--seed", type=int, default=None, help="Bootstrap seed; default: the study's seed.")
@click.option("--real-dog", default=REAL_DOG, show_default=True, help="The strategy H3 calls real-dog.")
def analyse(
    database_url: str | None, responses_file: Path | None, stimuli_dir: Path, cot_file: Path | None,
    study_file: Path, out: Path, resamples: int, seed: int | None, real_dog: str,
) -> None:
    """Score naturalness, test H1-H4 and write tables, plots and report.html (docs/analysis.md)."""
    if (database_url is None) == (responses_file is None):
        raise SpineStudyError("give exactly one of --db URL or --responses FILE")
    study = load_study(study_file)
    manifest = load_manifest(stimuli_dir)
    responses = read_responses(responses_file) if responses_file else read_responses_db(database_url, study)
    cot = read_cot(cot_file) if cot_file else None
    filmed_cot, cot_notes = (None, []) if cot is not None else cot_of_filmed_runs(stimuli_dir)
    results = run_analysis(responses, manifest, study, cot=cot, n_resamples=resamples, seed=seed, real_dog=real_dog,
                           filmed_cot=filmed_cot)
    footfalls, notes = hildebrand_pngs(stimuli_dir)
    notes += cot_notes
    names = write_outputs(results, study, out, notes=notes, extra_images=footfalls)
    h = results.hypotheses
    click.echo(f"analysed {h['participants']['included']} of {h['participants']['total']} participants "
               f"({h['participants']['excluded']} excluded); wrote {', '.join(names)} to {out}")
