"""`spinestudy init DIR` and where `spinestudy run` finds its study when --study is not given."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from contracts.preferences import load_preferences
from spinestudy.cli import cli
from spinestudy.errors import SpineStudyError
from spinestudy.scaffold import default_study_file, find_study_file
from spinestudy.study import DEFAULT_STUDY_FILE, load_study

REPO = Path(__file__).resolve().parents[1]


def test_init_writes_the_shipped_study_and_preferences(tmp_path: Path) -> None:
    folder = tmp_path / "my-study"
    result = CliRunner().invoke(cli, ["init", str(folder)])
    assert result.exit_code == 0, result.output
    for name in ("study.toml", "preferences.toml"):
        assert (folder / name).read_text(encoding="utf-8") == (REPO / "data" / name).read_text(encoding="utf-8")
        assert not (folder / name).is_symlink()
    study = load_study(folder / "study.toml")
    load_preferences(folder / "preferences.toml").check_covers(tuple(study.gaits), (study.baseline, *study.strategies))
    assert f"cd {folder} && spinestudy run --demo" in result.output


def test_init_never_overwrites_a_study(tmp_path: Path) -> None:
    (tmp_path / "study.toml").write_text("# mine\n", encoding="utf-8")
    result = CliRunner().invoke(cli, ["init", str(tmp_path)])
    assert result.exit_code == 1
    assert f"Error: {tmp_path / 'study.toml'} already exist(s)" in result.output
    assert (tmp_path / "study.toml").read_text(encoding="utf-8") == "# mine\n"
    assert not (tmp_path / "preferences.toml").exists()


def test_the_study_is_found_in_the_folder_then_in_its_data(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "study.toml").touch()
    assert find_study_file(tmp_path) == tmp_path / "data" / "study.toml"
    (tmp_path / "study.toml").touch()
    assert find_study_file(tmp_path) == tmp_path / "study.toml"
    monkeypatch.chdir(tmp_path)
    assert default_study_file() == Path("study.toml")


def test_run_without_a_study_says_to_run_init(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(SpineStudyError, match=r"no study\.toml in .* or its data/; run `spinestudy init DIR`"):
        find_study_file(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert default_study_file() == DEFAULT_STUDY_FILE  # the other commands: their loader names the missing file
    result = CliRunner().invoke(cli, ["run", "--port", "0"])
    assert result.exit_code == 1
    assert "run `spinestudy init DIR` to write one" in result.output
    assert list(tmp_path.iterdir()) == []


def test_init_from_clips_writes_a_study_of_the_folders_clips(tmp_path: Path) -> None:
    folder = tmp_path / "filmed"
    result = CliRunner().invoke(cli, ["init", str(folder), "--from-clips"])
    assert result.exit_code == 0, result.output
    text = (folder / "study.toml").read_text(encoding="utf-8")
    assert text == (REPO / "data" / "study-from-clips.toml").read_text(encoding="utf-8")
    study = load_study(folder / "study.toml")
    assert study.stimuli.source == "clips" and study.clips_dir(folder / "study.toml") == folder / "clips"
    assert study.survey.attention.kind == "instructed"
    load_preferences(folder / "preferences.toml").check_covers(tuple(study.gaits), (study.baseline, *study.strategies))
    assert f"cd {folder} && spinestudy film-runs --out clips" in result.output


def test_stimuli_of_a_from_clips_study_without_its_clips_is_one_line(tmp_path: Path) -> None:
    CliRunner().invoke(cli, ["init", str(tmp_path), "--from-clips"])
    result = CliRunner().invoke(cli, ["stimuli", "--study", str(tmp_path / "study.toml"), "--out", str(tmp_path / "s")])
    assert result.exit_code == 1
    assert result.output.strip().splitlines()[-1] == f"Error: clips folder not found: {tmp_path / 'clips'}"
    assert not (tmp_path / "s").exists()
