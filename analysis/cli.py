"""`spinestudy power`: how many participants a study needs (`spinestudy analyse` composes the survey's export
with analysis, so it lives in spinestudy/commands.py)."""

from __future__ import annotations

import json
from pathlib import Path

import click

from spinestudy.errors import SpineStudyError
from spinestudy.options import stimuli_option, study_option
from spinestudy.study import load_study


@click.command()
@click.option(
    "--preferences",
    "preferences_file",
    type=click.Path(path_type=Path),
    help="A preferences TOML (spinestudy docs analysis) describing the participants to expect.",
)
@click.option(
    "--responses",
    "responses_file",
    type=click.Path(path_type=Path),
    help="A pilot's export (.csv or .parquet): the participants are fitted to it.",
)
@stimuli_option("The stimuli folder holding manifest.json: the design every simulated participant sees.", required=True)
@study_option
@click.option(
    "--delta",
    "deltas",
    type=float,
    multiple=True,
    required=True,
    help="Naturalness score to detect against the baseline, in (-1, 1); repeat for several.",
)
@click.option(
    "--gait",
    default=None,
    help="The gait of the effect, or 'all' for the score over all gaits. Default: the study's first gait.",
)
@click.option("--strategy", default=None, help="The strategy whose score is Δ. Default: the study's first.")
@click.option(
    "--studies", type=click.IntRange(20), default=200, show_default=True, help="Simulated studies per sample size."
)
@click.option(
    "--resamples",
    type=click.IntRange(50),
    default=400,
    show_default=True,
    help="Bootstrap resamples per simulated study.",
)
@click.option(
    "--max-participants", type=click.IntRange(6), default=1000, show_default=True, help="Largest sample size tried."
)
@click.option("--seed", type=int, default=None, help="Default: the study's seed.")
@click.option("--out", type=click.Path(path_type=Path), required=True, help="Output folder (power.csv, power.png).")
def power(
    preferences_file: Path | None,
    responses_file: Path | None,
    stimuli_dir: Path,
    study_file: Path,
    deltas: tuple[float, ...],
    gait: str | None,
    strategy: str | None,
    studies: int,
    resamples: int,
    max_participants: int,
    seed: int | None,
    out: Path,
) -> None:
    """Participants needed to detect a naturalness difference at 80 % power, by simulated studies (docs/analysis.md)."""
    import numpy as np  # the analysis loads SciPy and pandas: only once the command runs, not for --help
    import pandas as pd

    from analysis.analyse import analyse as run_analysis
    from analysis.outputs import png, write_folder
    from analysis.plots import power_curves
    from analysis.power import TARGET_POWER, Effect, power_curve, preferences_from_results
    from analysis.responses import read_responses
    from contracts.manifest import load_manifest
    from contracts.preferences import load_preferences

    if (preferences_file is None) == (responses_file is None):
        raise SpineStudyError("give exactly one of --preferences FILE or --responses FILE (a pilot export)")
    study = load_study(study_file)
    manifest = load_manifest(stimuli_dir)
    if responses_file is not None:
        pilot = run_analysis(read_responses(responses_file), manifest, study, n_resamples=200, seed=seed)
        h = pilot.hypotheses
        excluded = h.participants.excluded / h.participants.total
        prefs = preferences_from_results(pilot.scores, pilot.position_bias, h.H1.share, excluded, study)
        source = f"fitted to the pilot {responses_file} ({h.participants.included} analysed participants)"
    else:
        assert preferences_file is not None  # exactly one of the two, checked above
        prefs = load_preferences(preferences_file)
        prefs.check_covers(tuple(study.gaits), (study.baseline, *study.strategies))
        excluded = prefs.careless_share
        source = f"from {preferences_file}"
    rng = np.random.default_rng(study.seed if seed is None else seed)
    effects = [Effect(gait or next(iter(study.gaits)), strategy or study.strategies[0], d) for d in deltas]
    curves = [
        power_curve(manifest, study, prefs, e, studies, resamples, max_participants, excluded, rng) for e in effects
    ]
    table = pd.concat([c.rows() for c in curves], ignore_index=True)
    summary = {
        "participants": source,
        "excluded_share": excluded,
        "target_power": TARGET_POWER,
        "studies": studies,
        "resamples": resamples,
        "effects": [
            {
                "gait": c.effect.gait,
                "strategy": c.effect.strategy,
                "delta": c.effect.delta,
                "analysed_participants_needed": c.needed,
                "recruit": c.recruit,
            }
            for c in curves
        ],
    }
    names = write_folder(
        out,
        {
            "power.csv": table.to_csv(index=False),
            "power.png": png(power_curves(curves)),
            "power.json": json.dumps(summary, indent=2) + "\n",
        },
    )
    click.echo(f"participants {source}; {excluded:.0%} expected to be excluded")
    for c in curves:
        where = f"{c.effect.gait}/{c.effect.strategy}"
        if c.needed is None:
            click.echo(
                f"Δ {c.effect.delta:+.2f} ({where}): {TARGET_POWER:.0%} power not reached with "
                f"{c.participants[-1]} analysed participants (power {c.power[-1]:.0%}); raise --max-participants"
            )
        else:
            click.echo(
                f"Δ {c.effect.delta:+.2f} ({where}): {TARGET_POWER:.0%} power at {c.needed} analysed "
                f"participants; recruit {c.recruit}"
            )
    click.echo(f"wrote {', '.join(names)} to {out}")
