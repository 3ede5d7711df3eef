"""Every study field is documented: a new field without docs fails here."""

from pathlib import Path

import pytest

from spinestudy.config import ConfigModel
from spinestudy.questionnaires import Block, Item
from spinestudy.study import (
    AttentionChecks,
    Ending,
    Endings,
    ExclusionRules,
    GaitCommand,
    RenderSettings,
    StimuliSettings,
    Study,
    StudySection,
    SurveySettings,
)

DOC = (Path(__file__).resolve().parents[1] / "docs" / "study-config.md").read_text()


@pytest.mark.parametrize(
    "section",
    [
        Study,
        StudySection,
        GaitCommand,
        RenderSettings,
        StimuliSettings,
        SurveySettings,
        Endings,
        Ending,
        AttentionChecks,
        ExclusionRules,
        Block,
        Item,
    ],
)
def test_every_study_field_is_documented(section: type[ConfigModel]) -> None:
    nested = {"study", "gaits", "render", "stimuli", "survey", "exclusion", "endings", "attention", "questionnaires"}
    missing = [name for name in section.model_fields if name not in nested and f"`{name}`" not in DOC]
    assert not missing, f"undocumented in docs/study-config.md: {missing}"


def test_the_deploy_doc_shows_the_nginx_file_as_shipped() -> None:
    """docs/deploy.md includes deploy/nginx.conf verbatim, the file test_nginx runs nginx with."""
    root = Path(__file__).resolve().parents[1]
    doc = (root / "docs" / "deploy.md").read_text()
    block = doc[doc.index("```nginx\n") + len("```nginx\n") :]
    assert block[: block.index("```\n")] == (root / "deploy" / "nginx.conf").read_text()
