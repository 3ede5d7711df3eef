"""Cost-of-transport sweeps: every strategy over a grid of speed commands, and the walk-trot crossover.

`spinestudy sweep --gait walk|trot|turn ...` simulates the grid through `sim.experiments.batch`
(Dask, cached by run digest) and writes into `--out`:
  cot.csv          one row per run (rows of earlier sweeps into the same directory are kept,
                   so a walk sweep and a trot sweep, or the two arms, end up in one table)
  cot.png          CoT against speed per strategy, walk solid, trot dashed, crossovers marked;
                   CoT against yaw rate for turning; one row of panels per arm
  cot_legs.png     the same for the legs-only CoT
  turn_range.png   with turning runs: each strategy's stable turning range and its unstable commands
  transitions.csv  per arm and strategy: the walk-trot crossover speed with its bootstrap interval, and
                   the stable ranges (the turning range: contiguous around ω = 0)
A run that is unstable (sim/runs/stability.py) counts as a failure: it stays in cot.csv with its
`unstable_reason` and is left out of the curves, crossovers and stable ranges.
Schemas: docs/sweeps.md.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sim.defaults import DEFAULT_ARM, STRATEGY_NAMES
from sim.experiments.batch import BatchReport, check_output_dir, check_workers, run_batch
from sim.runs.run import RunConfig
from spinestudy.errors import SpineStudyError
from spinestudy.files import write_atomic

if TYPE_CHECKING:  # matplotlib loads in the functions that draw, not with the module
    from matplotlib.figure import Figure

SWEEP_GAITS = ("walk", "trot", "turn")
# gait -> (vx range, wz range) as a:b:step; the original study's grids
DEFAULT_GRIDS = {
    "walk": ("0.1:1.0:0.05", "0"),
    "trot": ("0.1:1.8:0.05", "0"),
    "turn": ("0.3", "-1.2:1.2:0.1"),
}
COT_COLUMNS = (
    "arm",
    "gait",
    "timing",
    "strategy",
    "cmd_vx",
    "cmd_wz",
    "stable",
    "unstable_reason",
    "cot",
    "cot_legs",
    "mean_vx",
    "mean_wz",
    "run_dir",
    "error",
)
MAX_GRID_POINTS = 1000
BOOTSTRAP_DRAWS = 1000  # parametric bootstrap draws behind each crossover's interval (a fixed seed: reproducible)


def parse_range(text: str, option: str) -> np.ndarray:
    """Values of 'a:b:step' (both ends included) or a single number 'a'."""
    parts = text.split(":")
    if len(parts) not in (1, 3):
        raise SpineStudyError(f"{option} must be a:b:step or a single number, got {text!r}")
    try:
        numbers = [float(p) for p in parts]
    except ValueError:
        raise SpineStudyError(f"{option} must be a:b:step with numbers, got {text!r}") from None
    if not all(math.isfinite(n) for n in numbers):
        raise SpineStudyError(f"{option} values must be finite, got {text!r}")
    if len(numbers) == 1:
        return np.array(numbers)
    start, stop, step = numbers
    if step <= 0:
        raise SpineStudyError(f"{option}: step must be positive, got {step:g} in {text!r}")
    if stop < start:
        raise SpineStudyError(f"{option}: end {stop:g} is below start {start:g} in {text!r}")
    count = math.floor((stop - start) / step + 1e-9) + 1
    if count > MAX_GRID_POINTS:
        raise SpineStudyError(f"{option}: {text!r} gives {count} values, more than {MAX_GRID_POINTS}")
    return np.round(start + step * np.arange(count), 10)


def strategies_for(choice: str) -> tuple[str, ...]:
    if choice == "all":
        return STRATEGY_NAMES
    if choice not in STRATEGY_NAMES:
        raise SpineStudyError(f"unknown strategy {choice!r}; use all or one of: {', '.join(STRATEGY_NAMES)}")
    return (choice,)


def sweep_configs(
    gait: str,
    strategies: Sequence[str],
    vx: Collection[float],
    wz: Collection[float],
    duration: float,
    arm: str = DEFAULT_ARM,
    timing: str | None = None,
) -> list[RunConfig]:
    """One RunConfig per strategy and command, with each strategy's packaged parameters."""
    if gait not in SWEEP_GAITS:
        raise SpineStudyError(f"unknown sweep gait {gait!r}; valid gaits: {', '.join(SWEEP_GAITS)}")
    return [
        RunConfig.create(
            gait=gait, strategy=s, cmd_vx=float(v), cmd_wz=float(w), duration=duration, arm=arm, timing=timing
        )
        for s in strategies
        for v in vx
        for w in wz
    ]


def cot_table(report: BatchReport) -> pd.DataFrame:
    """One cot.csv row per run; a failed run keeps its command and error, and counts as unstable."""
    rows = []
    for o in report.outcomes:
        meta = o.meta
        rows.append(
            {
                "arm": o.config.arm,
                "gait": o.config.gait,
                "timing": o.config.timing or "",
                "strategy": o.config.strategy,
                "cmd_vx": o.config.cmd_vx,
                "cmd_wz": o.config.cmd_wz,
                "stable": meta is not None and meta.stable,
                "unstable_reason": "failed" if meta is None else meta.unstable_reason or "",
                "cot": None if meta is None else meta.cot,
                "cot_legs": None if meta is None else meta.cot_legs,
                "mean_vx": None if meta is None else meta.mean_vx,
                "mean_wz": None if meta is None else meta.mean_wz,
                "run_dir": str(o.run_dir),
                "error": o.error or "",
            }
        )
    table = pd.DataFrame(rows, columns=list(COT_COLUMNS))
    for column in ("cot", "cot_legs", "mean_vx", "mean_wz"):
        table[column] = pd.to_numeric(table[column])
    return table


def with_arm(table: pd.DataFrame) -> pd.DataFrame:
    """A table of an older sweep (no arm, timing or unstable_reason columns) as this version writes it."""
    table = table.copy()
    for column, default in (("arm", DEFAULT_ARM), ("timing", ""), ("unstable_reason", "")):
        if column not in table:
            table[column] = default
    return table[[c for c in COT_COLUMNS if c in table] + [c for c in table if c not in COT_COLUMNS]]


def merge_tables(old: pd.DataFrame | None, new: pd.DataFrame) -> pd.DataFrame:
    """New rows replace old rows with the same arm, gait, strategy and command; the rest are kept."""
    new = with_arm(new)
    if old is None or old.empty:
        return new.reset_index(drop=True)
    old = with_arm(old)

    def key(t: pd.DataFrame) -> pd.Series:
        return (
            t["arm"]
            + "|"
            + t["gait"]
            + "|"
            + t["strategy"]
            + "|"
            + t["cmd_vx"].round(6).astype(str)
            + "|"
            + t["cmd_wz"].round(6).astype(str)
        )

    kept = old[~key(old).isin(set(key(new)))]
    merged = pd.concat([kept, new], ignore_index=True)
    return merged.sort_values(["arm", "gait", "strategy", "cmd_wz", "cmd_vx"], kind="stable").reset_index(drop=True)


def _stable_curve(table: pd.DataFrame, gait: str, strategy: str, column: str) -> tuple[np.ndarray, np.ndarray]:
    """(speeds, values) of one strategy's stable straight runs; `table` holds one arm."""
    rows = table[(table.gait == gait) & (table.strategy == strategy) & table.stable & table[column].notna()]
    rows = rows[np.isclose(rows.cmd_wz, 0.0)].sort_values("cmd_vx")
    return rows.cmd_vx.to_numpy(float), rows[column].to_numpy(float)


def _common_speeds(walk: tuple[np.ndarray, np.ndarray], trot: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The speeds of either curve inside both curves' range; empty when they overlap at fewer than two."""
    (vw, _), (vt, _) = walk, trot
    if len(vw) < 2 or len(vt) < 2:
        return np.empty(0)
    low, high = max(vw[0], vt[0]), min(vw[-1], vt[-1])
    speeds = np.unique(np.concatenate((vw, vt)))
    speeds = speeds[(speeds >= low - 1e-9) & (speeds <= high + 1e-9)]
    return speeds if len(speeds) >= 2 else np.empty(0)


def _interpolation(speeds: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The matrix M with M @ values = np.interp(speeds, grid, values): linear interpolation is linear in the values."""
    return np.column_stack([np.interp(speeds, grid, unit) for unit in np.eye(len(grid))])


def _first_crossings(speeds: np.ndarray, gap: np.ndarray) -> np.ndarray:
    """Per row of `gap` (trot minus walk CoT at `speeds`): the first speed where it falls from > 0 to <= 0, by
    linear interpolation; NaN where it never does."""
    down = (gap[:, :-1] > 0) & (gap[:, 1:] <= 0)
    cell = down.argmax(axis=1)
    rows = np.arange(len(gap))
    before, after = gap[rows, cell], gap[rows, cell + 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        crossing = speeds[cell] + (speeds[cell + 1] - speeds[cell]) * before / (before - after)
    return np.where(down.any(axis=1), crossing, math.nan)


def crossover_speed(walk: tuple[np.ndarray, np.ndarray], trot: tuple[np.ndarray, np.ndarray]) -> float:
    """The lowest speed at which trotting becomes cheaper than walking (linear interpolation).

    Both curves are interpolated onto the speeds of either within their common stable
    range; NaN if the curves do not overlap or trot is never (or always) cheaper there.
    """
    speeds = _common_speeds(walk, trot)
    if not len(speeds):
        return math.nan
    gap = np.interp(speeds, *trot) - np.interp(speeds, *walk)  # > 0: walking is cheaper
    return float(_first_crossings(speeds, gap[None, :])[0])


def curve_noise(speeds: np.ndarray, cot: np.ndarray) -> float:
    """The relative scatter of one CoT curve about its smooth trend: the robust standard deviation (1.4826 x the
    median absolute value) of Gasser, Sroka and Jennen-Steinmetz's pseudo-residuals of log CoT, each point against
    the line through its two neighbours. Difference-based, so it needs no model of the curve; the median keeps the
    few points where the curve bends sharply (the lowest speeds) from counting as noise. NaN below 3 points."""
    if len(speeds) < 3:
        return math.nan
    x, y = np.asarray(speeds, float), np.log(np.asarray(cot, float))
    span = x[2:] - x[:-2]
    a, b = (x[2:] - x[1:-1]) / span, (x[1:-1] - x[:-2]) / span
    pseudo = (a * y[:-2] + b * y[2:] - y[1:-1]) / np.sqrt(a**2 + b**2 + 1)
    return float(1.4826 * np.median(np.abs(pseudo)))


def crossover_interval(
    walk: tuple[np.ndarray, np.ndarray],
    trot: tuple[np.ndarray, np.ndarray],
    walk_noise: float,
    trot_noise: float,
    draws: int = BOOTSTRAP_DRAWS,
    seed: int = 0,
) -> tuple[float, float, float]:
    """(low, high, share): the 95 % percentile interval of the crossover over a parametric bootstrap, and the share
    of draws that cross at all. Each draw multiplies every run's CoT by exp(noise x z), z standard normal, each
    curve with its own relative noise (`curve_noise`), and finds the crossover as `crossover_speed` does. The
    interval is over the draws that cross; NaN if none does or a noise is unknown."""
    speeds = _common_speeds(walk, trot)
    if not len(speeds) or not (math.isfinite(walk_noise) and math.isfinite(trot_noise)):
        return math.nan, math.nan, math.nan
    rng = np.random.default_rng(seed)
    (vw, cw), (vt, ct) = walk, trot
    walk_draws = cw * np.exp(walk_noise * rng.standard_normal((draws, len(cw))))
    trot_draws = ct * np.exp(trot_noise * rng.standard_normal((draws, len(ct))))
    gap = trot_draws @ _interpolation(speeds, vt).T - walk_draws @ _interpolation(speeds, vw).T
    crossings = _first_crossings(speeds, gap)
    crossings = crossings[np.isfinite(crossings)]
    if not len(crossings):
        return math.nan, math.nan, 0.0
    low, high = np.percentile(crossings, [2.5, 97.5])
    return float(low), float(high), len(crossings) / draws


def stable_turn_range(wz: np.ndarray, stable: np.ndarray) -> tuple[float, float]:
    """The contiguous interval of swept yaw rates around 0 where every run is stable: from ω = 0 outwards, each
    side up to the last stable command before its first unstable one (or the grid's end). `wz` and `stable` are
    per run; a yaw rate counts as stable only if every run at it is. NaN, NaN if ω = 0 was not run or is unstable."""
    frame = pd.DataFrame({"wz": np.round(np.asarray(wz, float), 6), "stable": np.asarray(stable, bool)})
    per_rate = frame.groupby("wz").stable.all().sort_index()
    rates, ok = per_rate.index.to_numpy(float), per_rate.to_numpy(bool)
    zero = np.flatnonzero(np.isclose(rates, 0.0))
    if not len(zero) or not ok[zero[0]]:
        return math.nan, math.nan
    low = high = zero[0]
    while low > 0 and ok[low - 1]:
        low -= 1
    while high < len(rates) - 1 and ok[high + 1]:
        high += 1
    return float(rates[low]), float(rates[high])


def _stable_span(table: pd.DataFrame, gait: str, strategy: str, column: str) -> tuple[float, float]:
    values = table[(table.gait == gait) & (table.strategy == strategy) & table.stable][column]
    return (float(values.min()), float(values.max())) if len(values) else (math.nan, math.nan)


def _arms(table: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    table = with_arm(table)
    return [(arm, table[table.arm == arm]) for arm in sorted(set(table.arm), key=lambda a: (a != DEFAULT_ARM, a))]


def transitions_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per arm and strategy: the crossovers and the stable ranges."""
    return pd.concat([_transitions(arm, rows) for arm, rows in _arms(table)], ignore_index=True)


def _transitions(arm: str, table: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for strategy in [s for s in STRATEGY_NAMES if s in set(table.strategy)]:
        row: dict[str, object] = {"arm": arm, "strategy": strategy}
        for column, name in (("cot", "crossover_vx"), ("cot_legs", "crossover_vx_legs")):
            walk, trot = _stable_curve(table, "walk", strategy, column), _stable_curve(table, "trot", strategy, column)
            noise = {gait: curve_noise(*curve) for gait, curve in (("walk", walk), ("trot", trot))}
            row[name] = crossover_speed(walk, trot)
            row[f"{name}_low"], row[f"{name}_high"], row[f"{name}_share"] = crossover_interval(
                walk, trot, noise["walk"], noise["trot"]
            )
            if column == "cot":
                row["walk_cot_noise"], row["trot_cot_noise"] = noise["walk"], noise["trot"]
        for gait, column in (("walk", "cmd_vx"), ("trot", "cmd_vx"), ("turn", "cmd_wz")):
            row[f"{gait}_stable_{column}_min"], row[f"{gait}_stable_{column}_max"] = _stable_span(
                table, gait, strategy, column
            )
        turning = table[(table.gait == "turn") & (table.strategy == strategy)]
        row["turn_range_wz_min"], row["turn_range_wz_max"] = stable_turn_range(
            turning.cmd_wz.to_numpy(float), turning.stable.to_numpy(bool)
        )
        rows.append(row)
    return pd.DataFrame(rows)


def cot_figure(table: pd.DataFrame, transitions: pd.DataFrame, column: str) -> Figure:
    """CoT (or legs-only CoT) of the stable runs: vs speed for walk/trot, vs yaw rate for turn; a row per arm."""
    arms = _arms(table)
    turning_any = bool(((table.gait == "turn") & table.stable).any())
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12 if turning_any else 7, 4.5 * len(arms)), layout="constrained")
    grid = fig.subplots(len(arms), 2 if turning_any else 1, squeeze=False)
    label = "CoT" if column == "cot" else "legs-only CoT"
    crossover = "crossover_vx" if column == "cot" else "crossover_vx_legs"
    for axes, (arm, rows) in zip(grid, arms, strict=True):
        _draw_arm(
            axes,
            rows,
            transitions[transitions.arm == arm] if "arm" in transitions else transitions,
            column,
            label,
            crossover,
        )
        suffix = "" if len(arms) == 1 and arm == DEFAULT_ARM else f" [arm: {arm}]"
        axes[0].set_title(f"{label}: walk solid, trot dashed, X = crossover, bar = its 95 % interval{suffix}")
        if len(axes) > 1:
            axes[1].set_title(axes[1].get_title() + suffix)
    return fig


def _draw_arm(
    axes: np.ndarray, table: pd.DataFrame, transitions: pd.DataFrame, column: str, label: str, crossover: str
) -> None:
    turning = table[(table.gait == "turn") & table.stable]
    for i, strategy in enumerate(s for s in STRATEGY_NAMES if s in set(table.strategy)):
        colour = f"C{i}"
        for gait, style in (("walk", "-"), ("trot", "--")):
            v, c = _stable_curve(table, gait, strategy, column)
            if len(v):
                axes[0].plot(v, c, style, color=colour, marker=".", label=f"{strategy} {gait}")
        mine = transitions[transitions.strategy == strategy]
        if len(mine) and math.isfinite(mine[crossover].iloc[0]):
            v, c = _stable_curve(table, "walk", strategy, column)
            at = float(mine[crossover].iloc[0])
            axes[0].plot(at, np.interp(at, v, c), "X", color=colour, ms=11, mec="k")
            low, high = mine[f"{crossover}_low"].iloc[0], mine[f"{crossover}_high"].iloc[0]
            if math.isfinite(low):  # the 95 % bootstrap interval, at the crossover's height
                axes[0].hlines(np.interp(at, v, c), low, high, color=colour, lw=2.5)
        rows = turning[turning.strategy == strategy].sort_values("cmd_wz")
        if len(rows) and len(axes) > 1:
            axes[1].plot(rows.cmd_wz, rows[column], "-", color=colour, marker=".", label=strategy)
    axes[0].set_xlabel("commanded speed (m/s)")
    axes[0].set_ylabel(f"{label} (log scale)")
    if axes[0].get_lines():
        axes[0].set_yscale("log")
    if len(axes) > 1:
        axes[1].set_xlabel("commanded yaw rate (rad/s)")
        axes[1].set_ylabel(label)
        if len(turning):
            axes[1].set_title(f"{label} turning at {turning.cmd_vx.iloc[0]:g} m/s")
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:  # a sweep may hold only turning or only straight runs
            ax.legend(fontsize="small", ncols=2)


def turn_range_figure(table: pd.DataFrame, transitions: pd.DataFrame) -> Figure:
    """Per arm and strategy: every turning command swept (dot stable, red x not) and the stable range as a bar."""
    table = with_arm(table)
    pairs = [
        (arm, s) for arm, rows in _arms(table) for s in STRATEGY_NAMES if s in set(rows[rows.gait == "turn"].strategy)
    ]
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 1.0 + 0.45 * len(pairs)), layout="constrained")
    ax = fig.subplots()
    for y, (arm, strategy) in enumerate(pairs):
        runs = table[(table.arm == arm) & (table.strategy == strategy) & (table.gait == "turn")]
        ax.plot(runs[runs.stable].cmd_wz, np.full(int(runs.stable.sum()), y), ".", color="C0")
        ax.plot(runs[~runs.stable].cmd_wz, np.full(int((~runs.stable).sum()), y), "x", color="C3", ms=8)
        mine = transitions[(transitions.arm == arm) & (transitions.strategy == strategy)]
        low, high = mine.turn_range_wz_min.iloc[0], mine.turn_range_wz_max.iloc[0]
        if math.isfinite(low):
            ax.hlines(y, low, high, color="C0", lw=6, alpha=0.35)
    ax.set_yticks(range(len(pairs)), [f"{s} [{arm}]" for arm, s in pairs])
    ax.invert_yaxis()
    speed = table[table.gait == "turn"].cmd_vx
    at = f" at {speed.iloc[0]:g} m/s" if len(speed) and speed.nunique() == 1 else ""
    ax.set_xlabel("commanded yaw rate (rad/s)")
    ax.set_title(f"stable turning range{at} (bar: contiguous around 0; x: an unstable run)")
    return fig


def write_sweep_outputs(out: Path, new_rows: pd.DataFrame) -> pd.DataFrame:
    """Merge into out/cot.csv and redraw the figures and transitions from the whole table."""
    cot_path = out / "cot.csv"
    numeric = {column: [""] for column in ("cot", "cot_legs", "mean_vx", "mean_wz")}
    old = pd.read_csv(cot_path, keep_default_na=False, na_values=numeric) if cot_path.exists() else None
    if old is not None:
        old["stable"] = old["stable"].astype(str).str.lower().isin(["true", "1"])
    table = merge_tables(old, new_rows)
    transitions = transitions_table(table)
    write_atomic(cot_path, lambda p: table.to_csv(p, index=False))
    write_atomic(out / "transitions.csv", lambda p: transitions.to_csv(p, index=False))
    figures = {
        name: cot_figure(table, transitions, column)
        for column, name in (("cot", "cot.png"), ("cot_legs", "cot_legs.png"))
    }
    if (table.gait == "turn").any():
        figures["turn_range.png"] = turn_range_figure(table, transitions)
    for name, figure in figures.items():
        write_atomic(out / name, partial(figure.savefig, dpi=120, format="png"))
    return table


def run_sweep(
    gait: str,
    strategy: str,
    out: Path,
    vx: str | None = None,
    wz: str | None = None,
    duration: float = 10.0,
    scheduler: str | None = None,
    workers: int | None = None,
    arm: str = DEFAULT_ARM,
    timing: str | None = None,
) -> BatchReport:
    """Validate everything, simulate what is not cached, then write the outputs."""
    if gait not in SWEEP_GAITS:
        raise SpineStudyError(f"unknown sweep gait {gait!r}; valid gaits: {', '.join(SWEEP_GAITS)}")
    default_vx, default_wz = DEFAULT_GRIDS[gait]
    configs = sweep_configs(
        gait,
        strategies_for(strategy),
        parse_range(vx or default_vx, "--vx"),
        parse_range(wz or default_wz, "--wz"),
        duration,
        arm,
        timing,
    )
    out = Path(out)
    check_workers(workers)
    check_output_dir(out)
    report = run_batch(configs, out / "runs", scheduler=scheduler, workers=workers, desc=f"sweep {gait}")
    out.mkdir(parents=True, exist_ok=True)
    write_sweep_outputs(out, cot_table(report))
    return report
