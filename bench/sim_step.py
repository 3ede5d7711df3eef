"""Physics-only DART steps per second, and the real-time factor of the 10 s stand run.

Usage: .venv/bin/python bench/sim_step.py
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

from sim.control.model import load_robot
from sim.physics.world import DT_SIM, World
from sim.runs.run import RunConfig, simulate, start_height

PHYSICS_STEPS = 4000


def physics_steps_per_second() -> float:
    """The robot standing on its feet with constant torques: contacts active, no controller."""
    model = load_robot()
    world = World(model, [0.0, 0.0, start_height(model)], model.standing_pose())
    world.apply(np.zeros(16))
    world.step(200)  # land first, so the timed steps include foot contacts
    started = time.perf_counter()
    world.step(PHYSICS_STEPS)
    return PHYSICS_STEPS / (time.perf_counter() - started)


def main() -> None:
    rate = physics_steps_per_second()
    print(f"physics only: {rate:,.0f} steps/s ({rate * DT_SIM:.1f}x real time)")
    with tempfile.TemporaryDirectory() as tmp:
        simulate(RunConfig.create(gait="stand", duration=10.0), Path(tmp) / "stand")
        info = json.loads((Path(tmp) / "stand" / "meta.json").read_text())
    print(
        f"stand 10 s (200 Hz control): wall {info['wall_time_s']:.2f} s, "
        f"real-time factor {info['real_time_factor']:.2f}"
    )


if __name__ == "__main__":
    main()
