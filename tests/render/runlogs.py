"""Small run logs in the documented schema, written by sim.runs.runlog's own writer."""

from pathlib import Path

import numpy as np
import pandas as pd

from sim.control.model import ACTUATED, load_robot
from sim.runs.runlog import REQUIRED_COLUMNS, RunMeta, staged_run_dir, write_run

STAND_Z = 0.22


def write_run_log(
    run_dir: Path,
    t: np.ndarray,
    base_pos: np.ndarray,
    q: np.ndarray | None = None,
    base_rpy: np.ndarray | None = None,
    gait: str = "stand",
    strategy: str = "fixed",
    **meta_fields: object,
) -> Path:
    n = len(t)
    table = pd.DataFrame(np.zeros((n, len(REQUIRED_COLUMNS))), columns=list(REQUIRED_COLUMNS))
    table["t"] = t
    table[["base_x", "base_y", "base_z"]] = base_pos
    table[["base_roll", "base_pitch", "base_yaw"]] = np.zeros((n, 3)) if base_rpy is None else base_rpy
    q = np.tile(load_robot().standing_pose(), (n, 1)) if q is None else q
    table[[f"q_{joint}" for joint in ACTUATED]] = q
    duration = float(t[-1] - t[0])
    meta = {
        "gait": gait, "strategy": strategy, "cmd_vx": 0.0, "cmd_wz": 0.0, "duration": duration,
        "dt_sim": 0.0025, "dt_control": 0.005, "stable": True, "fall_time": None, "fall_reason": None,
        "steady_start": None, "mean_vx": None, "mean_wz": None, "cot": None, "cot_legs": None,
        "mass": 4.18, "friction": 1.0, "params": {}, "digest": "test", "seed": 0, "version": "test",
        "git_revision": None, "wall_time_s": 0.0, "real_time_factor": 1.0, "rows": n,
    } | meta_fields  # fmt: skip
    with staged_run_dir(run_dir) as staging:
        write_run(staging, RunMeta.from_json(meta, "test run log"), table)
    return run_dir


def walking_log(run_dir: Path, seconds: float, vx: float = 0.3, dt: float = 0.005, **fields: object) -> Path:
    """The standing pose carried forward at vx: enough to film tracking and a moving robot."""
    t = np.arange(0.0, seconds + dt / 2, dt)
    base = np.column_stack([vx * t, np.zeros_like(t), np.full_like(t, STAND_Z)])
    return write_run_log(run_dir, t, base, **fields)
