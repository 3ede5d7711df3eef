"""The report's Method section, written from what the analysis ran: one source for the words.

Each paragraph takes its facts (the fitter, the interval method, the number of
resamples, the rules applied, where H2's CoT came from) from the modules that
did the work and from the run's own summary, so the page cannot claim a method
the code did not use. hypotheses.json carries the same paragraphs.
"""

from __future__ import annotations

from analysis import bootstrap, plackett_luce
from analysis.hypotheses import H2Result
from analysis.summary import Summary


def paragraphs(summary: Summary) -> list[tuple[str, str]]:
    """(title, text) per paragraph, from an analysis' summary (hypotheses.json's contents)."""
    boot = summary.bootstrap
    applied = [r.rule for r in summary.exclusion_rules if r.applied]
    h2 = summary.H2
    return [
        (
            "Baseline-relative naturalness (the headline)",
            "A trial's answers rank its three panels: most natural > the unchosen panel > least natural. A "
            "strategy shown with the baseline scores +1 in that trial if it ranks above the baseline and −1 if "
            "below; a trial whose most- and least-natural answers name the same panel scores 0. A participant's "
            "score is the mean over their trials showing the strategy, the study's the mean over the analysed "
            "participants, per gait and over all gaits: −1 to 1, positive meaning more natural than the baseline, "
            "whose own score is 0 by definition.",
        ),
        (
            "The paper's score",
            "Half the rank difference: with rank values +1 (most natural), 0 and −1 (least), a trial scores "
            "((most − least) of the strategy − (most − least) of the baseline) / 2; averaged like the headline.",
        ),
        (
            "Votes",
            "Most- and least-natural answers per strategy, the baseline's halved because it is in every triad, "
            "twice as often as any other strategy; best–worst is (most − least votes) / appearances.",
        ),
        ("Plackett–Luce utilities", plackett_luce.METHOD),
        (
            "Ranking",
            "Each gait's line ranks by the Plackett–Luce utility where every strategy of the gait is ranked by "
            "it (a strategy ranked first in every trial counts as the top), else by the headline naturalness; "
            "the headline table gives both ranks, each beside the score it ranks.",
        ),
        (
            "Uncertainty",
            f"{bootstrap.METHOD} {boot.resamples} resamples of participants ({boot.ci:.0%} intervals). "
            "The sign test asks whether more participants score a strategy above the baseline than below. "
            "Split-half reliability is the mean Spearman correlation of the naturalness ranking between random "
            "halves of the participants, with the Spearman–Brown step-up.",
        ),
        (
            "Exclusions",
            "Rules applied: " + (", ".join(applied) if applied else "none") + " (the table above says what each "
            "means and how many participants it removed); excluded participants' trials are not analysed.",
        ),
        (
            "Efficiency (H2)",
            f"CoT: {h2.cot_source}." if isinstance(h2, H2Result) else f"Not tested: {h2.note}.",
        ),
        (
            "Achieved power",
            "The share of studies of this size, simulated from preferences fitted to this one (its per-gait "
            "Plackett–Luce utilities, position effects and would-interact agreement), whose naturalness interval "
            "excludes 0.",
        ),
    ]
