"""A study folder anywhere: `spinestudy init DIR`, and where `spinestudy run` finds its study file.

The study and preferences templates ship inside the package: spinestudy/templates/
links to the checkout's data/study.toml and data/preferences.toml, and the wheel
holds their contents, so an installed wheel needs no checkout.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from spinestudy.errors import SpineStudyError
from spinestudy.study import DEFAULT_STUDY_FILE

STUDY_FILE = "study.toml"
PREFERENCES_FILE = "preferences.toml"
TEMPLATES = (STUDY_FILE, PREFERENCES_FILE)
FROM_CLIPS_TEMPLATE = "study-from-clips.toml"  # `init --from-clips`: written as the folder's study.toml
CHECKOUT_DIR = DEFAULT_STUDY_FILE.parent  # where a checkout keeps its study
STUDY_DEFAULT_HELP = f"./{STUDY_FILE}, else ./{DEFAULT_STUDY_FILE}"  # what --study defaults to, for --help


def init_study(directory: Path, from_clips: bool = False) -> list[Path]:
    """Write the shipped study.toml and preferences.toml into `directory`; never overwrite a file.

    With `from_clips` the study is built from filmed clips in `directory`/clips (docs/study-config.md)."""
    directory = Path(directory)
    targets = [directory / name for name in TEMPLATES]
    existing = [str(path) for path in targets if path.exists()]
    if existing:
        raise SpineStudyError(f"{', '.join(existing)} already exist(s); init writes only into a folder without them")
    try:
        directory.mkdir(parents=True, exist_ok=True)
        sources = (FROM_CLIPS_TEMPLATE if from_clips else STUDY_FILE, PREFERENCES_FILE)
        for name, target in zip(sources, targets, strict=True):
            target.write_text((files("spinestudy") / "templates" / name).read_text(encoding="utf-8"), encoding="utf-8")
    except OSError as err:
        raise SpineStudyError(f"cannot write the study folder {directory}: {err.strerror}") from None
    return targets


def find_study_file(cwd: Path | None = None) -> Path:
    """The study of the folder a command runs in.

    That is ./study.toml (an init'ed folder), else ./data/study.toml (a checkout).
    """
    here = Path(cwd) if cwd is not None else Path()
    for candidate in (here / STUDY_FILE, here / CHECKOUT_DIR / STUDY_FILE):
        if candidate.is_file():
            return candidate
    raise SpineStudyError(
        f"no {STUDY_FILE} in {here.absolute()} or its {CHECKOUT_DIR}/; "
        "run `spinestudy init DIR` to write one, then run from DIR, or pass --study FILE"
    )


def shipped_docs() -> list[str]:
    """The documentation pages shipped inside the package (docs/*.md), by name without `.md`."""
    folder = files("spinestudy") / "docs"
    return sorted(entry.name.removesuffix(".md") for entry in folder.iterdir() if entry.name.endswith(".md"))


def doc_text(name: str) -> str:
    return (files("spinestudy") / "docs" / f"{name}.md").read_text(encoding="utf-8")


def default_study_file() -> Path:
    """The commands' default --study: the study found here, else data/study.toml, whose absence its loader reports."""
    try:
        return find_study_file()
    except SpineStudyError:
        return DEFAULT_STUDY_FILE
