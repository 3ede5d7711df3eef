"""Grid search over a strategy family's parameters, scored by the paper's cost function.

`spinestudy search --strategy stiffness|foot|time --gait walk|trot|turn ...` expands
the grid of `sim/config/search.toml` (or `--grid FILE`), simulates every candidate
through `sim.batch` (Dask, the same digest cache as sweeps), drops the runs that fell,
scores the rest with `sim.cost` and writes into `--out`:
  candidates.csv        ranked, one column per parameter and per cost term
  candidate-NN.toml     the top K, each a strategy file `load_strategy` reads
Grids, terms and weights: docs/search.md.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import click
import numpy as np
import pandas as pd

from sim.batch import BatchReport, RunOutcome, check_output_dir, check_workers, run_batch
from sim.cost import CostTerms, CostWeights, cost_terms
from sim.locomotion import build_locomotion
from sim.model import LEGS, load_robot
from sim.rotation import rpy_to_matrix
from sim.run import RunConfig
from sim.runlog import read_run
from sim.state import RobotState
from sim.strategies import JOINT_KEYS, STRATEGIES, build_strategy, parse_gait_params
from spinestudy.errors import SpineStudyError
from spinestudy.files import write_atomic
from spinestudy.tomlfile import read_toml

SEARCH_FILE = Path(__file__).parent / "config" / "search.toml"
SEARCH_GAITS = ("walk", "trot", "turn")
# the study's filmed commands (fact sheet §8): the search tunes each gait where it is shown
SEARCH_COMMANDS = {"walk": (0.3, 0.0), "trot": (0.6, 0.0), "turn": (0.3, -0.5)}
SEARCH_DURATION_S = 10.0


@dataclass(frozen=True)
class SearchGrid:
    family: str  # "stiffness" | "foot" | "time"
    strategy: str  # the strategy the candidates run as
    pitch: dict[str, list[float]]  # values tried for the front pitch joint, per field
    yaw: dict[str, list[float]]
    rear: dict[str, dict[str, dict[str, float]]]  # "pitch"/"yaw" -> field -> {"add": x} or {"scale": k}
    weights: CostWeights

    def size(self) -> int:
        return math.prod(len(v) for v in self.pitch.values()) * math.prod(len(v) for v in self.yaw.values())

    def candidates(self) -> list[dict[str, dict[str, float]]]:
        """Every grid point as a strategy gait table (front values, rear derived)."""
        pitch_keys, yaw_keys = list(self.pitch), list(self.yaw)
        out = []
        for p in itertools.product(*self.pitch.values()):
            for y in itertools.product(*self.yaw.values()):
                front_pitch, front_yaw = dict(zip(pitch_keys, p)), dict(zip(yaw_keys, y))
                out.append(
                    {
                        "front_pitch": front_pitch,
                        "front_yaw": front_yaw,
                        "rear_pitch": _mirror(front_pitch, self.rear["pitch"]),
                        "rear_yaw": _mirror(front_yaw, self.rear["yaw"]),
                    }
                )
        return out


def _mirror(front: dict[str, float], rules: dict[str, dict[str, float]]) -> dict[str, float]:
    rear = dict(front)
    for name, rule in rules.items():
        rear[name] = front[name] * rule.get("scale", 1.0) + rule.get("add", 0.0)
    return rear


def _numbers(values: Any, where: str) -> list[float]:
    if not isinstance(values, list) or not values:
        raise SpineStudyError(f"{where} must be a non-empty list of numbers")
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise SpineStudyError(f"{where} must hold finite numbers, got {v!r}")
    return [float(v) for v in values]


def load_grid(family: str, path: Path | None = None) -> SearchGrid:
    """One family's grid and weights, validated against the strategy's parameter fields."""
    path = Path(path) if path is not None else SEARCH_FILE
    raw = read_toml(path, "grid file")
    if family not in raw:
        raise SpineStudyError(f"grid file {path} has no [{family}] section; it has: {', '.join(raw) or 'none'}")
    section = raw[family]
    where = f"{path}: [{family}]"
    strategy = section.get("strategy")
    if strategy not in STRATEGIES or STRATEGIES[strategy].Joint is None:
        raise SpineStudyError(f"{where}.strategy must name a strategy with parameters, got {strategy!r}")
    names = [f.name for f in fields(STRATEGIES[strategy].Joint)]
    grids = {}
    for joint in ("pitch", "yaw"):
        table = section.get(joint)
        if not isinstance(table, dict) or sorted(table) != sorted(names):
            raise SpineStudyError(f"{where}.{joint} must list values for exactly {', '.join(names)}")
        grids[joint] = {n: _numbers(table[n], f"{where}.{joint}.{n}") for n in names}
    rear = section.get("rear", {})
    if not isinstance(rear, dict) or not set(rear) <= {"pitch", "yaw"}:
        raise SpineStudyError(f"{where}.rear must be a table with pitch and/or yaw rules")
    rules: dict[str, dict[str, dict[str, float]]] = {}
    for joint in ("pitch", "yaw"):
        rules[joint] = {}
        for name, rule in rear.get(joint, {}).items():
            if name not in names or not isinstance(rule, dict) or not set(rule) <= {"add", "scale"} or not rule:
                raise SpineStudyError(f"{where}.rear.{joint}.{name} must be {{ add = x }} or {{ scale = k }} on one of {', '.join(names)}")
            rules[joint][name] = {k: _numbers([v], f"{where}.rear.{joint}.{name}.{k}")[0] for k, v in rule.items()}
    weights_raw = section.get("weights", {})
    weight_names = [f.name for f in fields(CostWeights)]
    if not isinstance(weights_raw, dict) or sorted(weights_raw) != sorted(weight_names):
        raise SpineStudyError(f"{where}.weights must give exactly {', '.join(weight_names)}")
    weights = CostWeights(**{n: _numbers([weights_raw[n]], f"{where}.weights.{n}")[0] for n in weight_names})
    grid = SearchGrid(family, strategy, grids["pitch"], grids["yaw"], rules, weights)
    parse_gait_params(strategy, grid.candidates()[0], where)  # the mirrored values must be valid too
    return grid


def candidate_configs(grid: SearchGrid, gait: str) -> list[RunConfig]:
    if gait not in SEARCH_GAITS:
        raise SpineStudyError(f"unknown search gait {gait!r}; valid gaits: {', '.join(SEARCH_GAITS)}")
    vx, wz = SEARCH_COMMANDS[gait]
    return [
        RunConfig.create(
            gait=gait, strategy=grid.strategy, cmd_vx=vx, cmd_wz=wz, duration=SEARCH_DURATION_S, strategy_params=table
        )
        for table in grid.candidates()
    ]


def replay_spine_targets(log: pd.DataFrame, config: RunConfig) -> np.ndarray:
    """θ_d (n, 4) the strategy commanded at each logged step, recomputed from the logged state.

    The run log does not record spine targets, but every strategy is a pure function of
    the phase and the feet, so replaying it on the logged rows gives them exactly.
    """
    strategy = build_strategy(config.strategy, config.strategy_params, config.compat)
    model = load_robot()
    neutral = build_locomotion(model, config.gait, config.cmd_vx, config.cmd_wz, strategy, config.params).neutral_feet
    targets = np.zeros((len(log), 4))
    foot_cols = [f"foot_{leg}_{a}" for leg in LEGS for a in "xyz"]
    base = log[["base_x", "base_y", "base_z"]].to_numpy(float)
    feet_world = log[foot_cols].to_numpy(float).reshape(len(log), 4, 3)
    rpy = log[["base_roll", "base_pitch", "base_yaw"]].to_numpy(float)
    for i in range(len(log)):
        R = rpy_to_matrix(*rpy[i])
        state = RobotState(
            t=float(log["t"].iat[i]), base_pos=base[i], base_rot=R, base_vel=np.zeros(3), base_omega=np.zeros(3),
            q=np.zeros(16), dq=np.zeros(16), contacts=np.zeros(4, bool), grf=np.zeros((4, 3)), foot_pos=feet_world[i],
        )
        targets[i] = strategy.command(float(log["phase"].iat[i]), state, state.feet_in_base(), neutral).target
    return targets


def score(outcome: RunOutcome, weights: CostWeights) -> dict[str, float] | None:
    """Cost terms and total of a stable run; None for a run that fell or failed."""
    if outcome.meta is None or not outcome.meta.get("stable", False):
        return None
    log = read_run(outcome.run_dir).timeseries
    terms = cost_terms(log, replay_spine_targets(log, outcome.config))
    row = {f.name: getattr(terms, f.name) for f in fields(CostTerms)}
    row["cost"] = terms.weighted(weights)
    return row


def candidates_table(report: BatchReport, weights: CostWeights) -> pd.DataFrame:
    """Stable candidates ranked by cost, with every parameter and cost term as a column."""
    rows = []
    for outcome in report.outcomes:
        scored = score(outcome, weights)
        if scored is None:
            continue
        params = {f"{j}.{k}": v for j, table in outcome.config.strategy_params.items() for k, v in table.items()}
        rows.append({"cost": scored.pop("cost"), **scored, **params, "run_dir": str(outcome.run_dir)})
    table = pd.DataFrame(rows)
    if table.empty:
        return table
    table = table.sort_values("cost", kind="stable").reset_index(drop=True)
    table.insert(0, "rank", np.arange(1, len(table) + 1))
    return table


def candidate_toml(strategy: str, gait: str, params: dict[str, dict[str, float]], note: str) -> str:
    """A strategy file holding one candidate: load it with load_strategy(strategy, gait, path)."""
    lines = [f"# {line}" for line in note.splitlines()] + [f"[{strategy}.{gait}]"]
    for joint in JOINT_KEYS:
        fields_text = ", ".join(f"{k} = {v!r}" for k, v in params[joint].items())
        lines.append(f"{joint} = {{ {fields_text} }}")
    return "\n".join(lines) + "\n"


def run_search(
    family: str,
    gait: str,
    out: Path,
    grid_file: Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    top: int = 5,
    command: str = "",
) -> tuple[BatchReport, pd.DataFrame]:
    if top < 1:
        raise SpineStudyError(f"--top must be at least 1, got {top}")
    grid = load_grid(family, grid_file)
    configs = candidate_configs(grid, gait)
    out = Path(out)
    check_workers(workers)
    check_output_dir(out)
    report = run_batch(configs, out / "runs", scheduler=scheduler, workers=workers, desc=f"search {family} {gait}")
    out.mkdir(parents=True, exist_ok=True)
    table = candidates_table(report, grid.weights)
    write_atomic(out / "candidates.csv", lambda p: table.to_csv(p, index=False))
    by_dir = {str(o.run_dir): o for o in report.outcomes}
    for rank, row in table.head(top).iterrows():
        outcome = by_dir[row["run_dir"]]
        note = f"rank {rank + 1} of {len(table)} stable candidates, cost {row['cost']:.4f}\nproduced by: {command}"
        text = candidate_toml(grid.strategy, gait, outcome.config.strategy_params, note)
        write_atomic(out / f"candidate-{rank + 1:02d}.toml", lambda p, t=text: p.write_text(t))
    return report, table


@click.command("search")
@click.option("--strategy", "family", required=True, help="Strategy family: stiffness, foot or time.")
@click.option("--gait", required=True, help="walk, trot or turn.")
@click.option("--grid", "grid_file", type=click.Path(path_type=Path), default=None, help="Grid file (default: the paper's grids).")
@click.option("--out", type=click.Path(path_type=Path), required=True, help="Output directory (runs are cached in OUT/runs).")
@click.option("--scheduler", default=None, help="Address of a running Dask scheduler, e.g. tcp://host:8786.")
@click.option("--workers", type=int, default=None, help="Local workers (default: one per core).")
@click.option("--top", type=int, default=5, show_default=True, help="How many best candidates to write as TOML.")
def search(family: str, gait: str, grid_file: Path | None, out: Path, scheduler: str | None, workers: int | None, top: int) -> None:
    """Grid-search a strategy's parameters with the paper's cost function."""
    grid = [f"--grid {grid_file}"] if grid_file else []
    command = " ".join(["spinestudy search", f"--strategy {family}", f"--gait {gait}", *grid, f"--out {out}", f"--top {top}"])
    report, table = run_search(family, gait, out, grid_file, scheduler, workers, top, command)
    click.echo(report.line(f"search {family} {gait}"))
    click.echo(f"{len(table)} stable candidates ranked in {out / 'candidates.csv'}")
