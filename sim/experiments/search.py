"""Parameter search over a strategy family, scored by the paper's cost function.

`spinestudy search --strategy stiffness|foot|time --gait walk|trot|turn --method optuna|grid ...`
searches the family's parameters (the front pitch and yaw joints; the rear ones follow by the
family's mirror rules) at the gait's filmed command. `--method optuna` samples the paper's ranges
continuously with Optuna's TPE; `--method grid` walks the paper's grid. Both go through
`sim.experiments.optimiser`: trials on Dask, the study in an Optuna storage (resumable), runs cached by digest.
This module holds the grids, the search space, the seeds and the scoring. Docs: docs/search.md.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field, model_validator

from sim.control.strategies import JOINT_KEYS, STRATEGIES, parse_gait_params, strategy_params
from sim.defaults import SEARCH_DURATION_S
from sim.runs.run import RunConfig, simulate, spine_replay
from sim.runs.runlog import read_run
from sim.runs.search_cost import SEARCH_FILE, CostTerms, CostWeights, cost_terms, replay_spine_targets
from spinestudy.config import ConfigModel, Float, Str, parse_config
from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import read_toml

ORIGINAL_STRATEGY_FILE = Path(__file__).parents[1] / "config" / "original-strategies.toml"
UNSTABLE_COST = 1000.0  # what an unstable trial reports to the sampler: worse than any run that counts
SEARCH_GAITS = ("walk", "trot", "turn")
# the study's filmed commands (the original study's): the search tunes each gait where it is shown
SEARCH_COMMANDS = {"walk": (0.3, 0.0), "trot": (0.6, 0.0), "turn": (0.3, -0.5)}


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
                front_pitch, front_yaw = dict(zip(pitch_keys, p, strict=True)), dict(zip(yaw_keys, y, strict=True))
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


Values = Annotated[tuple[Float, ...], Field(min_length=1)]


class MirrorRule(ConfigModel):
    """How a rear joint's value follows the front one's: value * scale + add."""

    add: Float = 0.0
    scale: Float = 1.0


class RearRules(ConfigModel):
    pitch: dict[Str, MirrorRule] = Field(default_factory=dict)
    yaw: dict[Str, MirrorRule] = Field(default_factory=dict)


class GridSection(ConfigModel):
    """One family's section of search.toml."""

    strategy: Str
    pitch: dict[Str, Values]  # field -> values tried for the front pitch joint
    yaw: dict[Str, Values]
    rear: RearRules = RearRules()
    weights: CostWeights

    @model_validator(mode="after")
    def _fields_of_the_strategy(self) -> GridSection:
        joint_params = STRATEGIES[self.strategy].Joint if self.strategy in STRATEGIES else None
        if joint_params is None:
            raise ValueError(f"strategy must name a strategy with parameters, got {self.strategy!r}")
        names = list(joint_params.model_fields)
        for joint, table in (("pitch", self.pitch), ("yaw", self.yaw)):
            if sorted(table) != sorted(names):
                raise ValueError(f"{joint} must list values for exactly {', '.join(names)}")
            unknown = sorted(set(getattr(self.rear, joint)) - set(names))
            if unknown:
                raise ValueError(f"rear.{joint} names {', '.join(unknown)}, not one of {', '.join(names)}")
        return self


def load_grid(family: str, path: Path | None = None) -> SearchGrid:
    """One family's grid and weights, validated against the strategy's parameter fields."""
    path = Path(path) if path is not None else SEARCH_FILE
    raw = read_toml(path, "grid file")
    if family not in raw:
        raise SpineStudyError(f"grid file {path} has no [{family}] section; it has: {', '.join(raw) or 'none'}")
    where = f"{path}: [{family}]"
    section = parse_config(raw[family], GridSection, where)
    rules = {
        joint: {name: {"add": rule.add, "scale": rule.scale} for name, rule in getattr(section.rear, joint).items()}
        for joint in ("pitch", "yaw")
    }
    grid = SearchGrid(
        family,
        section.strategy,
        {name: list(values) for name, values in section.pitch.items()},
        {name: list(values) for name, values in section.yaw.items()},
        rules,
        section.weights,
    )
    parse_gait_params(section.strategy, grid.candidates()[0], where)  # the mirrored values must be valid too
    return grid


def search_config(
    grid: SearchGrid,
    gait: str,
    table: dict[str, dict[str, float]],
    arm: str = "none",
    duration: float = SEARCH_DURATION_S,
) -> RunConfig:
    """The run that scores one parameter table: the gait's filmed command, `duration` seconds from standing."""
    if gait not in SEARCH_GAITS:
        raise SpineStudyError(f"unknown search gait {gait!r}; valid gaits: {', '.join(SEARCH_GAITS)}")
    vx, wz = SEARCH_COMMANDS[gait]
    return RunConfig.create(
        gait=gait, strategy=grid.strategy, cmd_vx=vx, cmd_wz=wz, duration=duration, strategy_params=table, arm=arm
    )


@dataclass(frozen=True)
class Dimension:
    """One searched parameter of the front joints: a continuous range spanning the paper's grid values."""

    joint: str  # "pitch" | "yaw"
    field: str
    low: float
    high: float
    log: bool

    @property
    def name(self) -> str:
        return f"{self.joint}.{self.field}"


def search_space(grid: SearchGrid) -> tuple[list[Dimension], dict[str, float]]:
    """The continuous ranges the optimiser samples, and the fields the paper's grid holds fixed.

    Each range spans the grid's values; a phase whose grid steps evenly round the circle is the
    whole circle [0, 360); a range spanning a factor of 4 or more is sampled on a log scale.
    """
    dims, fixed = [], {}
    for joint, table in (("pitch", grid.pitch), ("yaw", grid.yaw)):
        for field, values in table.items():
            low, high = min(values), max(values)
            if low == high:
                fixed[f"{joint}.{field}"] = low
                continue
            steps = np.diff(sorted(values))
            if (
                field.endswith("_deg")
                and "phase" in field
                and len(values) >= 3
                and np.allclose(steps, 360.0 / len(values))
            ):
                low, high = 0.0, 360.0
            dims.append(Dimension(joint, field, low, high, log=low > 0 and high / low >= 4.0))
    return dims, fixed


def table_from_params(
    grid: SearchGrid, params: dict[str, float], fixed: dict[str, float]
) -> dict[str, dict[str, float]]:
    """The strategy table of one point: its front values, the rear ones by the family's mirror rules."""
    values = {**fixed, **params}
    front_pitch = {field: float(values[f"pitch.{field}"]) for field in grid.pitch}
    front_yaw = {field: float(values[f"yaw.{field}"]) for field in grid.yaw}
    return {
        "front_pitch": front_pitch,
        "front_yaw": front_yaw,
        "rear_pitch": _mirror(front_pitch, grid.rear["pitch"]),
        "rear_yaw": _mirror(front_yaw, grid.rear["yaw"]),
    }


def params_of_table(grid: SearchGrid, table: dict[str, dict[str, Any]], dims: list[Dimension]) -> dict[str, float]:
    """The searched front values of a full table (a seed), clipped into their ranges (phases mod 360)."""
    params = {}
    for dim in dims:
        value = float(table[f"front_{dim.joint}"][dim.field])
        if dim.high == 360.0 and dim.low == 0.0:
            value %= 360.0
        params[dim.name] = min(max(value, dim.low), dim.high)
    return params


def seed_tables(grid: SearchGrid, gait: str) -> list[tuple[str, dict[str, dict[str, Any]]]]:
    """(label, table) of the original's published parameters and the currently shipped ones, in that
    order, without repeats: every search evaluates them first."""
    seeds = [("original", strategy_params(grid.strategy, gait, ORIGINAL_STRATEGY_FILE))]
    shipped = strategy_params(grid.strategy, gait)
    if shipped != seeds[0][1]:
        seeds.append(("shipped", shipped))
    return seeds


def score_run(run_dir: Path, config: RunConfig, weights: CostWeights) -> dict[str, Any]:
    """The paper's cost of a finished run and its terms; an unstable run has no cost, only its reason."""
    run = read_run(run_dir)
    if not run.meta.stable:
        return {"cost": None, "unstable_reason": run.meta.unstable_reason, "unstable_detail": run.meta.unstable_detail}
    terms = cost_terms(run.timeseries, replay_spine_targets(run.timeseries, *spine_replay(config)))
    return {
        "cost": terms.weighted(weights),
        "unstable_reason": None,
        **{f.name: getattr(terms, f.name) for f in fields(CostTerms)},
    }


def evaluate(config: RunConfig, run_dir: Path, weights: CostWeights) -> dict[str, Any]:
    """Worker task of a search: simulate (unless the run is cached) and score; errors come back as text."""
    try:
        if not (run_dir / "meta.json").is_file():
            simulate(config, run_dir)
        return score_run(run_dir, config, weights)
    except Exception as err:  # a trial must not take the search down
        return {"cost": None, "unstable_reason": "failed", "unstable_detail": f"{type(err).__name__}: {err}"}


def candidate_toml(strategy: str, gait: str, params: dict[str, dict[str, float]], note: str) -> str:
    """A strategy file holding one candidate: load it with load_strategy(strategy, gait, path)."""
    lines = [f"# {line}" for line in note.splitlines()] + [f"[{strategy}.{gait}]"]
    for joint in JOINT_KEYS:
        fields_text = ", ".join(f"{k} = {v!r}" for k, v in params[joint].items())
        lines.append(f"{joint} = {{ {fields_text} }}")
    return "\n".join(lines) + "\n"
