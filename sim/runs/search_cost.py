"""The parameter-search cost of one run: the paper's eleven weighted terms, from its run log.

cost = Σ W_i · term_i, lower is better. Each term is computed from `timeseries.csv`
columns over the whole run (the paper averages over its 10 s runs). The tracking terms
W1–W4 are the paper's mean of |error| (the norm of each sample's error vector, averaged),
so an oscillation about the command costs as much as an offset. Where the paper and the
original code differ, docs/search.md says which one we follow and why.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import pandas as pd

from sim.control.model import LEGS, SPINE_JOINTS
from sim.control.rotation import log_so3_rows_kernel, rpy_to_matrix
from sim.control.state import RobotState
from sim.control.strategies import Strategy
from sim.runs.footfall import debounce
from sim.runs.stability import commanded_path as stability_commanded_path
from spinestudy.config import ConfigModel, Float, parse_config
from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import read_toml

SEARCH_FILE = Path(__file__).parents[1] / "config" / "search.toml"
# the search family that tunes each strategy; the fixed spine has none
FAMILY_OF = {"stiffness": "stiffness", "foot": "foot", "time-opt": "time", "time-real": "time"}

PEAK_FORCE_SKIP_S = 1.0  # the first second (settling onto the feet) does not count for the peak force


@dataclass(frozen=True)
class CostTerms:
    """Unweighted terms, in the paper's order W1..W11."""

    pos_err: float  # m: mean |p − p_cmd|
    rot_err: float  # rad: mean |log(R_cmdᵀ R)|
    vel_err: float  # m/s: mean |v − R_cmd·v_cmd|
    omega_err: float  # rad/s: mean |ω − ω_cmd|
    touchdown_std: float  # m: Σ_feet ‖std of the touchdown position, base frame‖
    liftoff_std: float  # m: Σ_feet ‖std of the lift-off position, base frame‖
    mean_force: float  # N: Σ_feet mean |f|
    peak_force: float  # N: Σ_feet max |f| after the first second
    spine_err: float  # rad: Σ_joints mean |θ_d − θ|
    spine_range: float  # rad: Σ_joints (max θ − min θ)
    spine_power: float  # W: mean spine electrical + mechanical power

    def weighted(self, weights: CostWeights) -> float:
        return float(sum(getattr(self, f.name) * getattr(weights, f.name) for f in fields(self)))


class CostWeights(ConfigModel):
    """W1..W11, one per CostTerms field (same names): a family's [family.weights] table of search.toml."""

    pos_err: Float
    rot_err: Float
    vel_err: Float
    omega_err: Float
    touchdown_std: Float
    liftoff_std: Float
    mean_force: Float
    peak_force: Float
    spine_err: Float
    spine_range: Float
    spine_power: Float


def family_weights(strategy: str, path: Path = SEARCH_FILE) -> CostWeights | None:
    """The cost weights of a strategy's search family; None for a strategy no search tunes (fixed)."""
    family = FAMILY_OF.get(strategy)
    if family is None:
        return None
    raw = read_toml(path, "grid file")
    if family not in raw or "weights" not in raw[family]:
        raise SpineStudyError(f"grid file {path} has no [{family}.weights] table")
    return parse_config(raw[family]["weights"], CostWeights, f"{path}: [{family}.weights]")


def replay_spine_targets(log: pd.DataFrame, strategy: Strategy, neutral_feet: np.ndarray) -> np.ndarray:
    """θ_d (n, 4) the strategy commanded at each logged step, recomputed from the logged state.

    The run log does not record spine targets, but every strategy is a pure function of
    the phase and the feet, so replaying it on the logged rows gives them exactly.
    """
    targets = np.zeros((len(log), 4))
    foot_cols = [f"foot_{leg}_{a}" for leg in LEGS for a in "xyz"]
    base = log[["base_x", "base_y", "base_z"]].to_numpy(float)
    feet_world = log[foot_cols].to_numpy(float).reshape(len(log), 4, 3)
    rpy = log[["base_roll", "base_pitch", "base_yaw"]].to_numpy(float)
    for i in range(len(log)):
        state = RobotState(
            t=float(log["t"].iat[i]),
            base_pos=base[i],
            base_rot=rpy_to_matrix(*rpy[i]),
            base_vel=np.zeros(3),
            base_omega=np.zeros(3),
            q=np.zeros(16),
            dq=np.zeros(16),
            contacts=np.zeros(4, bool),
            grf=np.zeros((4, 3)),
            foot_pos=feet_world[i],
        )
        targets[i] = strategy.command(float(log["phase"].iat[i]), state, state.feet_in_base(), neutral_feet).target
    return targets


def _mean_abs(vectors: np.ndarray) -> float:
    """The paper's mean of |error|: each sample's error norm, averaged over the samples."""
    return float(np.linalg.norm(vectors, axis=1).mean())


def commanded_path(log: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Commanded xy (n, 2) and heading (n,): the body-frame commands integrated from the first pose
    (the same path the stability check measures the base against)."""
    return stability_commanded_path(
        log["t"].to_numpy(float),
        log[["base_x", "base_y"]].iloc[0].to_numpy(float),
        float(log["base_yaw"].iloc[0]),
        log["cmd_vx"].to_numpy(float),
        log["cmd_wz"].to_numpy(float),
    )


def _rotations(rpy: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for each row of rpy (n, 3): (n, 3, 3), the run log's convention."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy.T), np.sin(rpy.T)
    return np.stack(
        [
            np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], axis=-1),
            np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], axis=-1),
            np.stack([-sp, cp * sr, cp * cr], axis=-1),
        ],
        axis=1,
    )


def _feet_in_base(log: pd.DataFrame, leg: str, rows: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Foot positions (k, 3) in the base frame at the given rows."""
    feet = log[[f"foot_{leg}_{a}" for a in "xyz"]].to_numpy(float)[rows]
    base = log[["base_x", "base_y", "base_z"]].to_numpy(float)[rows]
    in_base: np.ndarray = np.einsum("kji,kj->ki", rotations[rows], feet - base).reshape(-1, 3)
    return in_base


def _event_spread(positions: np.ndarray) -> float:
    return float(np.linalg.norm(positions.std(axis=0))) if len(positions) >= 2 else 0.0


def _force_norm(log: pd.DataFrame, leg: str) -> np.ndarray:
    axes = [f"grf_{leg}_{a}" for a in "xyz" if f"grf_{leg}_{a}" in log]
    norm: np.ndarray = np.linalg.norm(log[axes].to_numpy(float), axis=1)
    return norm


def cost_terms(log: pd.DataFrame, spine_targets: np.ndarray) -> CostTerms:
    """All eleven terms of one run; spine_targets (n, 4) is θ_d per row in SPINE_JOINTS order."""
    xy_cmd, yaw_cmd = commanded_path(log)
    pos = log[["base_x", "base_y", "base_z"]].to_numpy(float)
    pos_error = np.column_stack((pos[:, :2] - xy_cmd, pos[:, 2] - pos[0, 2]))
    rotations = _rotations(log[["base_roll", "base_pitch", "base_yaw"]].to_numpy(float))
    commanded = _rotations(np.column_stack((np.zeros((len(log), 2)), yaw_cmd)))
    rot_error = log_so3_rows_kernel(np.einsum("nji,njk->nik", commanded, rotations))  # log(R_cmdᵀ R), small
    vel = log[["base_vx", "base_vy", "base_vz"]].to_numpy(float)
    vel_error = vel - commanded[:, :, 0] * log["cmd_vx"].to_numpy(float)[:, None]  # v − R_cmd (v_cmd, 0, 0)
    omega_error = log[["base_wx", "base_wy", "base_wz"]].to_numpy(float, copy=True)
    omega_error[:, 2] -= log["cmd_wz"].to_numpy(float)

    touchdown, liftoff = 0.0, 0.0
    for leg in LEGS:
        contact = debounce(log[f"contact_{leg}"].to_numpy(bool), 3).astype(int)
        edges = np.diff(contact)
        touchdown += _event_spread(_feet_in_base(log, leg, np.flatnonzero(edges == 1) + 1, rotations))
        liftoff += _event_spread(_feet_in_base(log, leg, np.flatnonzero(edges == -1), rotations))
    late = log["t"].to_numpy(float) >= PEAK_FORCE_SKIP_S
    forces = [_force_norm(log, leg) for leg in LEGS]
    spine = log[[f"q_{j}" for j in SPINE_JOINTS]].to_numpy(float)
    return CostTerms(
        pos_err=_mean_abs(pos_error),
        rot_err=_mean_abs(rot_error),
        vel_err=_mean_abs(vel_error),
        omega_err=_mean_abs(omega_error),
        touchdown_std=touchdown,
        liftoff_std=liftoff,
        mean_force=float(sum(f.mean() for f in forces)),
        peak_force=float(sum(f[late].max() if late.any() else f.max() for f in forces)),
        spine_err=float(np.abs(spine_targets - spine).mean(axis=0).sum()),
        spine_range=float((spine.max(axis=0) - spine.min(axis=0)).sum()),
        spine_power=float(log["power_spine"].mean()),
    )
