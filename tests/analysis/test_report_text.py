"""What the report says: the method the code ran, ranks named by their score, no NaN, H2's CoT with its source,
one x range per score plot, and a headline table a 390 px phone shows whole (Debian's Chromium)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis import plots
from analysis.analyse import Results, analyse
from analysis.outputs import write_outputs
from analysis.participants import simulate_responses
from contracts.manifest import PANELS, Manifest
from contracts.preferences import Preferences
from spinestudy.study import Study, load_study
from tests.analysis.study_data import TRUE_UTILITIES

CHROMIUM = "/usr/bin/chromium"
PHONE_WIDTH = 390


@pytest.fixture(scope="module")
def study() -> Study:
    return load_study(Path("data/study.toml"))


def _cot(study: Study) -> pd.DataFrame:
    names = (study.baseline, *study.strategies)
    return pd.DataFrame(
        [(g, s, 0.40 + 0.05 * i) for g in study.gaits for i, s in enumerate(names)], columns=["gait", "strategy", "cot"]
    )


@pytest.fixture(scope="module")
def small(manifest: Manifest, study: Study) -> Results:
    """Four participants, foot ranked first in every walk trial that shows it, and every would-interact answer
    the most natural panel (H1 100 %): degenerate cells everywhere."""
    frame, _ = simulate_responses(manifest, Preferences(utilities=TRUE_UTILITIES), 4, np.random.default_rng(8))
    for i in frame.index[(frame["gait"] == "walk") & frame["panels"].str.contains("foot")]:
        panel = PANELS[frame.at[i, "panels"].split("|").index("foot")]
        if frame.at[i, "least_natural_panel"] == panel:
            frame.loc[i, ["least_natural_panel", "least_natural_strategy"]] = frame.loc[
                i, ["most_natural_panel", "most_natural_strategy"]
            ].to_numpy()
        frame.loc[i, ["most_natural_panel", "most_natural_strategy"]] = [panel, "foot"]
    frame["interact_panel"], frame["interact_strategy"] = frame["most_natural_panel"], frame["most_natural_strategy"]
    return analyse(frame, manifest, study, n_resamples=100, filmed_cot=_cot(study))


@pytest.fixture(scope="module")
def report(small: Results, study: Study, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report")
    write_outputs(small, study, out, notes=[])
    return out


def _text(report: Path) -> str:
    return re.sub(r'src="data:[^"]*"', "", (report / "report.html").read_text(encoding="utf-8"))


def test_no_nan_anywhere_and_undefined_cells_say_why(report: Path) -> None:
    text = _text(report)
    assert not re.search(r"(?i)\bnan\b", text)
    assert "not estimable: every walk trial showing foot ranked it first" in text
    assert "100.0% [100.0%, 100.0%] of 72 trials" in text  # H1: every participant agreed, the bootstrap's interval
    assert not re.search(r"(?i)\bnan\b", (report / "hypotheses.json").read_text(encoding="utf-8"))


def test_the_method_names_the_fit_the_code_ran(report: Path) -> None:
    text = _text(report)
    assert "batched Newton steps" in text and "choix" not in text and "I-LSR" not in text
    assert "100 resamples of participants" in text  # the run's own setting, not a default


def test_each_rank_stands_beside_the_score_it_ranks_and_agrees_with_it(report: Path) -> None:
    table = pd.read_csv(report / "headline.csv")
    for _, gait in table.groupby("gait"):
        by_natural = gait.sort_values("naturalness_rank")["naturalness"].to_numpy()
        assert (np.diff(by_natural) <= 0).all()  # rank 1 has the highest naturalness
        ranked = gait.dropna(subset=["pl_utility"]).sort_values("pl_utility_rank")["pl_utility"].to_numpy()
        assert (np.diff(ranked) <= 0).all()
    walk = table[table["gait"] == "walk"].set_index("strategy")
    assert walk.at["foot", "pl_utility_rank"] == 1 and walk.at["foot", "naturalness_rank"] == 1
    assert "rank by naturalness" in _text(report) and "rank by Plackett–Luce utility" in _text(report)


def test_the_cot_h2_used_is_tabled_and_plotted_with_its_source(report: Path, study: Study) -> None:
    text = _text(report)
    assert "Cost of transport used by H2" in text and "the stimuli's filmed runs (their meta.json)" in text
    assert f"{0.40 + 0.05 * 2:.3f} (naturalness" in text  # the second strategy's CoT as given
    assert (report / "h2_cot.png").is_file()


def test_score_plots_share_one_x_range(small: Results) -> None:
    for metric, bounds in (("naturalness", (-1.05, 1.05)), ("pl_utility", None)):
        fig = plots.score_bars(small.scores, metric, metric, bounds)
        ranges = {ax.get_xlim() for ax in fig.axes}
        assert len(ranges) == 1
        if bounds:
            assert ranges == {bounds}


def test_an_interval_that_excludes_its_estimate_is_drawn_at_its_own_bounds() -> None:
    scores = pd.DataFrame(
        {
            "gait": "walk",
            "strategy": ["foot", "stiff", "time"],
            "metric": "pl_utility",
            "value": [0.9, -0.2, 0.1],
            "ci_low": [0.1, -0.6, np.nan],
            "ci_high": [0.7, 0.3, np.nan],  # foot's point estimate lies above its percentile interval
        }
    )
    fig = plots.score_bars(scores, "pl_utility", "utility")
    (ax,) = fig.axes
    segments = [s for c in ax.collections for s in c.get_segments() if len(s) and np.ptp(s[:, 1]) == 0]
    spans = sorted((round(s[0, 0], 6), round(s[1, 0], 6)) for s in segments if np.isfinite(s).all())
    assert spans == [(-0.6, 0.3), (0.1, 0.7)]


@pytest.mark.browser
def test_the_headline_table_reads_whole_on_a_390_px_phone(report: Path) -> None:
    from playwright.sync_api import sync_playwright  # only this test drives a browser

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": PHONE_WIDTH, "height": 844})
            page.goto((report / "report.html").as_uri())
            assert page.evaluate("document.documentElement.scrollWidth") <= PHONE_WIDTH
            cells = page.eval_on_selector_all(
                "table.headline td",
                "tds => tds.map(td => { const r = td.getBoundingClientRect(); const s = getComputedStyle(td);"
                " return [r.left, r.right, parseFloat(s.fontSize), getComputedStyle(td, '::before').content]; })",
            )
            assert cells and all(left >= 0 and right <= PHONE_WIDTH for left, right, _, _ in cells)
            assert all(size >= 12 for _, _, size, _ in cells)
            assert any("rank by Plackett–Luce utility" in label for *_, label in cells)  # each cell labelled
            widths = page.eval_on_selector_all("figure img", "imgs => imgs.map(i => i.getBoundingClientRect().right)")
            assert widths and max(widths) <= PHONE_WIDTH
        finally:
            browser.close()
