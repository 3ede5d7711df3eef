"""The typed configuration layer: unknown keys, wrong types and non-finite numbers are one clear line."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from spinestudy.config import Bool, ConfigModel, Float, Int, Str, load_config, parse_config
from spinestudy.errors import SpineStudyError


class Render(ConfigModel):
    width_px: Int = 640
    fps: Int = 30


class Example(ConfigModel):
    name: Str
    gain: Float
    enabled: Bool = False
    lift_m: tuple[Float, Float] = (0.03, 0.05)
    render: Render = Render()


def test_a_valid_table_becomes_a_frozen_model() -> None:
    config = parse_config({"name": "a", "gain": 32, "lift_m": [0.1, 0.2], "render": {"fps": 60}}, Example, "x.toml")
    assert config.gain == 32.0 and isinstance(config.gain, float)
    assert config.lift_m == (0.1, 0.2)
    assert config.render == Render(width_px=640, fps=60)
    with pytest.raises(ValidationError, match="frozen"):
        config.gain = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"name": "a", "gain": 1, "gian": 2}, "x.toml: unknown key 'gian'"),
        ({"name": "a"}, "x.toml: missing key 'gain'"),
        ({"name": "a", "gain": "800"}, "x.toml: gain: Input should be a valid number, got '800'"),
        ({"name": "a", "gain": True}, "x.toml: gain: Input should be a valid number, got True"),
        ({"name": "a", "gain": float("nan")}, "x.toml: gain: Input should be a finite number, got nan"),
        (
            {"name": "a", "gain": 1, "render": {"width_px": 64.5}},
            "x.toml: render.width_px: Input should be a valid integer, got 64.5",
        ),
        (
            {"name": "a", "gain": 1, "render": {"fps": "30"}},
            "x.toml: render.fps: Input should be a valid integer, got '30'",
        ),
        ({"name": "a", "gain": 1, "enabled": 1}, "x.toml: enabled: Input should be a valid boolean, got 1"),
        ({"name": "a", "gain": 1, "lift_m": [0.1]}, "x.toml: lift_m: needs at least 2 values, got [0.1]"),
    ],
)
def test_each_bad_table_is_one_line_naming_the_key(raw: dict, message: str) -> None:
    with pytest.raises(SpineStudyError) as err:
        parse_config(raw, Example, "x.toml")
    assert str(err.value).startswith(message)
    assert "\n" not in str(err.value)


def test_a_file_is_read_and_validated(tmp_path: Path) -> None:
    path = tmp_path / "example.toml"
    path.write_text('name = "walk"\ngain = 2.5\n[render]\nfps = 60\n')
    assert load_config(path, Example, "example").render.fps == 60
    path.write_text("name = \n")
    with pytest.raises(SpineStudyError, match="not valid TOML"):
        load_config(path, Example, "example")
