"""The report's sections on what participants said about themselves and the robots: the reasons, the
demographics and the exploratory questionnaire groups, as (title, text, tables) for `report.render`.

Every cell is participants' own text at worst, and the report escapes every
table (`report._html`), so a reason reading `<script>` shows as that text.
"""

from __future__ import annotations

import pandas as pd

from analysis.analyse import Results

Section = tuple[str, str, list[tuple[str, pd.DataFrame]], list[str]]  # title, text, tables, figures


def answer_sections(results: Results) -> list[Section]:
    sections: list[Section] = [
        (
            "The participants' reasons",
            "Each trial's optional “why?” answer, counted for the strategy voted most natural and for the one "
            "voted least natural; the most frequent words leave out stop words and the strategies' names. "
            "The examples are drawn at random (the analysis' seed) and shown as written.",
            [
                ("Why answers per strategy and vote", results.reasons),
                ("Examples, verbatim", results.reason_examples),
            ],
            [],
        )
    ]
    if results.demographics is not None:
        sections.append(
            (
                "Participants",
                "The questionnaire answers of the analysed participants (excluded participants are left out); "
                "a share is of those who answered the page.",
                [("", results.demographics)],
                [],
            )
        )
    if results.familiarity is not None:
        sections.append(
            (
                "Naturalness by questionnaire group (exploratory)",
                "Exploratory: each single-choice or Likert item splits the analysed participants by their "
                "answer, and each strategy's naturalness (each participant's own, pooled over gaits, −1 to 1 "
                "against the baseline) is compared between the groups by a two-sided rank test. Nothing is "
                "corrected for the many comparisons, so a small p here is a question for a new study, not a "
                "finding."
                if not results.familiarity.empty
                else "No item split the analysed participants into two groups of at least two.",
                [("", results.familiarity)],
                [],
            )
        )
    if results.godspeed is not None:
        reliability, means, correlations = results.godspeed
        sections.append(
            (
                "Ratings of each strategy's robot (Godspeed)",
                "Each strategy's robot was shown alone after the trials and rated on each sub-scale's items "
                "(1 to 5). Reliability is Cronbach's alpha over the ratings with every item answered, with "
                "Feldt's 95% interval; a rating's score is the mean of its items; the means carry 95% "
                "cluster-bootstrap intervals (participants resampled). The correlation is Pearson's r across "
                "strategies between a sub-scale's means and a naturalness score (the baseline at 0), per gait "
                "and over all gaits.",
                [
                    ("Reliability (Cronbach's alpha)", reliability),
                    ("Mean rating per strategy", means),
                    ("Correlation with the naturalness scores", correlations),
                ],
                ["godspeed.png"],
            )
        )
    return sections
