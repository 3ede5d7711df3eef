"""The survey test study with questionnaire blocks of every item type, before and after the trials."""

from __future__ import annotations

from pathlib import Path

from tests.survey.conftest import STUDY_TOML

BLOCKS_TOML = """
[survey.questionnaires.about_you]
title = "About you"
placement = "before"

[[survey.questionnaires.about_you.items]]
id = "age"
type = "number"
text = "How old are you?"
min = 18
max = 99
prefer_not_to_say = true

[[survey.questionnaires.about_you.items]]
id = "gender"
type = "single"
text = "Your gender"
options = ["Woman", "Man", "Non-binary"]
self_describe = "Prefer to self-describe"
prefer_not_to_say = true
required = false

[[survey.questionnaires.about_you.items]]
id = "pets"
type = "multiple"
text = "Which animals have you lived with?"
options = ["Dogs", "Cats", "None of these"]

[[survey.questionnaires.about_you.items]]
id = "robots"
type = "likert"
text = "I have a lot of experience with robots."
points = 5
anchors = ["Strongly disagree", "Strongly agree"]

[survey.questionnaires.after_trials]
title = "The robots"
placement = "after"

[[survey.questionnaires.after_trials.items]]
id = "lively"
type = "differential"
text = "The robots seemed"
left = "Dead"
right = "Alive"

[[survey.questionnaires.after_trials.items]]
id = "comment"
type = "text"
text = "Anything else?"
required = false
max_chars = 50
"""


def write_study(folder: Path) -> Path:
    """The test study file with the blocks, beside (not in) the shared stimuli folder."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "study.toml"
    path.write_text(STUDY_TOML + BLOCKS_TOML)
    return path


GODSPEED_TOML = """
[survey.questionnaires.godspeed]
title = "Your impression of this robot"
per_strategy = true

[[survey.questionnaires.godspeed.items]]
id = "animacy_dead_alive"
type = "differential"
text = "Please rate your impression of the robot on this scale"
left = "Dead"
right = "Alive"
scale = "animacy"

[[survey.questionnaires.godspeed.items]]
id = "likeability_dislike_like"
type = "differential"
text = "Please rate your impression of the robot on this scale"
left = "Dislike"
right = "Like"
scale = "likeability"

[survey.questionnaires.closing]
title = "Last question"

[[survey.questionnaires.closing.items]]
id = "comment"
type = "text"
text = "Anything else?"
required = false
"""


def write_godspeed_study(folder: Path, every_block: bool = False) -> Path:
    """The test study asking a block per strategy after the trials, then one more page; with `every_block`
    the blocks of every item type before and after the trials too."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "study.toml"
    path.write_text(STUDY_TOML + (BLOCKS_TOML if every_block else "") + GODSPEED_TOML)
    return path


def build_solo_stimuli(root: Path) -> Path:
    """The survey test's stimuli plus a single-robot clip of each strategy in walk, as `spinestudy stimuli`
    lists them for a per-strategy block (the manifest's `solo`)."""
    import json

    from tests.survey.conftest import BASELINE, PANEL, STRATEGIES, build_stimuli, clip_entry

    build_stimuli(root)
    manifest = json.loads((root / "manifest.json").read_text())
    manifest["solo"] = [
        {**clip_entry(root, f"solo-walk-{name}", "solo", 0, (name,), PANEL), "width": PANEL[0]}
        for name in (BASELINE, *STRATEGIES)
    ]
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return root
