"""`report.html`: one offline page with every table and figure, from a Jinja2 template.

The page (analysis/templates/report.html.j2) reads on a phone: a viewport,
figures that scale down, tables that scroll sideways. Every figure carries
alt text that says what it shows and its main values. Images are embedded as
base64 so the page works without its folder.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jinja2
import numpy as np
import pandas as pd

from analysis import method
from analysis.analyse import Results
from analysis.hypotheses import GaitEfficiency, H1Result, H2Result, H2Untested, PooledEfficiency
from analysis.power import AchievedPower, PowerNotComputed
from analysis.report_answers import answer_sections
from analysis.scores import ALL_GAITS
from analysis.summary import Summary

_TEMPLATES = jinja2.Environment(
    loader=jinja2.FileSystemLoader(Path(__file__).parent / "templates"),
    autoescape=True,
    undefined=jinja2.StrictUndefined,
    keep_trailing_newline=True,
)
_METRIC_NAMES = {
    "pl_utility": "Plackett–Luce utility",
    "naturalness": "naturalness (Plackett–Luce does not rank every strategy)",
}


def render(results: Results, figures: dict[str, bytes], notes: list[str]) -> str:
    h = results.hypotheses
    scores = results.scores
    sections = [
        _section(
            "Naturalness scores",
            [_figure(figures, "naturalness.png", results)],
            [
                ("", _pivot(scores, "naturalness")),
                ("The paper's score: half the rank difference", _pivot(scores, "naturalness_paper")),
                (
                    "Sign test against the baseline: two-sided p (participants above or below it)",
                    _pivot(scores, "sign_test_p", _p_value),
                ),
            ],
        ),
        _section(
            "Plackett–Luce utilities (baseline = 0)",
            [_figure(figures, "pl_utility.png", results)],
            [("", _pivot(scores, "pl_utility"))],
        ),
        _section(
            "Votes",
            [_figure(figures, "votes.png", results)],
            [("Best–worst score: (most − least votes) / appearances", _pivot(scores, "best_worst"))],
        ),
        _section("Panel position", [], [("", _position(results.position_bias))]),
        _section(
            "Reliability",
            [],
            [("", _reliability(h.reliability))],
            "" if h.reliability else "Too few participants to split.",
        ),
        _section("Achieved power", [], [("", _power_table(h.power))], _power_text(h.power)),
    ]
    if isinstance(h.H2, H2Result):
        sections.append(
            _section(
                "Cost of transport used by H2",
                [_figure(figures, "h2_cot.png", results)],
                [("", _cot_used(h.H2))],
                f"The CoT of each strategy at the filmed command, as H2 used it; source: {h.H2.cot_source}.",
            )
        )
    if "cot.png" in figures:
        sections.append(_section("Cost of transport", [_figure(figures, "cot.png", results)], []))
    sections += [
        _section(title, [_figure(figures, name, results) for name in shown], tables, text)
        for title, text, tables, shown in answer_sections(results)
    ]
    sections += [
        _section(f"Hildebrand: {name[11:-4]}", [_figure(figures, name, results)], [])
        for name in sorted(figures)
        if name.startswith("hildebrand-")
    ]
    return _TEMPLATES.get_template("report.html.j2").render(
        study=h.study,
        baseline=h.baseline,
        participants=h.participants,
        trials=h.trials_analysed,
        rules=_html(_rules(h)),
        headline_columns=HEADLINE_COLUMNS,
        headline=_headline_rows(headline_table(results), h.baseline),
        ranking=_ranking_lines(scores),
        hypotheses=_html(_hypotheses(h)),
        h2_weakness=h.H2.weakness if isinstance(h.H2, H2Result) else "",
        sections=sections,
        notes=notes,
        method=method.paragraphs(h),
    )


def headline_table(results: Results) -> pd.DataFrame:
    """The headline table (headline.csv): per gait and strategy, both naturalness scales and the Plackett–Luce
    utility, each rank beside the score it ranks, and the achieved power; the baseline's naturalness is 0 by
    definition. A blank value or interval has its reason in the score's `_note` column."""
    scores = results.scores
    power = results.hypotheses.power.per_gait if isinstance(results.hypotheses.power, AchievedPower) else {}
    rows = []
    for gait, group in scores.groupby("gait", sort=False):
        ranks = {metric: _ranks(group, metric) for metric in ("naturalness", "pl_utility")}
        for strategy in group.loc[group["metric"] == "pl_utility", "strategy"]:
            row: dict[str, Any] = {"gait": gait, "strategy": strategy}
            for metric in ("naturalness", "naturalness_paper", "pl_utility"):
                cell = group[(group["metric"] == metric) & (group["strategy"] == strategy)]
                if len(cell):
                    value, low, high, note = cell.iloc[0][["value", "ci_low", "ci_high", "note"]].tolist()
                else:  # the baseline against itself
                    value, low, high, note = 0.0, 0.0, 0.0, "the baseline, 0 by definition"
                row |= {metric: value, f"{metric}_ci_low": low, f"{metric}_ci_high": high, f"{metric}_note": note}
                if metric in ranks:
                    row[f"{metric}_rank"] = ranks[metric].get(strategy)
            row["achieved_power"] = power.get(str(gait), {}).get(strategy, np.nan)
            row["participants"] = int(group[(group["metric"] == "naturalness")]["n"].max())
            rows.append(row)
    table = pd.DataFrame(rows)
    return table.astype({f"{m}_rank": "Int64" for m in ("naturalness", "pl_utility")})


def ranking(scores: pd.DataFrame) -> dict[str, tuple[str, list[str]]]:
    """Per gait and `all` (in table order): the metric ranked by and the strategies from most to least natural.

    Plackett–Luce utility where it ranks every strategy of the gait (one ranked first in every trial, whose
    maximum-likelihood utility is infinite, is the top), the pooled fit for `all`; else the headline
    naturalness, the baseline at its defined 0.
    """
    ranked = {}
    for gait, group in scores.groupby("gait", sort=False):
        pl = _rank_values(group, "pl_utility")
        if len(pl) and pl["value"].notna().all():
            ranked[str(gait)] = ("pl_utility", _order(pl))
        else:
            ranked[str(gait)] = ("naturalness", _order(_rank_values(group, "naturalness")))
    return ranked


def _rank_values(group: pd.DataFrame, metric: str) -> pd.DataFrame:
    """(strategy, value) the metric ranks by: naturalness with the baseline's 0; a utility not estimable
    because its strategy always won (lost) as +inf (−inf), any other as NaN (not ranked)."""
    rows = group[group["metric"] == metric]
    notes = rows["note"].fillna("").astype(str) if "note" in rows else pd.Series("", index=rows.index)
    value = rows["value"].where(~notes.str.endswith("ranked it first"), np.inf)
    value = value.where(~notes.str.endswith("ranked it last"), -np.inf)
    ranked = pd.DataFrame({"strategy": rows["strategy"], "value": value})
    if metric == "naturalness":
        shown = set(rows["strategy"])
        baseline = [s for s in dict.fromkeys(group["strategy"]) if s not in shown]
        ranked = pd.concat([pd.DataFrame({"strategy": baseline, "value": 0.0}), ranked], ignore_index=True)
    return ranked


def _ranks(group: pd.DataFrame, metric: str) -> dict[str, int]:
    """1 for the most natural by `metric`; strategies it cannot rank are left out."""
    ranked = _rank_values(group, metric).dropna(subset=["value"])
    return {s: i + 1 for i, s in enumerate(_order(ranked))}


def _order(rows: pd.DataFrame) -> list[str]:
    return rows.sort_values("value", ascending=False, kind="stable")["strategy"].tolist()


def _ranking_lines(scores: pd.DataFrame) -> list[tuple[str, dict[str, Any]]]:
    lines = []
    for gait, (metric, order) in ranking(scores).items():
        natural = _order(_rank_values(scores[scores["gait"] == gait], "naturalness"))
        lines.append(
            (gait, {"metric": _METRIC_NAMES[metric], "order": order, "differs": natural if natural != order else []})
        )
    return lines


HEADLINE_COLUMNS = (
    "gait",
    "strategy",
    "naturalness (headline)",
    "rank by naturalness",
    "paper's score",
    "Plackett–Luce utility",
    "rank by Plackett–Luce utility",
    "achieved power",
)


def _headline_rows(table: pd.DataFrame, baseline: str) -> list[list[str]]:
    """The headline table's cells as text, in HEADLINE_COLUMNS order (the template labels each cell)."""

    def ci(row: pd.Series, metric: str) -> str:
        if row["strategy"] == baseline:
            return "0 (the baseline)"
        return _interval(row[metric], row[f"{metric}_ci_low"], row[f"{metric}_ci_high"], row[f"{metric}_note"])

    def rank(value: Any) -> str:
        return "not ranked" if pd.isna(value) else str(int(value))

    return [
        [
            str(row["gait"]),
            str(row["strategy"]),
            ci(row, "naturalness"),
            rank(row["naturalness_rank"]),
            ci(row, "naturalness_paper"),
            ci(row, "pl_utility"),
            rank(row["pl_utility_rank"]),
            "—" if row["strategy"] == baseline else _percent(row["achieved_power"], "not computed"),
        ]
        for _, row in table.iterrows()
    ]


def _interval(value: float, low: float, high: float, note: str = "") -> str:
    """A value and its interval as text; where either is undefined, the reason instead of a NaN."""
    if not np.isfinite(value):
        return note or "not estimable"
    if not (np.isfinite(low) and np.isfinite(high)):
        return f"{value:+.3f} ({note or 'no interval'})"
    return f"{value:+.3f} [{low:+.3f}, {high:+.3f}]"


def _percent(value: float, missing: str) -> str:
    return f"{value:.0%}" if np.isfinite(value) else missing


def _rules(h: Summary) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "rule": r.rule,
                "description": r.description,
                "applied": "yes" if r.applied else "no",
                "participants removed": r.removed,
            }
            for r in h.exclusion_rules
        ]
    )


def _hypotheses(h: Summary) -> pd.DataFrame:
    h1, h2, h3, h4 = h.H1, h.H2, h.H3, h.H4
    return pd.DataFrame(
        [
            {
                "hypothesis": h1.hypothesis,
                "result": f"{_share(h1)} of {h1.trials} trials (original {h1.original.agree}/"
                f"{h1.original.trials} = {h1.original.share:.1%})",
                "verdict": h1.verdict,
            },
            {"hypothesis": h2.hypothesis, "result": _h2_result(h2), "verdict": h2.verdict},
            {
                "hypothesis": h3.hypothesis,
                "result": "; ".join(
                    f"{g}: rank {v.rank}, P(first) {v.p_most_natural:.2f}" for g, v in h3.per_gait.items()
                ),
                "verdict": h3.verdict,
            },
            {
                "hypothesis": h4.hypothesis,
                "result": "; ".join(
                    f"{g}: rank {v.rank} of {v.of}, P(last) {v.p_least_natural:.2f}" for g, v in h4.per_gait.items()
                ),
                "verdict": h4.verdict,
            },
        ]
    )


def _num(value: float, spec: str) -> str:
    return format(value, spec) if np.isfinite(value) else "undefined"


def _share(h1: H1Result) -> str:
    if not np.isfinite(h1.share):
        return "not estimable (no trial to agree)"
    if not (np.isfinite(h1.ci_low) and np.isfinite(h1.ci_high)):
        return f"{h1.share:.1%} (no interval: too few participants)"
    return f"{h1.share:.1%} [{h1.ci_low:.1%}, {h1.ci_high:.1%}]"


def _cot_used(h2: H2Result) -> pd.DataFrame:
    """Strategies down, gaits across: the CoT H2 used and, beside it, the naturalness it was paired with."""
    rows = pd.DataFrame(h2.cot_used)
    cell = [
        f"{c:.3f} (naturalness {n:+.3f})"
        if np.isfinite(c) and np.isfinite(n)
        else ("no CoT" if not np.isfinite(c) else f"{c:.3f} (no score)")
        for c, n in zip(rows["cot"], rows["naturalness"], strict=True)
    ]
    return _grid(rows.assign(cell=cell), "strategy", "gait")


def _h2_result(h2: H2Result | H2Untested) -> str:
    if isinstance(h2, H2Untested):
        return h2.note
    pooled = h2.pooled
    head = (
        f"pooled over {pooled.points} strategy × gait points (CoT: {h2.cot_source}): "
        f"r {_num(pooled.pearson_r, '+.2f')} "
        f"[{_num(pooled.ci_low, '+.2f')}, {_num(pooled.ci_high, '+.2f')}], "
        f"one-sided p {_num(pooled.p_one_sided, '.4f')} "
        f"({'exact' if pooled.exact else 'sampled'}, {pooled.permutations} within-gait orders)"
        if isinstance(pooled, PooledEfficiency)
        else f"pooled: {pooled.note}"
    )
    per_gait = "; ".join(
        f"{g}: rho {_num(v.spearman_rho, '.2f')} (p {_num(v.spearman_p_one_sided, '.3f')}), "
        f"tau {_num(v.kendall_tau, '.2f')} (p {_num(v.kendall_p_one_sided, '.3f')})"
        if isinstance(v, GaitEfficiency)
        else f"{g}: {v.note}"
        for g, v in h2.per_gait.items()
    )
    return f"{head}. Per gait: {per_gait}"


def _power_text(power: AchievedPower | PowerNotComputed) -> str:
    if isinstance(power, PowerNotComputed):
        return f"Achieved power {power.note}."
    return (
        f"The power of a study of {power.participants} analysed participants to find each observed effect "
        f"(its naturalness interval excludes 0), from {power.studies} studies simulated from preferences "
        "fitted to this one. It is a function of the observed effect and its interval, so it says how "
        "fragile a result is, not whether it is true; plan a study with spinestudy power."
    )


def _power_table(power: AchievedPower | PowerNotComputed) -> pd.DataFrame:
    if isinstance(power, PowerNotComputed):
        return pd.DataFrame()
    table = pd.DataFrame(power.per_gait).map(lambda p: _percent(p, "not computed"))
    return table.rename_axis(None).reset_index(names="strategy")


def _p_value(row: pd.Series) -> str:
    if not np.isfinite(row["value"]):
        return "no participant scored it above or below the baseline"
    return f"{row['value']:.3g} (n = {row['n']})"


def _with_ci(row: pd.Series) -> str:
    return _interval(row["value"], row["ci_low"], row["ci_high"], str(row.get("note", "")))


def _pivot(scores: pd.DataFrame, metric: str, cell: Callable[[pd.Series], str] = _with_ci) -> pd.DataFrame:
    """Strategies down, gaits across (in study order), one formatted cell each."""
    rows = scores[scores["metric"] == metric]
    return _grid(rows.assign(cell=rows.apply(cell, axis=1)), "strategy", "gait")


def _position(position: pd.DataFrame) -> pd.DataFrame:
    rows = position[position["gait"] == ALL_GAITS]
    cell = rows.apply(lambda r: _interval(r["value"], r["ci_low"], r["ci_high"], "not estimable"), axis=1)
    return _grid(rows.assign(cell=cell), "metric", "panel")


def _grid(rows: pd.DataFrame, down: str, across: str) -> pd.DataFrame:
    table = rows.pivot(index=down, columns=across, values="cell")
    table = table.reindex(index=list(dict.fromkeys(rows[down])), columns=list(dict.fromkeys(rows[across])))
    return table.rename_axis(index=None, columns=None).reset_index(names=down)


def _reliability(reliability: dict[str, float]) -> pd.DataFrame:
    names = [k for k in reliability if not k.endswith("_spearman_brown")]

    def shown(value: float) -> str:
        return f"{value:.3f}" if np.isfinite(value) else "undefined: no half ranks its strategies apart"

    return pd.DataFrame(
        {
            "ranking": names,
            "split-half Spearman": [shown(reliability[k]) for k in names],
            "Spearman-Brown (full length)": [shown(reliability[f"{k}_spearman_brown"]) for k in names],
        }
    )


def _section(
    title: str, figures: list[dict[str, str] | None], tables: list[tuple[str, pd.DataFrame]], text: str = ""
) -> dict[str, Any]:
    return {
        "title": title,
        "text": text,
        "figures": [f for f in figures if f],
        "tables": [{"title": t, "html": _html(frame)} for t, frame in tables if not frame.empty],
    }


def _figure(figures: dict[str, bytes], name: str, results: Results) -> dict[str, str] | None:
    if name not in figures:
        return None
    alt, caption = figure_text(name, results)
    return {"data": base64.b64encode(figures[name]).decode("ascii"), "alt": alt, "caption": caption}


def figure_text(name: str, results: Results) -> tuple[str, str]:
    """(alt text, caption) of a figure: what it shows and, for the score plots, its extremes."""
    scores = results.scores
    if name in ("naturalness.png", "pl_utility.png"):
        metric = "naturalness" if name == "naturalness.png" else "pl_utility"
        label = (
            "naturalness score against the baseline (−1 to 1, 0 = as natural as the baseline)"
            if metric == "naturalness"
            else "Plackett–Luce utility (baseline 0; e to the power of it is the "
            "odds of being chosen over the baseline)"
        )
        return (
            f"Horizontal bar charts of the {label}, with 95% intervals, one panel per gait and one over all "
            f"gaits. {_extremes(scores, metric)}",
            f"{label[0].upper()}{label[1:]}, with 95% intervals.",
        )
    if name == "votes.png":
        return (
            "Grouped bar charts of most-natural (green) and least-natural (red) votes per strategy, one panel "
            "per gait; the baseline's counts are halved because it is shown twice as often.",
            "Most- and least-natural votes, the baseline's halved (as in the paper's figure).",
        )
    if name == "h2_cot.png" and isinstance(h2 := results.hypotheses.H2, H2Result):
        return (
            "Scatter plots of each strategy's naturalness against its cost of transport at the filmed command, "
            f"one panel per gait, as H2 tested them (CoT: {h2.cot_source}).",
            "Naturalness against the CoT H2 used, per gait.",
        )
    if name == "cot.png":
        return (
            "Line charts of the cost of transport of the stable sweep runs against the commanded speed (or yaw "
            "rate for turning), one line per strategy and one panel per gait; a dashed line marks the filmed "
            "command.",
            "Cost of transport of the sweep, the filmed command dashed.",
        )
    if name == "godspeed.png":
        return (
            "Dot plots of each strategy's mean rating of its robot alone on each sub-scale (1 to 5), with 95% "
            "cluster-bootstrap intervals, one panel per sub-scale; the dashed line is the scale's middle.",
            "Mean ratings of each strategy's robot, per sub-scale, with 95% intervals.",
        )
    gait, strategy = name[11:-4].split("-", 1)
    return (
        f"Hildebrand footfall diagram of the filmed {gait} run with the {strategy} spine strategy: when each "
        "of the four legs is in stance over one gait cycle, measured beside commanded.",
        f"Footfall pattern of the filmed {gait} run, {strategy}.",
    )


def _extremes(scores: pd.DataFrame, metric: str) -> str:
    parts = []
    for gait, group in scores[scores["metric"] == metric].groupby("gait", sort=False):
        valid = group[group["value"].notna()].sort_values("value")
        if len(valid):
            top, bottom = valid.iloc[-1], valid.iloc[0]
            parts.append(
                f"{gait}: highest {top['strategy']} {top['value']:+.2f}, lowest {bottom['strategy']} "
                f"{bottom['value']:+.2f}"
            )
    return "; ".join(parts) + "."


def _html(frame: pd.DataFrame) -> str:
    return frame.to_html(index=False, escape=True, na_rep="", float_format=lambda v: f"{v:.3f}", border=0)


def hypotheses_json(results: Results) -> str:
    """Strict JSON: numpy scalars as numbers, NaN (not estimable) as null; with the report's Method words."""
    summary = {**dataclasses.asdict(results.hypotheses), "method": dict(method.paragraphs(results.hypotheses))}
    return json.dumps(_plain(summary), indent=2, allow_nan=False) + "\n"


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
