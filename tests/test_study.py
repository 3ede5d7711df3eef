"""The study file is validated on load with messages that name the field."""

from pathlib import Path

import pytest

from spinestudy.errors import SpineStudyError
from spinestudy.study import load_study

SHIPPED = Path(__file__).resolve().parents[1] / "data" / "study.toml"


def test_shipped_study_reproduces_the_paper() -> None:
    study = load_study(SHIPPED)
    assert study.baseline == "fixed"
    assert len(study.strategies) == 4
    assert {g: (c.vx, c.wz) for g, c in study.gaits.items()} == {
        "walk": (0.3, 0.0),
        "trot": (0.6, 0.0),
        "turn": (0.3, -0.5),
    }
    assert study.exclusion.same_most_least_min_trials == 3


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("vx = 0.6", "vx = nan"), "gaits.trot.vx: Input should be a finite number, got nan"),
        (
            ('most_least_policy = "warn"', 'most_least_policy = "maybe"'),
            "survey.most_least_policy: Input should be 'block', 'warn' or 'allow'",
        ),
        (("duration_s = 10.0", "duration_s = -1.0"), "study.duration_s: Input should be greater than 0, got -1.0"),
        (("[render]", "[render]\ncolour = 1"), "unknown key 'render.colour'"),
        (("seed = 24607", 'seed = "x"'), "study.seed: Input should be a valid integer, got 'x'"),
        (
            ("min_screen_width_px = 800", 'min_screen_width_px = "800"'),
            "survey.min_screen_width_px: Input should be a valid integer, got '800'",
        ),
        (
            ("allow_anonymous = false", "allow_anonymous = 1"),
            "survey.allow_anonymous: Input should be a valid boolean, got 1",
        ),
        (
            ('baseline = "fixed"', 'baseline = "foot"'),
            "study.baseline 'foot' must not also be listed in study.strategies",
        ),
    ],
)
def test_bad_study_is_rejected_with_the_field_named(tmp_path: Path, edit: tuple[str, str], message: str) -> None:
    bad = tmp_path / "study.toml"
    bad.write_text(SHIPPED.read_text().replace(*edit, 1))
    with pytest.raises(SpineStudyError) as err:
        load_study(bad)
    assert message in str(err.value)
    assert str(bad) in str(err.value)


def test_missing_study_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(SpineStudyError, match="study file not found"):
        load_study(tmp_path / "none.toml")


def test_unreadable_or_undecodable_study_file_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SpineStudyError, match=r"cannot read study file .*: Is a directory"):
        load_study(tmp_path)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe[study]")
    with pytest.raises(SpineStudyError, match=r"binary\.toml is not valid TOML"):
        load_study(binary)


def test_the_arm_key_has_its_older_name_compat_too(tmp_path: Path) -> None:
    text = SHIPPED.read_text()
    assert "arm =" not in text and "compat =" not in text  # the shipped study takes the default arm
    for key in ("arm", "compat"):
        path = tmp_path / f"{key}.toml"
        path.write_text(text.replace("[study]\n", f'[study]\n{key} = "original"\n', 1))
        assert load_study(path).study.arm == "original"
    both = tmp_path / "both.toml"
    both.write_text(text.replace("[study]\n", '[study]\narm = "none"\ncompat = "none"\n', 1))
    with pytest.raises(SpineStudyError, match=r"unknown key 'study\.compat'"):  # one of the two names, not both
        load_study(both)
