"""The participants' reasons: per strategy, how many "why" answers came with a most- or least-natural vote for it,
their most frequent words and a sample of them verbatim (reasons.csv, reason_examples.csv, the report).

A trial's one reason explains its answers as a whole, so it is counted for
the strategy voted most natural and for the one voted least natural. The
words are lower-cased runs of letters (an apostrophe inside a word kept),
without the stop words below and without the study's strategy names, which
say only which robot was meant.
"""

from __future__ import annotations

import re
from collections import Counter

import numpy as np
import pandas as pd

VOTES = {"most-natural": "most_natural_strategy", "least-natural": "least_natural_strategy"}
TOP_WORDS = 8
EXAMPLES = 3  # verbatim reasons per strategy and vote
REASON_COLUMNS = ["strategy", "vote", "votes", "reasons", "top_words"]
EXAMPLE_COLUMNS = ["strategy", "vote", "participant_id", "gait", "reason"]
_WORD = re.compile(r"[a-z]+(?:'[a-z]+)?")
# A short English stop list (function words and the survey's own question words): the reasons are a few
# words each, so a longer list would only remove content; no maintained list ships with the dependencies.
STOP_WORDS = frozenset(
    [
        "a",
        "about",
        "above",
        "after",
        "again",
        "against",
        "all",
        "am",
        "an",
        "and",
        "any",
        "are",
        "as",
        "at",
        "be",
        "because",
        "been",
        "before",
        "being",
        "below",
        "between",
        "both",
        "but",
        "by",
        "can",
        "could",
        "did",
        "do",
        "does",
        "doing",
        "down",
        "during",
        "each",
        "few",
        "for",
        "from",
        "further",
        "had",
        "has",
        "have",
        "having",
        "he",
        "her",
        "here",
        "hers",
        "herself",
        "him",
        "himself",
        "his",
        "how",
        "i",
        "if",
        "in",
        "into",
        "is",
        "it",
        "its",
        "itself",
        "just",
        "me",
        "more",
        "most",
        "my",
        "myself",
        "no",
        "nor",
        "not",
        "now",
        "of",
        "off",
        "on",
        "once",
        "only",
        "or",
        "other",
        "our",
        "ours",
        "ourselves",
        "out",
        "over",
        "own",
        "same",
        "she",
        "should",
        "so",
        "some",
        "such",
        "than",
        "that",
        "the",
        "their",
        "theirs",
        "them",
        "themselves",
        "then",
        "there",
        "these",
        "they",
        "this",
        "those",
        "through",
        "to",
        "too",
        "under",
        "until",
        "up",
        "very",
        "was",
        "we",
        "were",
        "what",
        "when",
        "where",
        "which",
        "while",
        "who",
        "whom",
        "why",
        "will",
        "with",
        "would",
        "you",
        "your",
        "yours",
        "yourself",
        "yourselves",
        "one",
        "ones",
        "seems",
        "seemed",
        "looks",
        "looked",
        "like",
        "robot",
        "robots",
        "left",
        "middle",
        "right",
        "natural",
        "naturally",
        "less",
        "least",
        "also",
        "much",
        "really",
    ]
)


def words(text: str, ignore: frozenset[str] = frozenset()) -> list[str]:
    """The content words of a reason, lower-cased, without stop words and `ignore`d words."""
    return [word for word in _WORD.findall(text.lower()) if word not in STOP_WORDS and word not in ignore]


def reason_tables(trials: pd.DataFrame, strategies: tuple[str, ...], seed: int) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(summary, examples) over the analysed trials; `strategies` in the report's order (baseline first)."""
    names = frozenset(word for strategy in strategies for word in _WORD.findall(strategy.lower()))
    rng = np.random.default_rng(seed)
    given = trials["reason"].fillna("").astype(str).str.strip()
    summary, examples = [], []
    for strategy in strategies:
        for vote, column in VOTES.items():
            voted = trials[column] == strategy
            with_reason = trials[voted & (given != "")]
            counted = Counter(word for text in with_reason["reason"] for word in words(str(text), names))
            top = ", ".join(
                f"{word} ({n})" for word, n in sorted(counted.items(), key=lambda x: (-x[1], x[0]))[:TOP_WORDS]
            )
            summary.append([strategy, vote, int(voted.sum()), len(with_reason), top])
            picked = rng.choice(len(with_reason), size=min(EXAMPLES, len(with_reason)), replace=False)
            for row in with_reason.iloc[np.sort(picked)].itertuples():
                examples.append([strategy, vote, row.participant_id, row.gait, str(row.reason).strip()])
    return pd.DataFrame(summary, columns=REASON_COLUMNS), pd.DataFrame(examples, columns=EXAMPLE_COLUMNS)
