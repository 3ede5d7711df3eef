"""`spinestudy simulate`: one run of the simulation, written as a run directory."""

from __future__ import annotations

from pathlib import Path

import click

from sim.footfall import save_footfall_plots
from sim.run import PASSIVE_GAITS, RunConfig, default_command, simulate
from sim.strategies import strategy_params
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
@click.option("--compat", default="none", show_default=True, help="Comparison arm: none, or original (the original study's biases).")
@click.option(
    "--strategy-params", "params_file", type=click.Path(path_type=Path), default=None,
    help="A strategies.toml-format file; its table for this strategy and gait replaces the shipped one.",
)  # fmt: skip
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
    compat: str,
    params_file: Path | None,
) -> None:
    """Simulate one run in DART and write OUT/meta.json and OUT/timeseries.csv (docs/run-log.md)."""
    default_vx, default_wz = default_command(gait)
    config = RunConfig.create(
        gait=gait,
        strategy=strategy,
        cmd_vx=default_vx if cmd_vx is None else cmd_vx,
        cmd_wz=default_wz if cmd_wz is None else cmd_wz,
        duration=duration,
        seed=seed,
        compat=compat,
        timing=timing,
        strategy_params=None if params_file is None or gait in PASSIVE_GAITS else strategy_params(strategy, gait, params_file),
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
