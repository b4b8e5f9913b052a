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
  Its standardisation uses training-set statistics only (`FeatureStats`), which are saved with
  every model; `data.standardize_x_l=false` keeps it as read (identity statistics), as the
  authors' code does.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from svae_lab.config_error import ConfigError

if TYPE_CHECKING:  # numpy only at import: the bundle reader on the robot uses this module
    from svae_lab.data.schema import RunLog
    from svae_lab.robot import RobotConfig

SECTOR_FEATURES = ("mean", "authors_flags")
CLEARANCE_M = 0.25  # the authors' clearance test: 250 mm

SPEEDS = ("v_left", "v_right")
"""The first columns of x_l: the wheel speeds, as measured."""
SECTORS = slice(len(SPEEDS), None)
"""The columns of x_l after the speeds in the `mean` reading (`sector_columns` for either)."""


def x_l_names(robot: RobotConfig, sector_features: str = "mean") -> list[str]:
    """The names of the L columns of x_l in order: `v_left`, `v_right`, `sector_mean[lo,hi]deg`…
    (`authors_flags`: `clear_25cm[lo,hi)deg`…, then the speeds)."""
    speeds = list(SPEEDS) if robot.has_wheel_speeds else []
    if sector_features == "authors_flags":
        return [*(f"clear_25cm[{lo:g},{hi:g})deg" for lo, hi in robot.sectors_deg), *speeds]
    sectors = [f"sector_mean[{lo:g},{hi:g}]deg" for lo, hi in robot.sectors_deg]
    return [*speeds, *sectors]


def scan_features(ranges: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """(T, H) ranges in metres → (T, H) float32 x_h in [0, 1]."""
    clip = np.float32(robot.clip_m)
    return (np.minimum(ranges, clip) / clip).astype(np.float32, copy=False)


def sector_means(x_h: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """(T, H) normalised scans → (T, S) mean of each sector of the robot config."""
    return np.stack([x_h[:, beams].mean(axis=1) for beams in robot.sector_beam_slices], axis=1)


def authors_sector_beams(robot: RobotConfig) -> list[slice]:
    """The beams of each sector as the authors index them: half-open [lo, hi) in angle."""
    angles = robot.lidar.angle_min_deg + np.arange(robot.n_beams) * robot.lidar.angle_increment_deg
    slices = []
    for lo, hi in robot.sectors_deg:
        inside = np.flatnonzero((angles >= lo - 1e-9) & (angles < hi - 1e-9))
        slices.append(slice(int(inside[0]), int(inside[-1]) + 1))
    return slices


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


def robot_sector_beams(robot: RobotConfig, sector_features: str = "mean") -> list[tuple[int, int]]:
    """[start, stop) beams of each sector as this reading of x_l indexes them."""
    slices = (
        authors_sector_beams(robot)
        if sector_features == "authors_flags"
        else robot.sector_beam_slices
    )
    return [(part.start, part.stop) for part in slices]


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

    @classmethod
    def identity(cls, x_l: np.ndarray) -> FeatureStats:
        """Statistics that leave (N, L) x_l as it is (`data.standardize_x_l=false`)."""
        return cls(mean=[0.0] * x_l.shape[1], std=[1.0] * x_l.shape[1])

    def apply(self, x_l: np.ndarray) -> np.ndarray:
        mean = np.asarray(self.mean, dtype=np.float32)
        std = np.asarray(self.std, dtype=np.float32)
        return ((x_l - mean) / std).astype(np.float32)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> FeatureStats:
        return cls(**json.loads(Path(path).read_text()))
