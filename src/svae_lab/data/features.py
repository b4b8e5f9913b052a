"""Preprocessing (DESIGN.md §3): run logs → the model inputs x_h, x_l.

- x_h: ranges clipped at the robot's clip distance and divided by it, (T, H) in [0, 1]
  (no return, +inf, becomes 1: nothing within the clip distance);
- x_l: [v_left, v_right, d̄_1 … d̄_S], the wheel speeds as measured and the mean of x_h over each
  angular sector of the robot config, (T, 2 + S). Its standardisation uses training-set
  statistics only (`FeatureStats`), which are saved with every model.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from svae_lab.data.runlog import RunLog
from svae_lab.robot import RobotConfig

SPEEDS = ("v_left", "v_right")
"""The first columns of x_l: the wheel speeds, as measured."""
SECTORS = slice(len(SPEEDS), None)
"""The columns of x_l after the speeds: one mean of x_h per sector of the robot config."""


def x_l_names(robot: RobotConfig) -> list[str]:
    """The names of the L columns of x_l in order: `v_left`, `v_right`, `sector_mean[lo,hi]deg`…"""
    sectors = [f"sector_mean[{lo:g},{hi:g}]deg" for lo, hi in robot.sectors_deg]
    return [*SPEEDS, *sectors]


def scan_features(ranges: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """(T, H) ranges in metres → (T, H) float32 x_h in [0, 1]."""
    clip = np.float32(robot.clip_m)
    return (np.minimum(ranges, clip) / clip).astype(np.float32, copy=False)


def sector_means(x_h: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """(T, H) normalised scans → (T, S) mean of each sector of the robot config."""
    return np.stack([x_h[:, beams].mean(axis=1) for beams in robot.sector_beam_slices], axis=1)


def low_dim_features(run: RunLog, x_h: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """(T, 2 + S) float32 x_l = [v_left, v_right, sector means] (not yet standardised)."""
    speeds = np.stack([run.v_left, run.v_right], axis=1)
    return np.concatenate([speeds, sector_means(x_h, robot)], axis=1).astype(np.float32)


def run_features(run: RunLog, robot: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """One run → (x_h (T, H), x_l (T, 2 + S)), both unstandardised."""
    x_h = scan_features(run.ranges, robot)
    return x_h, low_dim_features(run, x_h, robot)


@dataclass
class FeatureStats:
    """Standardisation of x_l, fitted on the training set and saved next to each model."""

    mean: list[float]
    std: list[float]

    @classmethod
    def fit(cls, x_l: np.ndarray) -> FeatureStats:
        std = x_l.std(axis=0)
        # A constant feature (e.g. a sector that never sees anything) must not divide by zero.
        std = np.where(std < 1e-6, 1.0, std)
        return cls(mean=x_l.mean(axis=0).tolist(), std=std.tolist())

    def apply(self, x_l: np.ndarray) -> np.ndarray:
        mean = np.asarray(self.mean, dtype=np.float32)
        std = np.asarray(self.std, dtype=np.float32)
        return ((x_l - mean) / std).astype(np.float32)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> FeatureStats:
        return cls(**json.loads(Path(path).read_text()))
