"""The sim stage's commands: `spinestudy simulate` (one run), `sweep` (CoT over speeds) and `search` (parameters).

The simulator is imported inside each command, so that `--help` answers without loading numba or DART.
"""

from __future__ import annotations

from pathlib import Path

import click

from sim.defaults import ARM_HELP, ARM_OPTION, DEFAULT_ARM, SEARCH_DURATION_S, STRATEGY_NAMES
from sim.experiments.samplers import DEFAULT_SEARCH_METHOD, SEARCH_METHODS
from spinestudy.errors import SpineStudyError


@click.command("simulate")
@click.option("--gait", required=True, help="stand, or a gait of sim/config/gaits.toml (walk, trot, turn).")
@click.option("--strategy", default="fixed", show_default=True, help="Spine strategy (fixed locks the spine).")
@click.option("--vx", "cmd_vx", type=float, help="Forward velocity command, m/s  [default: the gait's, see gaits.toml]")
@click.option("--wz", "cmd_wz", type=float, help="Yaw rate command, rad/s  [default: the gait's, see gaits.toml]")
@click.option("--duration", type=float, default=10.0, show_default=True, help="Simulated time, s.")
@click.option("--seed", type=int, default=0, show_default=True, help="Recorded with the run.")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), required=True, help="Run directory to write.")
@click.option("--plots", is_flag=True, help="Also save the Hildebrand and footfall-consistency plots in OUT.")
@click.option("--timing", default=None, help="Gait timing preset of gaits.toml (trot: original-code, paper-table).")
@click.option("--arm", *ARM_OPTION, default=DEFAULT_ARM, show_default=True, help=ARM_HELP)
@click.option(
    "--strategy-params",
    "params_file",
    type=click.Path(path_type=Path),
    default=None,
    help="A strategies.toml-format file; its table for this strategy and gait replaces the shipped one.",
)
def simulate_command(
    gait: str,
    strategy: str,
    cmd_vx: float | None,
    cmd_wz: float | None,
    duration: float,
    seed: int,
    out_dir: Path,
    plots: bool,
    timing: str | None,
    arm: str,
    params_file: Path | None,
) -> None:
    """Simulate one run in DART and write OUT/meta.json and OUT/timeseries.csv (docs/run-log.md)."""
    from sim.control.strategies import strategy_params
    from sim.plots.hildebrand import save_footfall_plots
    from sim.runs.run import PASSIVE_GAITS, RunConfig, default_command, simulate

    default_vx, default_wz = default_command(gait)
    config = RunConfig.create(
        gait=gait,
        strategy=strategy,
        cmd_vx=default_vx if cmd_vx is None else cmd_vx,
        cmd_wz=default_wz if cmd_wz is None else cmd_wz,
        duration=duration,
        seed=seed,
        arm=arm,
        timing=timing,
        strategy_params=None
        if params_file is None or gait in PASSIVE_GAITS
        else strategy_params(strategy, gait, params_file),
    )
    if plots and gait in PASSIVE_GAITS:
        raise SpineStudyError(f"--plots shows footfalls: give a walking gait, not {gait}")
    summary = simulate(config, out_dir, progress=True, search_cost=True)
    if plots:
        for path in save_footfall_plots(out_dir):
            click.echo(f"wrote {path}")
    if summary.stable:
        verdict = "stable"
    elif summary.fall_time is not None:
        verdict = f"UNSTABLE (fell at {summary.fall_time:.2f} s)"
    else:
        verdict = f"UNSTABLE ({summary.unstable_reason})"
    cot = "" if summary.cot is None else f", CoT {summary.cot:.3f}"
    cot += "" if summary.search_cost is None else f", search cost {summary.search_cost:.4f}"
    click.echo(f"{config.gait}/{config.strategy}: {verdict}{cot} -> {out_dir}")


@click.command("sweep")
@click.option("--gait", required=True, help="walk, trot or turn.")
@click.option("--strategy", default="all", show_default=True, help=f"all or one of {', '.join(STRATEGY_NAMES)}.")
@click.option(
    "--vx",
    default=None,
    help="Forward speeds a:b:step in m/s (default: walk 0.1:1.0:0.05, trot 0.1:1.8:0.05, turn 0.3).",
)
@click.option("--wz", default=None, help="Yaw rates a:b:step in rad/s (default: 0; turn -1.2:1.2:0.1).")
@click.option("--duration", type=float, default=10.0, show_default=True, help="Seconds per run.")
@click.option(
    "--out", type=click.Path(path_type=Path), required=True, help="Output directory (runs are cached in OUT/runs)."
)
@click.option("--scheduler", default=None, help="Address of a running Dask scheduler, e.g. tcp://host:8786.")
@click.option("--workers", type=int, default=None, help="Local workers (default: one per core).")
@click.option("--arm", *ARM_OPTION, default=DEFAULT_ARM, show_default=True, help=ARM_HELP)
@click.option("--timing", default=None, help="Gait timing preset of gaits.toml (trot: original-code, paper-table).")
def sweep_command(
    gait: str,
    strategy: str,
    vx: str | None,
    wz: str | None,
    duration: float,
    out: Path,
    scheduler: str | None,
    workers: int | None,
    arm: str,
    timing: str | None,
) -> None:
    """Sweep speed commands for the spine strategies and plot cost of transport."""
    from sim.experiments.sweep import run_sweep

    report = run_sweep(gait, strategy, out, vx, wz, duration, scheduler, workers, arm, timing)
    click.echo(report.line(f"sweep {gait}"))
    unstable = [(o.config, o.meta) for o in report.outcomes if o.meta is not None and not o.meta.stable]
    for config, meta in unstable:
        click.echo(
            f"  unstable: {config.strategy} {config.cmd_vx:g} m/s {config.cmd_wz:g} rad/s: "
            f"{meta.unstable_reason} ({meta.unstable_detail})"
        )
    turn = ", turn_range.png" if (out / "turn_range.png").exists() else ""
    click.echo(f"wrote {out / 'cot.csv'}, cot.png, cot_legs.png{turn}, transitions.csv")


@click.command("search")
@click.option("--strategy", "family", required=True, help="Strategy family: stiffness, foot or time.")
@click.option("--gait", required=True, help="walk, trot or turn.")
@click.option(
    "--method",
    type=click.Choice(list(SEARCH_METHODS)),
    default=DEFAULT_SEARCH_METHOD,
    show_default=True,
    help="; ".join(f"{name}: {what}" for name, what in SEARCH_METHODS.items()) + ".",
)
@click.option(
    "--trials", type=int, default=None, help="Trials the study should have when done (default: 100; grid: all)."
)
@click.option("--timeout", type=float, default=None, help="Stop starting trials after this many seconds.")
@click.option(
    "--out", type=click.Path(path_type=Path), required=True, help="Output directory (runs cached in OUT/runs)."
)
@click.option(
    "--storage", default=None, help="Optuna storage URL (default: sqlite:///OUT/study.db; postgresql+psycopg://...)."
)
@click.option("--study-name", default=None, help="Study name in the storage (default: FAMILY-GAIT-METHOD-ARM).")
@click.option(
    "--grid", "grid_file", type=click.Path(path_type=Path), default=None, help="Grid file (default: the paper's)."
)
@click.option("--arm", *ARM_OPTION, default=DEFAULT_ARM, show_default=True, help=ARM_HELP)
@click.option("--duration", type=float, default=SEARCH_DURATION_S, show_default=True, help="Seconds per run.")
@click.option("--seed", type=int, default=0, show_default=True, help="Sampler seed.")
@click.option("--scheduler", default=None, help="Address of a running Dask scheduler, e.g. tcp://host:8786.")
@click.option("--workers", type=int, default=None, help="Local workers (default: one per core).")
@click.option("--top", type=int, default=5, show_default=True, help="How many best candidates to write as TOML.")
def search_command(
    family: str,
    gait: str,
    method: str,
    trials: int | None,
    timeout: float | None,
    out: Path,
    storage: str | None,
    study_name: str | None,
    grid_file: Path | None,
    arm: str,
    duration: float,
    seed: int,
    scheduler: str | None,
    workers: int | None,
    top: int,
) -> None:
    """Search a strategy's parameters with the paper's cost function (resumable: rerun the same command)."""
    from sim.experiments.optimiser import SearchSettings, run_search

    parts = ["spinestudy search", f"--strategy {family}", f"--gait {gait}", f"--method {method}"]
    parts += [f"--trials {trials}"] if trials is not None else []
    parts += [f"--grid {grid_file}"] if grid_file else []
    parts += [f"--arm {arm}"] if arm != "none" else []
    parts += [f"--duration {duration:g}"] if duration != SEARCH_DURATION_S else []
    parts += [f"--seed {seed}", f"--out {out}"]
    settings = SearchSettings(
        family=family,
        gait=gait,
        method=method,
        trials=trials,
        timeout_s=timeout,
        out=Path(out),
        storage=storage,
        study_name=study_name,
        grid_file=grid_file,
        arm=arm,
        duration_s=duration,
        seed=seed,
        top=top,
        command=" ".join(parts),
    )
    result = run_search(settings, scheduler=scheduler, workers=workers)
    click.echo(result.summary())
