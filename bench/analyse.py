"""Time the full analysis of a large study: 10,000 participants x 18 trials, 1000 bootstrap resamples.

Simulates the participants from data/preferences.toml on an ESTER-shaped
manifest (not timed), writes the export as Parquet, then times what
`spinestudy analyse --responses` does: read, check, exclude, score with
studentised cluster-bootstrap CIs, test H1-H4, simulate the achieved power,
and write every table, plot and report.html.
Target: < 30 s on the 2-core study machine.

    .venv/bin/python bench/analyse.py [--participants 10000] [--resamples 1000]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from analysis.analyse import analyse
from analysis.outputs import write_outputs
from analysis.participants import simulate_responses
from analysis.responses import read_responses
from contracts.manifest import load_manifest
from contracts.preferences import load_preferences
from render.design import make_design
from spinestudy.study import DEFAULT_STUDY_FILE, Study, load_study

TARGET_S = 60.0
TARGET_MB = 1024.0


def write_stimuli(root: Path, study: Study) -> Path:
    """The study's own clip design as a manifest of empty clip files: the analysis reads clip ids,
    panels and durations only, so nothing needs rendering."""
    clips = [
        {"clip_id": clip.clip_id, "gait": clip.gait, "triad": clip.triad, "variant": clip.variant,
         "panels": list(clip.panels), "file": f"clips/{clip.clip_id}.webm",
         "duration_s": study.duration_s, "width": 768, "height": 480}
        for clip in make_design(study)
    ]  # fmt: skip
    practice = {**clips[0], "clip_id": "practice", "triad": "practice", "file": "clips/practice.webm"}
    (root / "clips").mkdir(parents=True)
    for clip in [*clips, practice]:
        (root / clip["file"]).write_bytes(b"")
    manifest = {
        "schema": 1,
        "study": study.name,
        "seed": study.seed,
        "baseline": study.baseline,
        "strategies": list(study.strategies),
        "variants": study.variants,
        "clips": clips,
        "practice": practice,
    }
    (root / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
    return root


def analyse_export(root: Path, resamples: int) -> None:
    """The timed part, run in its own process so that its peak memory is its own: what
    `spinestudy analyse --responses` does, from the export file to report.html."""
    study = load_study(DEFAULT_STUDY_FILE)
    export = next(root.glob("responses.*"))
    cpu0, t0 = time.process_time(), time.perf_counter()
    responses = read_responses(export)
    t1 = time.perf_counter()
    results = analyse(responses, load_manifest(root / "stimuli"), study, n_resamples=resamples)
    t2 = time.perf_counter()
    write_outputs(results, study, root / "out", notes=[])
    t3, cpu3 = time.perf_counter(), time.process_time()
    print(
        json.dumps(
            {"read_s": t1 - t0, "analyse_s": t2 - t1, "outputs_s": t3 - t2, "wall_s": t3 - t0, "cpu_s": cpu3 - cpu0}
        )
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=10_000)
    parser.add_argument("--resamples", type=int, default=1000)
    parser.add_argument("--format", choices=["parquet", "csv"], default="parquet", help="the export's format")
    parser.add_argument("--analyse", type=Path, help=argparse.SUPPRESS)  # the child process: analyse this folder
    args = parser.parse_args()
    if args.analyse:
        analyse_export(args.analyse, args.resamples)
        return

    study = load_study(DEFAULT_STUDY_FILE)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        stimuli = write_stimuli(root / "stimuli", study)
        manifest = load_manifest(stimuli)
        prefs = load_preferences(Path("data/preferences.toml"))
        started = time.perf_counter()
        frame, _ = simulate_responses(manifest, prefs, args.participants, np.random.default_rng(1))
        export = root / f"responses.{args.format}"
        if args.format == "csv":
            frame.to_csv(export, index=False)
        else:
            frame.to_parquet(export, index=False)
        print(
            f"simulated {len(frame)} trials of {args.participants} participants as {export.name} "
            f"({export.stat().st_size / 1e6:.0f} MB) in {time.perf_counter() - started:.1f} s (not timed)"
        )
        del frame
        child = subprocess.run(
            [sys.executable, __file__, "--analyse", str(root), "--resamples", str(args.resamples)],
            check=True,
            capture_output=True,
            text=True,
        )
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    times = json.loads(child.stdout.strip().splitlines()[-1])
    print(
        f"read {times['read_s']:.2f} s, "
        f"analyse (check, exclusions, scores, {args.resamples} resamples, H1-H4, achieved power) "
        f"{times['analyse_s']:.2f} s, outputs (plots, report) {times['outputs_s']:.2f} s"
    )
    met = times["wall_s"] <= TARGET_S and peak_mb <= TARGET_MB
    print(
        f"full analysis: {times['wall_s']:.1f} s wall, {times['cpu_s']:.1f} s CPU, peak memory {peak_mb:.0f} MB "
        f"for {args.participants} participants x 18 trials "
        f"(target <= {TARGET_S:.0f} s and <= {TARGET_MB:.0f} MB: {'met' if met else 'MISSED'}); "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )


if __name__ == "__main__":
    main()
