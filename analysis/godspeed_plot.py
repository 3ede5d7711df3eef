"""godspeed.png: each strategy's mean rating per sub-scale with its 95 % interval (matplotlib, off the path of
the numbers, as analysis/plots.py is)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure


def rating_means(means: pd.DataFrame) -> Figure:
    """One panel per sub-scale: the strategies' means on the scale's 1-5 range, each interval from its bounds."""
    scales = list(dict.fromkeys(means["scale"]))
    fig = Figure(figsize=(3.4 * len(scales), 3.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(scales), sharey=True))
    for ax, scale in zip(axes, scales, strict=True):
        part = means[means["scale"] == scale]
        y = np.arange(len(part))
        ax.plot(part["mean"], y, "o", color="tab:blue")
        ax.hlines(y, part["ci_low"], part["ci_high"], color="black", lw=1.2)
        ax.set_yticks(y, part["strategy"])
        ax.set_xlim(1, 5)
        ax.axvline(3, color="grey", lw=0.8, ls="--")
        ax.set_title(scale)
        ax.set_xlabel("mean rating (1-5)")
    axes[0].invert_yaxis()
    return fig
