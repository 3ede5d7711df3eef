"""Fit the Plackett–Luce utilities of a large study two ways: choix's I-LSR and analysis.plackett_luce's batched Newton.

The study: 10,000 participants from data/preferences.toml on the study's own
clip design (not timed), its walk trials ranked. Printed per method: the time
of one fit of the point estimate, of 1000 bootstrap resamples (choix has no
weights, so each resample is one more fit on the resampled trials; it is timed
on 20 and scaled), and the largest difference between the two estimates.

    .venv/bin/python bench/plackett_luce.py [--participants 10000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import choix  # noqa: E402
import numpy as np  # noqa: E402

from analysis import bootstrap, plackett_luce  # noqa: E402
from analysis.participants import simulate_rankings  # noqa: E402
from contracts.manifest import load_manifest  # noqa: E402
from contracts.preferences import load_preferences  # noqa: E402
from spinestudy.study import DEFAULT_STUDY_FILE, load_study  # noqa: E402

_SPEC = importlib.util.spec_from_file_location("bench_analysis", Path(__file__).parent / "analysis.py")
assert _SPEC is not None and _SPEC.loader is not None
_BENCH_ANALYSIS = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(_BENCH_ANALYSIS)  # its ESTER-shaped manifest of empty clips
write_stimuli = _BENCH_ANALYSIS.write_stimuli

RESAMPLES = 1000
CHOIX_RESAMPLES_TIMED = 20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=3, help="alternating rounds of both methods")
    args = parser.parse_args()

    study = load_study(DEFAULT_STUDY_FILE)
    with tempfile.TemporaryDirectory() as tmp:
        manifest = load_manifest(write_stimuli(Path(tmp) / "stimuli", study))
    prefs = load_preferences(Path("data/preferences.toml"))
    rng = np.random.default_rng(1)
    r = simulate_rankings(manifest, prefs, args.participants, rng, study.strategies, tuple(study.gaits))
    keep = ~r.conflict & (r.gait == 0)
    ordered, person = r.ordered_strategies(keep), r.participant[keep]
    n_items = len(r.strategies)
    weights = bootstrap.resample_weights(args.participants, RESAMPLES, rng)
    print(f"{args.participants} participants, {int(keep.sum())} ranked {r.gaits[0]} trials, {n_items} strategies")

    for round_ in range(args.repeats):
        t0 = time.perf_counter()
        counts = plackett_luce.tally(person, ordered, args.participants, n_items)
        newton = plackett_luce.fit(n_items, counts, fixed=0)
        t1 = time.perf_counter()
        plackett_luce.fit_resamples(
            n_items, counts.events, plackett_luce.resampled_counts(counts.counts, weights), 0, start=newton
        )
        t2 = time.perf_counter()
        reference = choix.ilsr_rankings(n_items, [tuple(row) for row in ordered.tolist()], tol=1e-10)
        reference -= reference[0]
        t3 = time.perf_counter()
        for w in weights[:CHOIX_RESAMPLES_TIMED]:
            drawn = np.repeat(np.arange(person.size), w[person].astype(int))
            choix.ilsr_rankings(n_items, [tuple(row) for row in ordered[drawn].tolist()], tol=1e-10)
        t4 = time.perf_counter()
        choix_resamples = (t4 - t3) * RESAMPLES / CHOIX_RESAMPLES_TIMED
        print(
            f"round {round_ + 1}: batched Newton fit {t1 - t0:.3f} s, {RESAMPLES} resamples {t2 - t1:.2f} s; "
            f"choix I-LSR fit {t3 - t2:.3f} s, {RESAMPLES} resamples {choix_resamples:.0f} s "
            f"(from {CHOIX_RESAMPLES_TIMED}); max |difference| {np.abs(newton - reference).max():.1e}"
        )


if __name__ == "__main__":
    main()
