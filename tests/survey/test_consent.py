"""The consent text from the design, versioned: placeholders filled from the manifest, each participant's hash
of the exact text shown, and a changed text refused under a version participants were shown."""

from __future__ import annotations

import hashlib
from pathlib import Path

import httpx
import pytest

from spinestudy.errors import SpineStudyError
from spinestudy.study import load_study
from survey_app import participant_review
from survey_app.app import create_app
from survey_app.config import SurveyConfig
from survey_app.context import services
from survey_app.models import Participant
from tests.survey.conftest import STUDY_TOML, Visitor

DESIGNED = "Watch {videos} videos ({checks} of them checks), about {minutes} minutes."
# The test manifest: 3 clips of 2.0 s per variant, a 2.0 s practice; two instructed checks show the practice clip.
# 2 + 3 x 2 + 2 x 2 = 12 s of video and 6 videos x 15 s to answer: 102 s, about 2 minutes.
FILLED = "Watch 5 videos (2 of them checks), about 2 minutes."


def study_file(folder: Path, consent: str, version: int = 1) -> Path:
    text = STUDY_TOML.replace(
        'consent_text = "Test consent: you will watch short robot videos.\\n\\nSecond paragraph."',
        f'consent_text = "{consent}"\nconsent_version = {version}',
    ).replace("count = 0  # test_watching", 'count = 2\nkind = "instructed"  # test_watching')
    path = folder / f"study-{version}-{hashlib.sha256(consent.encode()).hexdigest()[:8]}.toml"
    path.write_text(text)
    return path


def consent_as(config: SurveyConfig, pid: str) -> tuple[str, Participant]:
    app = create_app(config)
    try:
        transport = httpx.WSGITransport(app=app)
        with httpx.Client(transport=transport, base_url="http://testserver") as http:
            me = Visitor(http, retry_for_s=0)
            me.enter(PROLIFIC_PID=pid, STUDY_ID="S", SESSION_ID="X")
            page = me.screen().text
            me.post_form("/consent", {"consent": "accept"})
        with services(app).read_sessions() as session:
            person = session.query(Participant).filter_by(participant_key=pid).one()
            session.expunge(person)
        return page, person
    finally:
        services(app).engine.dispose()


def test_the_consent_text_says_the_designs_numbers_and_each_participant_keeps_its_hash(
    stimuli: Path, tmp_path: Path
) -> None:
    config = SurveyConfig(f"sqlite:///{tmp_path / 'c.db'}", stimuli, study_file(tmp_path, DESIGNED))
    page, person = consent_as(config, "consent-hash")
    assert f"<p>{FILLED}</p>" in page
    assert (person.consent_version, person.consent_sha256) == (1, hashlib.sha256(FILLED.encode()).hexdigest())


def test_the_minutes_count_each_questionnaire_page_item_by_item(stimuli: Path, tmp_path: Path) -> None:
    """102 s of trials (FILLED) plus a block of 9 items asked before and after the trials: 2 x 9 x 6 s = 108 s,
    210 s in all, about 4 minutes; the same block disabled adds nothing."""
    from contracts.manifest import load_manifest
    from survey_app.texts import design_numbers

    block = "\n".join(
        ["[survey.questionnaires.about]", 'title = "About you"', 'placement = "both"']
        + [f'[[survey.questionnaires.about.items]]\nid = "q{n}"\ntype = "text"\ntext = "Item {n}"' for n in range(9)]
    )
    path = tmp_path / "questionnaire.toml"
    path.write_text(study_file(tmp_path, DESIGNED).read_text() + "\n" + block + "\n")
    asked = load_study(path)
    manifest = load_manifest(stimuli)
    assert design_numbers(asked, manifest).minutes == 4
    path.write_text(path.read_text().replace('placement = "both"', 'placement = "both"\nenabled = false'))
    assert design_numbers(load_study(path), manifest).minutes == 2


def test_a_block_asked_per_strategy_counts_each_robots_clip_and_its_items(stimuli: Path, tmp_path: Path) -> None:
    """102 s of trials plus, per robot filmed alone in the walk (3 clips of 2.0 s), its clip, 15 s to load and
    3 items x 6 s: 3 x 35 s = 105 s, 207 s in all, about 4 minutes; a robot filmed in another gait adds nothing."""
    from dataclasses import replace

    from contracts.manifest import load_manifest
    from survey_app.texts import design_numbers

    block = "\n".join(
        ["[survey.questionnaires.rated]", 'title = "This robot"', 'placement = "after"', "per_strategy = true"]
        + [f'[[survey.questionnaires.rated.items]]\nid = "q{n}"\ntype = "text"\ntext = "Item {n}"' for n in range(3)]
    )
    path = tmp_path / "rated.toml"
    path.write_text(study_file(tmp_path, DESIGNED).read_text() + "\n" + block + "\n")
    study = load_study(path)
    manifest = load_manifest(stimuli)
    alone = [replace(manifest.practice, clip_id=f"solo-{s}", gait="walk", panels=(s,)) for s in study.strategies]
    elsewhere = replace(alone[0], clip_id="solo-trot", gait="trot")
    assert len(alone) == 3 and manifest.practice.duration_s == 2.0
    assert design_numbers(study, replace(manifest, solo=(*alone, elsewhere))).minutes == 4


def test_a_changed_text_needs_a_new_version_once_participants_saw_the_old_one(stimuli: Path, tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'v.db'}"
    first = SurveyConfig(url, stimuli, study_file(tmp_path, "Draft {videos}."))
    changed = SurveyConfig(url, stimuli, study_file(tmp_path, DESIGNED))
    services(create_app(first)).engine.dispose()
    services(create_app(changed)).engine.dispose()  # nobody saw the draft: replaced
    consent_as(changed, "saw-version-1")
    with pytest.raises(SpineStudyError) as refused:
        create_app(SurveyConfig(url, stimuli, study_file(tmp_path, "A new text.")))
    assert str(refused.value) == (
        "the consent text differs from version 1, which 1 participant(s) were shown: to show the new text, "
        "set [survey] consent_version = 2 in the study file (the old text stays recorded with its version)"
    )
    second = SurveyConfig(url, stimuli, study_file(tmp_path, "A new text.", version=2))
    _, person = consent_as(second, "saw-version-2")
    assert (person.consent_version, person.consent_sha256) == (2, hashlib.sha256(b"A new text.").hexdigest())
    app = create_app(second)
    with services(app).read_sessions() as session:
        consents = participant_review.consents_frame(session, services(app).study_id)
        people = participant_review.participants_frame(session, load_study(second.study_file), services(app).study_id)
    services(app).engine.dispose()
    assert consents[["version", "text"]].values.tolist() == [[1, FILLED], [2, "A new text."]]
    assert dict(zip(people["participant_id"], people["consent_sha256"], strict=True)) == {
        "saw-version-1": hashlib.sha256(FILLED.encode()).hexdigest(),
        "saw-version-2": hashlib.sha256(b"A new text.").hexdigest(),
    }


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("Watch {video} videos.", "names {video}; the placeholders are {videos}, {checks}, {minutes}"),
        ("Watch {videos videos.", "has a stray brace"),
    ],
)
def test_an_unknown_placeholder_is_refused_naming_the_key(tmp_path: Path, text: str, problem: str) -> None:
    with pytest.raises(SpineStudyError) as refused:
        load_study(study_file(tmp_path, text))
    assert "survey.consent_text" in str(refused.value) and problem in str(refused.value)
    assert "\n" not in str(refused.value)


def test_the_time_left_after_the_trials_counts_the_pages_still_to_answer() -> None:
    """The shipped study asks, after the trials, familiarity (3 items) and demographics (3 items), and Godspeed
    (11 items) per robot: with 2 robots still to rate, 6 x 6 s + 2 x 11 x 6 s = 168 s; nothing before."""
    from survey_app.texts import pages_s

    shipped = load_study(Path("data/study.toml"))
    assert pages_s(shipped, "after", 2) == 168.0
    assert pages_s(shipped, "after", 0) == 36.0
    assert pages_s(shipped, "before", 2) == 0.0
