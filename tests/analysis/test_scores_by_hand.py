"""Every score on a 4-participant study, against values worked out by hand.

The study: baseline fixed, strategies foot (F), stiffness (S), time-opt (T),
gaits walk and trot, one variant; each clip shows [a, fixed, b] for the pair
a < b. Participants answer with strategy names (converted to panels below).

P1   walk  F+S: F > fixed > S        trot  F+S: S > F > fixed
           F+T: T > F > fixed              F+T: F > fixed > T
           S+T: T > fixed > S              S+T: fixed > S > T   (interact S, not fixed)
P2   walk  F+S: fixed > S > F        trot  F+S: F > S > fixed
           F+T: most = least = T           F+T: fixed > T > F
           S+T: S > fixed > T              S+T: T > S > fixed
P3   walk  F+S: S > F > fixed        trot  F+S: fixed > F > S
           F+T: F > fixed > T              F+T: T > fixed > F
           S+T: T > S > fixed  (interact fixed, not T)
                                           S+T: S > T > fixed
P4   clicks the left panel for every question, 3 s per trial: excluded.

Baseline-relative trial scores (+1 above fixed, -1 below, 0 on most == least)
and participant means:
        walk F   S    T  | trot F   S    T  | all F     S     T
P1      (1,1)=1  (-1,-1)=-1 (1,1)=1 | (1,1)=1 (1,-1)=0 (-1,-1)=-1 | 4/4=1  -2/4=-.5  0/4=0
P2      (-1,0)=-.5 (-1,1)=0 (0,-1)=-.5 | (1,-1)=0 (1,1)=1 (-1,1)=0 | -1/4  2/4=.5  -1/4
P3      (1,1)=1  (1,1)=1 (-1,1)=0 | (-1,-1)=-1 (-1,1)=0 (1,1)=1 | 0  2/4=.5  2/4=.5
Study = mean of P1..P3: walk F 1.5/3=.5, S 0, T .5/3; trot F 0, S 1/3, T 0;
all F .75/3=.25, S .5/3, T .25/3.
"""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import numpy as np
import pandas as pd
import pytest

from analysis.analyse import Results, analyse
from contracts.manifest import PANELS, Manifest, load_manifest
from contracts.responses import RESPONSE_COLUMNS
from spinestudy.study import Study, parse_study
from tests.analysis.study_data import make_clips, write_stimuli

STRATEGIES = ("foot", "stiffness", "time-opt")
F, S, T, B = "foot", "stiffness", "time-opt", "fixed"
# (participant, gait, pair, most, least, interact) by strategy
ANSWERS = [
    ("P1", "walk", (F, S), F, S, F),
    ("P1", "walk", (F, T), T, B, T),
    ("P1", "walk", (S, T), T, S, T),
    ("P1", "trot", (F, S), S, B, S),
    ("P1", "trot", (F, T), F, T, F),
    ("P1", "trot", (S, T), B, T, S),
    ("P2", "walk", (F, S), B, F, B),
    ("P2", "walk", (F, T), T, T, T),
    ("P2", "walk", (S, T), S, T, S),
    ("P2", "trot", (F, S), F, B, F),
    ("P2", "trot", (F, T), B, F, B),
    ("P2", "trot", (S, T), T, B, T),
    ("P3", "walk", (F, S), S, B, S),
    ("P3", "walk", (F, T), F, T, F),
    ("P3", "walk", (S, T), T, B, B),
    ("P3", "trot", (F, S), B, S, B),
    ("P3", "trot", (F, T), T, F, T),
    ("P3", "trot", (S, T), S, B, S),
]


def _study() -> Study:
    return parse_study(
        {
            "study": {"name": "hand", "seed": 7, "baseline": B, "strategies": list(STRATEGIES), "variants": 1},
            "gaits": {"walk": {"vx": 0.3}, "trot": {"vx": 0.6}},
        }
    )


def _frame(manifest: Manifest) -> pd.DataFrame:
    clips = {(c.gait, c.triad.split(":")[1]): c for c in manifest.clips}
    start = datetime(2026, 3, 1, 10, tzinfo=UTC)
    rows = []
    answers = ANSWERS + [
        ("P4", g, pair, None, None, None) for g in ("walk", "trot") for pair in ((F, S), (F, T), (S, T))
    ]
    for i, (pid, gait, pair, most, least, interact) in enumerate(answers):
        clip = clips[(gait, "+".join(pair))]
        panel = {s: PANELS[k] for k, s in enumerate(clip.panels)}
        chosen = ["L", "L", "L"] if pid == "P4" else [panel[most], panel[least], panel[interact]]
        trial = i % 6
        step_s, answer_s = (3, 3) if pid == "P4" else (15, 12)
        begun = start + timedelta(hours=int(pid[1]), seconds=trial * step_s)
        rows.append(
            {
                "participant_id": pid,
                "platform": "prolific",
                "clip_id": clip.clip_id,
                "gait": gait,
                "triad": clip.triad,
                "trial_index": trial,
                "variant": 0,
                "panels": "|".join(clip.panels),
                "most_natural_panel": chosen[0],
                "least_natural_panel": chosen[1],
                "interact_panel": chosen[2],
                **{
                    f"{q}_strategy": clip.panels[PANELS.index(c)]
                    for q, c in zip(("most_natural", "least_natural", "interact"), chosen, strict=True)
                },
                "reason": "",
                "watched_to_end": True,
                "replays": 0,
                "answer_latency_s": 1.0,
                "started_at": begun.isoformat(),
                "answered_at": (begun + timedelta(seconds=answer_s)).isoformat(),
                "completed": True,
                "excluded": False,
                "exclusion_reason": "",
            }
        )
    return pd.DataFrame(rows, columns=list(RESPONSE_COLUMNS))


@pytest.fixture(scope="module")
def hand(tmp_path_factory: pytest.TempPathFactory) -> tuple[Results, pd.DataFrame]:
    root = write_stimuli(tmp_path_factory.mktemp("hand"), make_clips(("walk", "trot"), STRATEGIES, variants=1), 1)
    manifest = load_manifest(root)
    frame = _frame(manifest)
    return analyse(frame, manifest, _study(), n_resamples=200, seed=1, real_dog=F), frame


def _metric(results: Results, metric: str) -> pd.Series:
    rows = results.scores[results.scores["metric"] == metric]
    return rows.set_index(["gait", "strategy"])["value"]


def test_naturalness_matches_the_hand_computation(hand: tuple[Results, pd.DataFrame]) -> None:
    got = _metric(hand[0], "naturalness")
    expected = {
        ("walk", F): 0.5,
        ("walk", S): 0.0,
        ("walk", T): 0.5 / 3,
        ("trot", F): 0.0,
        ("trot", S): 1 / 3,
        ("trot", T): 0.0,
        ("all", F): 0.25,
        ("all", S): 0.5 / 3,
        ("all", T): 0.25 / 3,
    }
    assert got.to_dict() == pytest.approx(expected)
    n = hand[0].scores.query("metric == 'naturalness'")["n"]
    assert (n == 3).all()  # three included participants, P4 excluded


def test_the_papers_scale_is_half_the_rank_difference(hand: tuple[Results, pd.DataFrame]) -> None:
    # ((most - least)_s - (most - least)_fixed) / 2, rank values top +1, middle 0, bottom -1; walk:
    # P1  F+S: F > fixed > S -> F +.5, S -.5   F+T: T > F > fixed -> F +.5, T +1   S+T: T > fixed > S -> S -.5, T +.5
    # P2  F+S: fixed > S > F -> F -1, S -.5    F+T: most = least -> F 0, T 0       S+T: S > fixed > T -> S +.5, T -.5
    # P3  F+S: S > F > fixed -> F +.5, S +1    F+T: F > fixed > T -> F +.5, T -.5  S+T: T > S > fixed -> S +.5, T +1
    # participant means F (.5, -.5, .5), S (-.5, 0, .75), T (.75, -.25, .25); study F .5/3, S .25/3, T .75/3:
    # the order is T > F > S, where the project's sign scale gives F > T > S
    got = _metric(hand[0], "naturalness_paper").loc["walk"]
    assert got.to_dict() == pytest.approx({F: 0.5 / 3, S: 0.25 / 3, T: 0.75 / 3})


def test_votes_halve_the_baseline(hand: tuple[Results, pd.DataFrame]) -> None:
    # walk most: F {P1 F+S, P3 F+T} 2; S {P2 S+T, P3 F+S} 2; T {P1 F+T, P1 S+T, P2 F+T, P3 S+T} 4; fixed 1 -> 0.5
    # walk least: F {P2 F+S} 1; S {P1 F+S, P1 S+T} 2; T {P2 F+T, P2 S+T, P3 F+T} 3; fixed 3 -> 1.5
    # trot most: F 2, S 2, T 2, fixed 3 -> 1.5; trot least: F 2, S 1, T 2, fixed 4 -> 2
    most = _metric(hand[0], "most_votes")
    least = _metric(hand[0], "least_votes")
    assert most.loc["walk"].to_dict() == {B: 0.5, F: 2, S: 2, T: 4}
    assert least.loc["walk"].to_dict() == {B: 1.5, F: 1, S: 2, T: 3}
    assert most.loc["trot"].to_dict() == {B: 1.5, F: 2, S: 2, T: 2}
    assert least.loc["trot"].to_dict() == {B: 2, F: 2, S: 1, T: 2}
    assert most.loc["all"].to_dict() == {B: 2, F: 4, S: 4, T: 6}


def test_best_worst_divides_by_appearances(hand: tuple[Results, pd.DataFrame]) -> None:
    # (most - least) / appearances: each strategy is shown 6 times per gait, fixed 9 (unhalved)
    got = _metric(hand[0], "best_worst")
    expected = {
        ("walk", F): 1 / 6,
        ("walk", S): 0.0,
        ("walk", T): 1 / 6,
        ("walk", B): (1 - 3) / 9,
        ("trot", F): 0.0,
        ("trot", S): 1 / 6,
        ("trot", T): 0.0,
        ("trot", B): (3 - 4) / 9,
        ("all", F): 1 / 12,
        ("all", S): 1 / 12,
        ("all", T): 1 / 12,
        ("all", B): (4 - 7) / 18,
    }
    assert got.to_dict() == pytest.approx(expected)


def test_sign_test_counts_participants_not_votes(hand: tuple[Results, pd.DataFrame]) -> None:
    # all-gait participant scores: F (1, -.25, 0) -> 1 up, 1 down; S (-.5, .5, .5) -> 2 up, 1 down;
    # T (0, -.25, .5) -> 1 up, 1 down. Two-sided binomial: P(X<=1 | 2) *2 = 1; 2 of 3 -> 1.
    rows = hand[0].scores.query("metric == 'sign_test_p' and gait == 'all'").set_index("strategy")
    assert rows["n"].to_dict() == {F: 2, S: 3, T: 2}
    assert rows["value"].to_dict() == pytest.approx({F: 1.0, S: 1.0, T: 1.0})


def test_exclusion_names_every_rule_broken(hand: tuple[Results, pd.DataFrame]) -> None:
    table = hand[0].exclusions.set_index("participant_id")
    # P4: most == least in 6 >= 3 trials, 6 x 3 s + 3 s = 18 s < 0.5 x 60 s, left panel in 6/6 >= 90 %
    assert table.loc["P4", "reason"] == "same-most-least;speeder;position-lining"
    assert table["excluded"].to_dict() == {"P1": False, "P2": False, "P3": False, "P4": True}
    removed = {r.rule: r.removed for r in hand[0].hypotheses.exclusion_rules}
    assert removed == {
        "same-most-least": 1,
        "not-watched": 0,
        "speeder": 1,
        "missing-timing": 0,
        "position-lining": 1,
        "duplicate-platform-id": 0,
        "failed-attention": 0,
    }


def test_h1_share_of_interact_equal_to_most(hand: tuple[Results, pd.DataFrame]) -> None:
    # disagreements: P1 trot S+T and P3 walk S+T -> 16 of 18
    h1 = hand[0].hypotheses.H1
    assert (h1.agree, h1.trials) == (16, 18)
    assert h1.share == pytest.approx(16 / 18)
    assert h1.ci_low <= 16 / 18 <= h1.ci_high


def test_position_shares(hand: tuple[Results, pd.DataFrame]) -> None:
    # most-natural panels of P1..P3 (clips show [a, fixed, b]): P1 L M R = 2 1 3, P2 2 2 2, P3 2 1 3
    rows = hand[0].position_bias.query("gait == 'all' and metric == 'most_share'").set_index("panel")["value"]
    assert rows.to_dict() == pytest.approx({"L": 6 / 18, "M": 4 / 18, "R": 8 / 18})


def test_plackett_luce_solves_its_score_equations(hand: tuple[Results, pd.DataFrame]) -> None:
    # At the MLE every strategy's observed choices equal their expected number:
    # sum over choice sets containing i of [i chosen] == sum of exp(θ_i) / Σ_S exp(θ).
    results, _frame = hand
    theta = _metric(results, "pl_utility").loc["walk"]
    assert theta[B] == 0.0
    ranked = [a for a in ANSWERS if a[1] == "walk" and a[3] != a[4]]
    sets = []
    for _, _, (a, b), most, least, _ in ranked:
        middle = ({a, b, B} - {most, least}).pop()
        sets += [((most, middle, least), most), ((middle, least), middle)]
    for item in (F, S, T):
        observed = sum(chosen == item for _, chosen in sets)
        expected = sum(
            np.exp(theta[item]) / sum(np.exp(theta[x]) for x in members) for members, _ in sets if item in members
        )
        assert expected == pytest.approx(observed, abs=1e-6)


def test_bootstrap_resamples_participants_not_votes() -> None:
    # two participants scoring +1 and -1 on every trial: a resampled mean of participant scores
    # can only be -1, 0 or +1 (prob. 1/4, 1/2, 1/4); resampling single votes would give many more values
    from analysis import bootstrap

    weights = bootstrap.resample_weights(2, 4000, np.random.default_rng(0))
    means = bootstrap.ratio(np.array([[1.0], [-1.0]]), np.ones((2, 1)), weights)[:, 0]
    values, counts = np.unique(means, return_counts=True)
    assert values.tolist() == [-1.0, 0.0, 1.0]
    np.testing.assert_allclose(counts / 4000, [0.25, 0.5, 0.25], atol=0.03)
    assert (weights.sum(axis=1) == 2).all()


def test_h3_h4_ranks(hand: tuple[Results, pd.DataFrame]) -> None:
    # all gaits: F .25 > S .167 > T .083 > fixed 0, so the "real dog" (F here) ranks 1st and fixed last;
    # trot: S 1/3 > F = T = fixed = 0, ranks count only strictly better strategies: F and fixed rank 2nd
    h = hand[0].hypotheses
    assert h.H3.per_gait["all"].rank == 1
    assert (h.H4.per_gait["all"].rank, h.H4.per_gait["all"].of) == (4, 4)
    assert h.H3.per_gait["trot"].rank == 2 and h.H4.per_gait["trot"].rank == 2
    assert h.reliability == {}  # three participants are too few to split
