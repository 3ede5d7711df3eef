"""Every study field is documented: a new field without docs fails here."""

from dataclasses import fields
from pathlib import Path

import pytest

from spinestudy.study import ExclusionRules, GaitCommand, RenderSettings, Study, SurveySettings

DOC = (Path(__file__).resolve().parents[1] / "docs" / "study-config.md").read_text()


@pytest.mark.parametrize("section", [Study, GaitCommand, RenderSettings, SurveySettings, ExclusionRules])
def test_every_study_field_is_documented(section: type) -> None:
    nested = {"gaits", "render", "survey", "exclusion"}
    missing = [f.name for f in fields(section) if f.name not in nested and f"`{f.name}`" not in DOC]
    assert not missing, f"undocumented in docs/study-config.md: {missing}"
