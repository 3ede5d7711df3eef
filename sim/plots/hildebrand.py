"""Plots of a run's footfalls: the Hildebrand diagram beside the commanded pattern, and touchdown consistency.

`spinestudy simulate --plots` and the analysis' report draw them from a run log;
the run itself never imports this module (nor matplotlib).
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from sim.control.gait import load_gait, parse_gait
from sim.control.model import LEGS
from sim.runs.footfall import LEG_LABELS, Footfall, analyse_footfall, commanded_pattern
from sim.runs.runlog import read_run
from spinestudy.errors import SpineStudyError
from spinestudy.files import write_atomic


def _pattern(ax: Axes, pattern: np.ndarray, title: str) -> None:
    ax.imshow(
        pattern, aspect="auto", cmap="Greys", vmin=0.0, vmax=1.0, extent=(0, 100, 3.5, -0.5), interpolation="nearest"
    )
    ax.set_yticks(range(4), LEG_LABELS)
    ax.set_xlabel("gait cycle (%), FL touchdown = 0")
    ax.set_title(title)


def hildebrand_figure(footfall: Footfall, commanded: np.ndarray, title: str) -> Figure:
    """Measured average stance (black = always in contact) beside the commanded pattern."""
    fig = Figure(figsize=(10, 3.2), layout="constrained")
    measured, planned = fig.subplots(1, 2, sharey=True)
    duty = ", ".join(f"{label} {d:.2f}" for label, d in zip(LEG_LABELS, footfall.duty, strict=True))
    _pattern(measured, footfall.stance_fraction, f"measured ({footfall.cycles} cycles)\nduty {duty}")
    _pattern(planned, commanded, "commanded")
    fig.suptitle(title)
    return fig


def consistency_figure(footfall: Footfall, title: str) -> Figure:
    """Touchdown phase of every step per foot, and its circular standard deviation."""
    fig = Figure(figsize=(10, 3.2), layout="constrained")
    steps, spread = fig.subplots(1, 2)
    for i, label in enumerate(LEG_LABELS):
        td, mean = footfall.touchdown_phases[i], footfall.touchdown_phase_mean[i]
        unwrapped = mean + np.mod(td - mean + 0.5, 1.0) - 0.5  # around its mean, so FL's 0/100 % stays one band
        steps.plot(np.arange(len(td)), unwrapped * 100, "o", ms=3, label=label)
    steps.set_xlabel("step")
    steps.set_ylabel("touchdown phase (% cycle)")
    steps.legend(ncols=4, fontsize="small")
    spread.bar(LEG_LABELS, np.nan_to_num(footfall.touchdown_phase_std) * 100, color="0.4")
    spread.set_ylabel("touchdown phase std (% cycle)")
    fig.suptitle(title)
    return fig


def save_footfall_plots(run_dir: Path) -> list[Path]:
    """hildebrand.png and footfall.png for a run, from its steady window, beside its log."""
    run = read_run(run_dir)
    gait_name, vx = run.meta.gait, float(run.meta.cmd_vx)
    recorded = run.meta.params.get("params", {}).get("gait")  # the timing the run used, preset included
    try:
        gait = parse_gait(gait_name, recorded, str(run_dir)) if isinstance(recorded, dict) else load_gait(gait_name)
    except SpineStudyError:
        raise SpineStudyError(f"gait {gait_name!r} has no footfall pattern to plot") from None
    log = run.timeseries
    start = run.meta.steady_start
    steady = log[log["t"] >= start] if start is not None else log
    if len(steady) < 2:
        raise SpineStudyError(f"{run_dir}: the run has no steady window to analyse")
    footfall = analyse_footfall(steady["phase"].to_numpy(), steady[[f"contact_{leg}" for leg in LEGS]].to_numpy(bool))
    title = f"{gait_name} {vx:g} m/s, {run.meta.strategy} spine"
    if float(run.meta.cmd_wz):
        title += f", {float(run.meta.cmd_wz):g} rad/s"
    figures = {
        "hildebrand.png": hildebrand_figure(footfall, commanded_pattern(gait, vx), title),
        "footfall.png": consistency_figure(footfall, title),
    }
    paths = []
    for name, figure in figures.items():
        path = Path(run_dir) / name
        write_atomic(path, partial(figure.savefig, dpi=120, format="png"))
        paths.append(path)
    return paths
