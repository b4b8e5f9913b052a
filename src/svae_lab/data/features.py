"""Preprocessing (docs/concepts.md#the-task): run logs → the model inputs x_h, x_l.

- x_h: ranges clipped at the robot's clip distance and divided by it, (T, H) in [0, 1]
  (no return, +inf, becomes 1: nothing within the clip distance);
- x_l: the wheel speeds as measured and one feature per angular sector of the robot config,
  (T, 2 + S), in one of two readings (`data.sector_features`):
  - `mean` (the paper's text, eq. 6): [v_left, v_right, d̄_1 … d̄_S], the mean of x_h over each
    sector (inclusive bounds);
  - `authors_flags` (the authors' published code, `custom_dataset.py` `detect_obstacles`):
    [f_1 … f_S, v_left, v_right], 25 cm clearance flags: ranges clipped at 250 mm and divided by
    it over the sector's beams (half-open, [lo, hi): TerraSentia's 420:480 … 600:660), averaged
    and truncated to an integer, so a flag is 1 only when nothing in the sector is within 25 cm
    (no return, +inf, counts as clear).
  A LiDAR-only robot (`ros.wheel_topic: null`) has no wheel speeds: its x_l is the sector
  features alone, (T, S), in either reading.
  Its standardisation uses training-set statistics only
  (`svae_lab.core.feature_layout.FeatureStats`), which are saved with every model;
  `data.standardize_x_l=false` keeps it as read (identity statistics), as the authors' code does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from svae_lab.core.config_error import ConfigError
from svae_lab.core.feature_layout import SECTOR_FEATURES, SPEEDS, authors_sector_beams

if TYPE_CHECKING:
    from svae_lab.core.robot import RobotConfig
    from svae_lab.data.schema import RunLog

CLEARANCE_M = 0.25  # the authors' clearance test: 250 mm

SECTORS = slice(len(SPEEDS), None)
"""The columns of x_l after the speeds in the `mean` reading (`sector_columns` for either)."""


def scan_features(ranges: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """(T, H) ranges in metres → (T, H) float32 x_h in [0, 1]."""
    clip = np.float32(robot.clip_m)
    return (np.minimum(ranges, clip) / clip).astype(np.float32, copy=False)


def sector_means(x_h: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """(T, H) normalised scans → (T, S) mean of each sector of the robot config."""
    return np.stack([x_h[:, beams].mean(axis=1) for beams in robot.sector_beam_slices], axis=1)


def authors_clearance_flags(ranges: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """(T, H) ranges in metres → (T, S) int flags: 1 when no beam of the sector is within 25 cm."""
    local = np.minimum(np.asarray(ranges, dtype=np.float64), CLEARANCE_M) / CLEARANCE_M
    means = np.stack([local[:, beams].mean(axis=1) for beams in authors_sector_beams(robot)], 1)
    return means.astype(np.int64)  # truncation, as their int array's assignment does


def sector_columns(robot: RobotConfig, sector_features: str = "mean") -> slice:
    """Where the sector features sit in x_l (the augmentation's noise applies to them)."""
    n_sectors = len(robot.sectors_deg)
    first = 0 if sector_features == "authors_flags" else 2 * robot.has_wheel_speeds
    return slice(first, first + n_sectors)


def check_sector_features(sector_features: str) -> None:
    if sector_features not in SECTOR_FEATURES:
        raise ConfigError(
            f"data.sector_features: must be one of {list(SECTOR_FEATURES)}, got {sector_features!r}"
        )


def low_dim_features(
    run: RunLog, x_h: np.ndarray, robot: RobotConfig, sector_features: str = "mean"
) -> np.ndarray:
    """(T, 2 + S) float32 x_l (not yet standardised), in the reading `sector_features`; (T, S)
    for a robot without wheel speeds."""
    check_sector_features(sector_features)
    speeds = np.stack([run.v_left, run.v_right], axis=1)
    if not robot.has_wheel_speeds:
        speeds = speeds[:, :0]  # (T, 0)
    if sector_features == "authors_flags":
        parts = [authors_clearance_flags(run.ranges, robot), speeds]
    else:
        parts = [speeds, sector_means(x_h, robot)]
    return np.concatenate(parts, axis=1).astype(np.float32)


def run_features(
    run: RunLog, robot: RobotConfig, sector_features: str = "mean"
) -> tuple[np.ndarray, np.ndarray]:
    """One run → (x_h (T, H), x_l (T, 2 + S)), both unstandardised."""
    x_h = scan_features(run.ranges, robot)
    return x_h, low_dim_features(run, x_h, robot, sector_features)
