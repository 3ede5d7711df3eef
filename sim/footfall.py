"""Footfall analysis: which feet were down when, measured from the simulator's contact flags.

Phases are the gait clock's front-left reference phase φ in [0, 1) (0 = FL's
commanded touchdown), so the measured pattern lines up with the commanded one.
Contacts flicker for a step or two at touchdown and lift-off; runs shorter than
`min_samples` are treated as noise before any event is counted.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from sim.gait import GaitSpec, load_gait, parse_gait, planned_stance
from sim.model import LEGS
from sim.runlog import read_run
from spinestudy.errors import SpineStudyError
from spinestudy.files import write_atomic

PHASE_BINS = 100
LEG_LABELS = ("FL", "FR", "RL", "RR")
SLIP_SPEED_MPS = 0.05  # a foot in contact moving faster than this over the ground is slipping


@dataclass(frozen=True)
class Footfall:
    """Footfall statistics of one run's steady window; per-leg arrays in LEGS order."""

    duty: np.ndarray  # (4,) fraction of the window each foot is in contact
    stance_fraction: np.ndarray  # (4, PHASE_BINS) mean contact at each phase bin, over cycles
    touchdown_phases: tuple[np.ndarray, ...]  # per leg: φ at each touchdown
    touchdown_phase_mean: np.ndarray  # (4,) circular mean of the touchdown phase, cycles
    touchdown_phase_std: np.ndarray  # (4,) circular standard deviation, cycles (nan without touchdowns)
    cycles: int  # whole gait cycles in the window

    def touchdown_order(self, tolerance: float = 0.05) -> tuple[str, ...]:
        """Legs in the order their mean touchdowns follow FL's within a cycle (FL first).

        Touchdowns within `tolerance` cycles of each other (a trot's diagonal pair) count
        as simultaneous and keep LEGS order, as `GaitSpec.touchdown_order` does for ties.
        """
        # legs landing up to `tolerance` before FL belong to FL's beat, not to the end of the cycle
        lag = np.mod(self.touchdown_phase_mean - self.touchdown_phase_mean[0] + tolerance, 1.0) - tolerance
        by_lag = np.argsort(lag, kind="stable")
        beat = np.zeros(4, dtype=int)  # a new beat starts where the gap to the previous touchdown exceeds tolerance
        beat[by_lag] = np.concatenate(([0], np.cumsum(np.diff(lag[by_lag]) > tolerance)))
        return tuple(LEGS[i] for i in np.lexsort((np.arange(4), beat)))


def slip_shares(contacts: np.ndarray, slip_speed: np.ndarray, threshold: float = SLIP_SPEED_MPS) -> np.ndarray:
    """Per foot (4,), the share of its contact steps in which its lowest point slides faster than
    `threshold` over the ground; NaN for a foot never in contact. contacts, slip_speed: (n, 4)."""
    contacts = np.asarray(contacts, dtype=bool)
    slipping = (np.asarray(slip_speed) > threshold) & contacts
    steps = contacts.sum(axis=0)
    return np.where(steps > 0, slipping.sum(axis=0) / np.maximum(steps, 1), np.nan)


def debounce(contact: np.ndarray, min_samples: int) -> np.ndarray:
    """Contact flags (N,) with gaps, then blips, shorter than min_samples removed."""
    out = np.asarray(contact, dtype=bool).copy()
    for value in (False, True):
        edges = np.flatnonzero(np.diff(np.concatenate(([not out[0]], out, [not out[-1]]))))
        for start, stop in itertools.pairwise(edges):
            inner = start > 0 and stop < len(out)  # leave runs that touch the window edges alone
            if out[start] == value and inner and stop - start < min_samples:
                out[start:stop] = not value
    return out


def _circular(phases: np.ndarray) -> tuple[float, float]:
    """Circular mean and standard deviation (in cycles) of phases in [0, 1)."""
    if len(phases) == 0:
        return float("nan"), float("nan")
    z = np.mean(np.exp(2j * np.pi * phases))
    resultant = min(float(np.abs(z)), 1.0)
    std = np.sqrt(-2.0 * np.log(resultant)) / (2 * np.pi) if resultant > 0 else float("inf")
    return float(np.mod(np.angle(z) / (2 * np.pi), 1.0)), float(std)


def analyse_footfall(phase: np.ndarray, contacts: np.ndarray, min_samples: int = 3) -> Footfall:
    """Footfall of a steady window: phase (N,) FL-reference φ, contacts (N, 4) bool, LEGS order."""
    phase = np.asarray(phase, dtype=float)
    flags = np.column_stack([debounce(contacts[:, i], min_samples) for i in range(4)])
    wraps = np.flatnonzero(np.diff(phase) < -0.5) + 1  # the clock restarts a cycle
    if len(wraps) >= 2:  # whole cycles only, so no phase is over-represented
        phase, flags = phase[wraps[0] : wraps[-1]], flags[wraps[0] : wraps[-1]]
    bins = np.minimum((phase * PHASE_BINS).astype(int), PHASE_BINS - 1)
    counts = np.bincount(bins, minlength=PHASE_BINS)
    stance = np.vstack([np.bincount(bins, weights=flags[:, i], minlength=PHASE_BINS) for i in range(4)])
    seen = counts > 0  # bins finer than the control rate stay empty: fill them from their neighbours
    centres = (np.arange(PHASE_BINS) + 0.5) / PHASE_BINS
    stance_fraction = np.vstack(
        [np.interp(centres, centres[seen], stance[i, seen] / counts[seen], period=1.0) for i in range(4)]
    )
    touchdowns = tuple(phase[1:][np.diff(flags[:, i].astype(int)) == 1] for i in range(4))
    stats = np.array([_circular(td) for td in touchdowns])
    return Footfall(
        duty=flags.mean(axis=0),
        stance_fraction=stance_fraction,
        touchdown_phases=touchdowns,
        touchdown_phase_mean=stats[:, 0],
        touchdown_phase_std=stats[:, 1],
        cycles=max(len(wraps) - 1, 0),
    )


def commanded_pattern(gait: GaitSpec, vx: float) -> np.ndarray:
    """(4, PHASE_BINS) 0/1: the stance the gait commands at each phase bin (bin centres)."""
    centres = (np.arange(PHASE_BINS) + 0.5) / PHASE_BINS
    return np.column_stack([planned_stance(phi, gait, vx) for phi in centres]).astype(float)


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
