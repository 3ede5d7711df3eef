"""The stimulus design: every pair once per gait, panel positions counterbalanced, reproducible."""

import pytest

from render.design import Clip, describe_balance, make_design, position_counts, validate_design, variant_order
from spinestudy.errors import SpineStudyError
from spinestudy.study import load_study


@pytest.fixture(scope="module")
def study():
    return load_study()


@pytest.fixture(scope="module")
def design(study):
    return make_design(study)


def test_four_strategies_and_three_gaits_give_eighteen_triads(study, design) -> None:
    triads = {clip.triad for clip in design}
    assert len(triads) == 18  # C(4,2) x 3
    assert len(design) == 18 * study.variants
    assert len({clip.clip_id for clip in design}) == len(design)
    assert "walk:foot+stiffness" in triads


def test_every_clip_shows_its_pair_beside_the_baseline(design) -> None:
    for clip in design:
        assert sorted(clip.panels) == sorted([*clip.pair, "fixed"])
        assert clip.clip_id == f"{clip.gait}-{clip.pair[0]}-{clip.pair[1]}-v{clip.variant}"


def test_positions_are_exactly_balanced_in_every_gait_and_variant(study, design) -> None:
    # per gait: 6 triads, the baseline in all of them -> 2 per position; each strategy in 3 -> 1 per position
    for (gait, variant), table in position_counts(design).items():
        assert table["fixed"] == [2, 2, 2], (gait, variant)
        for name in study.strategies:
            assert table[name] == [1, 1, 1], (gait, variant, name)
    assert describe_balance(design)[0].startswith("walk v0 (left/middle/right): fixed 2/2/2")


def test_variants_put_each_strategy_of_a_triad_in_every_position(design) -> None:
    by_triad: dict[str, list[tuple[str, ...]]] = {}
    for clip in design:
        by_triad.setdefault(clip.triad, []).append(clip.panels)
    for orders in by_triad.values():
        for position in range(3):
            assert len({order[position] for order in orders}) == 3


def test_variant_orders_rotate_then_mirror() -> None:
    order = ("a", "b", "c")
    assert [variant_order(order, v) for v in range(6)] == [
        ("a", "b", "c"), ("b", "c", "a"), ("c", "a", "b"),
        ("c", "b", "a"), ("b", "a", "c"), ("a", "c", "b"),
    ]  # fmt: skip


def test_design_is_deterministic_for_a_seed(study, design) -> None:
    assert make_design(study) == design
    others = [make_design(study.with_study(seed=seed)) for seed in (1, 2, 3)]
    assert any(other != design for other in others)


def test_three_strategies_are_balanced_as_evenly_as_possible(study) -> None:
    small = study.with_study(strategies=("foot", "stiffness", "time-opt"), variants=1)
    clips = make_design(small)
    assert len(clips) == 3 * 3
    for table in position_counts(clips).values():
        assert table["fixed"] == [1, 1, 1]
        assert all(sorted(table[name]) == [0, 1, 1] for name in small.strategies)


def test_a_repeated_pair_fails_validation(study, design) -> None:
    broken = list(design)
    broken[1] = Clip(design[0].gait, design[0].pair, design[0].variant, design[0].panels)
    with pytest.raises(SpineStudyError, match="each pair once per gait"):
        validate_design(broken, study)


def test_an_unbalanced_design_fails_validation(study, design) -> None:
    walk = [clip for clip in design if clip.gait == "walk" and clip.variant == 0]
    baseline_left = [Clip(c.gait, c.pair, c.variant, ("fixed", *c.pair)) for c in walk]
    one_gait = study.with_study(variants=1).model_copy(update={"gaits": {"walk": study.gaits["walk"]}})
    with pytest.raises(SpineStudyError, match="unbalanced: fixed in walk variant 0 has positions \\[6, 0, 0\\]"):
        validate_design(baseline_left, one_gait)
