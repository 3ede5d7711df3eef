"""`report.html`: one offline page with every table and figure (PNGs embedded as base64)."""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Callable
from typing import Any

import pandas as pd

from analysis.analyse import Results

METHOD = """
<p><b>Baseline-relative naturalness.</b> A trial's answers rank its three panels: most natural &gt;
the unchosen panel &gt; least natural. A strategy <i>s</i> shown with the fixed baseline <i>b</i> scores
+1 in that trial if it ranks above <i>b</i> and −1 if below; when the participant chose the same panel
as both most and least natural the ranking is undetermined and the trial scores 0. A participant's score
for <i>s</i> is the mean over their trials showing <i>s</i>; the study score is the mean over the included
participants, per gait and over all gaits. It lies in [−1, 1]; positive means more natural than the baseline.</p>
<p><b>Votes</b> count most- and least-natural answers per strategy; the baseline's are halved because it
appears in every triad, twice as often as any other strategy. <b>Best–worst</b> is (most − least votes) /
appearances. <b>Plackett–Luce</b> utilities (choix, I-LSR) are fitted per gait to the ranked trials (most
≠ least) with the baseline fixed at 0; panel-position effects are estimated apart (position bias table).</p>
<p><b>Uncertainty.</b> 95% percentile intervals from a cluster bootstrap that resamples participants, never
single votes. The sign test asks whether more participants score a strategy above the baseline than below.
Split-half reliability is the mean Spearman correlation of the naturalness ranking between random halves of
the participants (with the Spearman–Brown step-up).</p>
"""


def render(results: Results, figures: dict[str, bytes], notes: list[str]) -> str:
    h = results.hypotheses
    parts = [
        "<!doctype html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>{_e(h['study'])}: naturalness analysis</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 8px;text-align:left}"
        "th{background:#eee}img{max-width:100%}</style>",
        "</head><body>",
        f"<h1>{_e(h['study'])}: which spine strategies look natural?</h1>",
        _participants(h),
        "<h2>Ranking</h2>", _ranking(results.scores),
        "<h2>Hypotheses</h2>", _hypotheses(h),
        "<h2>Naturalness scores</h2>", _figure(figures, "naturalness.png"),
        _table(_pivot(results.scores, "naturalness")),
        "<h3>Sign test against the baseline: two-sided p (participants above or below it)</h3>",
        _table(_pivot(results.scores, "sign_test_p", _p_value)),
        "<h2>Plackett–Luce utilities (baseline = 0)</h2>", _figure(figures, "pl_utility.png"),
        _table(_pivot(results.scores, "pl_utility")),
        "<h2>Votes</h2>", _figure(figures, "votes.png"),
        "<h3>Best–worst score: (most − least votes) / appearances</h3>",
        _table(_pivot(results.scores, "best_worst")),
        "<h2>Panel position</h2>", _table(_position(results.position_bias)),
        "<h2>Reliability</h2>", _reliability(h["reliability"]),
    ]
    if "cot.png" in figures:
        parts += ["<h2>Cost of transport</h2>", _figure(figures, "cot.png")]
    parts += [f"<h2>Hildebrand: {_e(name[11:-4])}</h2>" + _figure(figures, name)
              for name in sorted(figures) if name.startswith("hildebrand-")]
    if notes:
        parts += ["<h2>Notes</h2><ul>", *[f"<li>{_e(n)}</li>" for n in notes], "</ul>"]
    parts += ["<h2>Method</h2>", METHOD, "</body></html>"]
    return "\n".join(parts)


def _participants(h: dict[str, Any]) -> str:
    p = h["participants"]
    rules = pd.DataFrame([
        {"rule": r["rule"], "description": r["description"], "applied": "yes" if r["applied"] else "no",
         "participants removed": r["removed"]}
        for r in h["exclusion_rules"]
    ])
    return (
        f"<p>{p['total']} participants answered; {p['excluded']} were excluded and {p['included']} analysed "
        f"({h['trials_analysed']} trials; {p['incomplete']} did not finish and are kept with the trials they "
        "answered). A participant can break several rules.</p>" + _table(rules)
    )


def ranking(scores: pd.DataFrame) -> dict[str, tuple[str, list[str]]]:
    """Per gait (in table order): the metric ranked by and the strategies from most to least natural.

    Plackett–Luce utility where it is estimable for every strategy of the gait; else (e.g. one
    strategy always chosen first, so its maximum-likelihood utility is infinite) the best–worst score.
    """
    ranked = {}
    for gait, group in scores.groupby("gait", sort=False):
        pl = group[group["metric"] == "pl_utility"]
        metric = "pl_utility" if len(pl) and pl["value"].notna().all() else "best_worst"
        rows = group[group["metric"] == metric].sort_values("value", ascending=False, kind="stable")
        ranked[str(gait)] = (metric, rows["strategy"].tolist())
    return ranked


def _ranking(scores: pd.DataFrame) -> str:
    names = {"pl_utility": "Plackett–Luce utility", "best_worst": "best–worst score (Plackett–Luce not estimable)"}
    items = "".join(
        f"<li>{_e(gait)}: {' &gt; '.join(map(_e, order))} <small>by {names[metric]}</small></li>"
        for gait, (metric, order) in ranking(scores).items()
    )
    return f"<p>Most to least natural, per gait:</p><ul>{items}</ul>"


def _hypotheses(h: dict[str, Any]) -> str:
    h1 = h["H1"]
    rows = [
        {"hypothesis": h1["hypothesis"], "result": f"{h1['share']:.1%} [{h1['ci_low']:.1%}, {h1['ci_high']:.1%}] "
         f"of {h1['trials']} trials (original {h1['original']['agree']}/{h1['original']['trials']} = "
         f"{h1['original']['share']:.1%})", "verdict": h1["verdict"]},
        {"hypothesis": h["H2"]["hypothesis"], "result": _h2_result(h["H2"]), "verdict": h["H2"]["verdict"]},
        {"hypothesis": h["H3"]["hypothesis"], "result": "; ".join(
            f"{g}: rank {v['rank']}, P(first) {v['p_most_natural']:.2f}" for g, v in h["H3"]["per_gait"].items()),
         "verdict": h["H3"]["verdict"]},
        {"hypothesis": h["H4"]["hypothesis"], "result": "; ".join(
            f"{g}: rank {v['rank']} of {v['of']}, P(last) {v['p_least_natural']:.2f}"
            for g, v in h["H4"]["per_gait"].items()), "verdict": h["H4"]["verdict"]},
    ]
    weakness = f"<p>{_e(h['H2']['weakness'])}</p>" if h["H2"].get("weakness") else ""
    return _table(pd.DataFrame(rows)) + weakness


def _h2_result(h2: dict[str, Any]) -> str:
    if "per_gait" not in h2:
        return h2.get("note", "")
    return "; ".join(
        f"{g}: rho {v['spearman_rho']:.2f} (p {v['spearman_p_one_sided']:.3f}), tau {v['kendall_tau']:.2f} "
        f"(p {v['kendall_p_one_sided']:.3f})" if "spearman_rho" in v else f"{g}: {v['note']}"
        for g, v in h2["per_gait"].items()
    )


def _with_ci(row: pd.Series) -> str:
    return f"{row['value']:+.3f} [{row['ci_low']:+.3f}, {row['ci_high']:+.3f}]"


def _p_value(row: pd.Series) -> str:
    return f"{row['value']:.3g} (n = {row['n']})"


def _pivot(scores: pd.DataFrame, metric: str, cell: Callable[[pd.Series], str] = _with_ci) -> pd.DataFrame:
    """Strategies down, gaits across (in study order), one formatted cell each."""
    rows = scores[scores["metric"] == metric]
    return _grid(rows.assign(cell=rows.apply(cell, axis=1)), "strategy", "gait")


def _position(position: pd.DataFrame) -> pd.DataFrame:
    rows = position[position["gait"] == "all"]
    cell = rows.apply(lambda r: f"{r['value']:.3f} [{r['ci_low']:.3f}, {r['ci_high']:.3f}]", axis=1)
    return _grid(rows.assign(cell=cell), "metric", "panel")


def _grid(rows: pd.DataFrame, down: str, across: str) -> pd.DataFrame:
    table = rows.pivot(index=down, columns=across, values="cell")
    table = table.reindex(index=list(dict.fromkeys(rows[down])), columns=list(dict.fromkeys(rows[across])))
    return table.rename_axis(index=None, columns=None).reset_index(names=down)


def _reliability(reliability: dict[str, float]) -> str:
    if not reliability:
        return "<p>Too few participants to split.</p>"
    names = [k for k in reliability if not k.endswith("_spearman_brown")]
    return _table(pd.DataFrame({
        "ranking": names,
        "split-half Spearman": [reliability[k] for k in names],
        "Spearman-Brown (full length)": [reliability[f"{k}_spearman_brown"] for k in names],
    }))


def _figure(figures: dict[str, bytes], name: str) -> str:
    if name not in figures:
        return ""
    data = base64.b64encode(figures[name]).decode("ascii")
    return f"<p><img alt='{_e(name)}' src='data:image/png;base64,{data}'></p>"


def _table(frame: pd.DataFrame) -> str:
    return frame.to_html(index=False, escape=True, na_rep="", float_format=lambda v: f"{v:.3f}")


def _e(text: Any) -> str:
    return html.escape(str(text))


def hypotheses_json(results: Results) -> str:
    """Strict JSON: numpy scalars as numbers, NaN (not estimable) as null."""
    return json.dumps(_plain(results.hypotheses), indent=2, allow_nan=False) + "\n"


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
