"""Shared fixtures: an ESTER-shaped manifest and known preferences."""

from __future__ import annotations

from pathlib import Path

import pytest

from contracts.manifest import Manifest, load_manifest
from contracts.preferences import Preferences
from tests.analysis.study_data import TRUE_UTILITIES, make_clips, write_stimuli


@pytest.fixture(scope="session")
def stimuli(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_stimuli(tmp_path_factory.mktemp("stimuli"), make_clips())


@pytest.fixture(scope="session")
def manifest(stimuli: Path) -> Manifest:
    return load_manifest(stimuli)


@pytest.fixture(scope="session")
def prefs() -> Preferences:
    return Preferences(
        utilities=TRUE_UTILITIES,
        noise=1.0,
        position_bias=(0.15, 0.0, -0.15),
        careless_share=0.1,
        careless_lining_share=0.5,
    )
