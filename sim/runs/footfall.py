"""Footfall analysis: which feet were down when, measured from the simulator's contact flags.

Phases are the gait clock's front-left reference phase φ in [0, 1) (0 = FL's
commanded touchdown), so the measured pattern lines up with the commanded one.
Contacts flicker for a step or two at touchdown and lift-off; runs shorter than
`min_samples` are treated as noise before any event is counted. Every run
records its slip shares from here; the plots of a run's footfalls are
sim/plots/hildebrand.py, so that runs (and Dask workers) never load matplotlib.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from sim.control.gait import GaitSpec, planned_stance
from sim.control.model import LEGS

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
