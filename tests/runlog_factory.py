"""Small hand-made run logs for tests that must not depend on the simulator."""

from __future__ import annotations

import numpy as np

from svae_lab.core.robot import RobotConfig
from svae_lab.data.runlog import DatasetInfo, RunLog, write_dataset


def make_run(robot: RobotConfig, run_id: str, n_steps: int, seed: int) -> RunLog:
    """A run whose every class occurs in one contiguous block, with class-dependent ranges."""
    rng = np.random.default_rng(seed)
    label = np.zeros(n_steps, dtype=np.int8)
    block = max(2, n_steps // (2 * robot.n_classes))
    for c in range(1, robot.n_classes):
        start = c * 2 * block - block
        label[start : start + block] = c
    ranges = rng.uniform(0.3, 3.0, size=(n_steps, robot.n_beams)).astype(np.float32)
    ranges -= 0.05 * label[:, None]
    ranges[rng.random(ranges.shape) < 0.01] = np.inf
    speed = np.where(label == 0, 0.3, 0.05).astype(np.float32)
    return RunLog(
        run_id=run_id,
        t=np.arange(n_steps) / robot.system_rate_hz,
        ranges=ranges,
        v_left=speed + rng.normal(0, 0.01, n_steps).astype(np.float32),
        v_right=speed + rng.normal(0, 0.01, n_steps).astype(np.float32),
        label=label,
        reset=np.zeros(n_steps, dtype=bool),
    )


def make_dataset(root, robot: RobotConfig, n_runs: int = 8, n_steps: int = 60):
    runs = [make_run(robot, f"run_{i:03d}", n_steps + 7 * i, seed=i) for i in range(n_runs)]
    write_dataset(root, DatasetInfo.for_robot(robot, source={"factory": "tests"}), runs)
    return root, runs
