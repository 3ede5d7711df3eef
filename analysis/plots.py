"""The report's figures, drawn from the tidy tables (matplotlib's object API, no pyplot state)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from analysis.cot import rows_of_arm
from analysis.power import TARGET_POWER, PowerCurve
from analysis.scores import ALL_GAITS
from spinestudy.study import Study


def score_bars(scores: pd.DataFrame, metric: str, label: str, bounds: tuple[float, float] | None = None) -> Figure:
    """One panel per gait (and all gaits): a metric per strategy with its 95% CI, every panel on one x range
    (`bounds`, the scale's range, if given; else the span of every value and interval) so bars compare across
    panels.

    Each interval is drawn from its own bounds, not as an error about the bar: a percentile bootstrap interval
    of a few participants need not contain the point estimate. A missing bound draws nothing."""
    rows = scores[scores["metric"] == metric]
    gaits = list(dict.fromkeys(rows["gait"]))
    fig = Figure(figsize=(3.2 * len(gaits), 3.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(gaits), sharey=True, sharex=True))
    axes[0].set_xlim(*(bounds or _span(rows[["value", "ci_low", "ci_high"]].to_numpy())))
    for ax, gait in zip(axes, gaits, strict=True):
        part = rows[rows["gait"] == gait]
        y = np.arange(len(part))
        colours = ["tab:green" if v > 0 else "tab:red" for v in part["value"]]
        ax.barh(y, part["value"], color=colours, alpha=0.8)
        ax.hlines(y, part["ci_low"], part["ci_high"], color="black", lw=1.2)
        ax.vlines(np.r_[part["ci_low"], part["ci_high"]], np.r_[y, y] - 0.15, np.r_[y, y] + 0.15, color="black", lw=1.2)
        ax.set_yticks(y, part["strategy"])
        ax.axvline(0, color="black", lw=0.8)
        ax.set_title(gait)
        ax.set_xlabel(label)
    axes[0].invert_yaxis()
    return fig


def _span(values: np.ndarray) -> tuple[float, float]:
    """The range of the finite values, 0 included, with a 5 % margin."""
    finite = np.append(values[np.isfinite(values)], 0.0)
    low, high = float(finite.min()), float(finite.max())
    margin = 0.05 * (high - low or 1.0)
    return low - margin, high + margin


def naturalness_against_cot(points: pd.DataFrame) -> Figure:
    """H2's data: each strategy's naturalness against its CoT at the filmed command, one panel per gait,
    all on one naturalness range (−1 to 1)."""
    gaits = list(dict.fromkeys(points["gait"]))
    fig = Figure(figsize=(3.4 * len(gaits), 3.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(gaits), sharey=True))
    for ax, gait in zip(axes, gaits, strict=True):
        part = points[(points["gait"] == gait) & np.isfinite(points["cot"]) & np.isfinite(points["naturalness"])]
        ax.scatter(part["cot"], part["naturalness"], color="tab:blue")
        for strategy, x, y in zip(part["strategy"], part["cot"], part["naturalness"], strict=True):
            ax.annotate(strategy, (x, y), textcoords="offset points", xytext=(4, 4), fontsize="small")
        ax.axhline(0, color="black", lw=0.8)
        ax.set_title(gait)
        ax.set_xlabel("cost of transport")
    axes[0].set_ylim(-1.05, 1.05)
    axes[0].set_ylabel("naturalness vs baseline")
    return fig


def vote_counts(scores: pd.DataFrame) -> Figure:
    """Most- and least-natural votes per strategy and gait, the baseline's halved (the paper's figure)."""
    gaits = [g for g in dict.fromkeys(scores["gait"]) if g != ALL_GAITS]
    fig = Figure(figsize=(3.6 * len(gaits), 3.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(gaits), sharey=True))
    for ax, gait in zip(axes, gaits, strict=True):
        most = scores[(scores["gait"] == gait) & (scores["metric"] == "most_votes")]
        least = scores[(scores["gait"] == gait) & (scores["metric"] == "least_votes")]
        x = np.arange(len(most))
        ax.bar(x - 0.2, most["value"], 0.4, label="most natural", color="tab:green")
        ax.bar(x + 0.2, least["value"], 0.4, label="least natural", color="tab:red")
        ax.set_xticks(x, most["strategy"], rotation=30, ha="right")
        ax.set_title(gait)
    axes[0].set_ylabel("votes (baseline halved)")
    axes[0].legend(fontsize="small")
    return fig


def cot_against_speed(cot: pd.DataFrame, study: Study) -> Figure:
    """Stable runs' CoT against the command in the study's arm, one panel per gait, the filmed command marked."""
    cot = rows_of_arm(cot, study.study.arm)
    gaits = [g for g in study.gaits if (cot["gait"] == g).any()]
    fig = Figure(figsize=(4 * max(len(gaits), 1), 3.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, max(len(gaits), 1)))
    for ax, gait in zip(axes, gaits, strict=False):  # no gait ran: one empty axis, no gait
        rows = cot[(cot["gait"] == gait) & cot["stable"]]
        command = study.gaits[gait]
        turning = rows["cmd_wz"].nunique() > 1 and rows["cmd_vx"].nunique() == 1
        axis, filmed = ("cmd_wz", command.wz) if turning else ("cmd_vx", command.vx)
        for strategy, part in rows.groupby("strategy"):
            part = part.sort_values(axis)
            ax.plot(part[axis], part["cot"], "o-", ms=3, label=strategy)
        ax.axvline(filmed, color="grey", ls="--", lw=0.8)
        ax.set_xlabel("commanded yaw rate (rad/s)" if turning else "commanded speed (m/s)")
        ax.set_ylabel("cost of transport")
        ax.set_title(gait)
    if gaits:
        axes[0].legend(fontsize="small")
    return fig


def power_curves(curves: Sequence[PowerCurve]) -> Figure:
    """Power against analysed participants, one line per effect, the 80 % target and each crossing marked."""
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    for curve in curves:
        (line,) = ax.plot(
            curve.participants,
            curve.power,
            "o-",
            ms=4,
            label=f"Δ {curve.effect.delta:+.2f} ({curve.effect.gait}/{curve.effect.strategy})",
        )
        if curve.needed is not None:
            ax.axvline(curve.needed, color=line.get_color(), ls=":", lw=1)
    ax.axhline(TARGET_POWER, color="grey", ls="--", lw=0.8)
    ax.set_xscale("log")
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("analysed participants (log scale)")
    ax.set_ylabel("power (95% CI excludes 0)")
    ax.legend(fontsize="small")
    return fig
