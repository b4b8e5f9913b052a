"""The layout of the model inputs that a robot config decides: the names of x_l's columns, the
beams of each sector and x_l's standardisation (`FeatureStats`).

    names = x_l_names(robot)                 # ["v_left", "v_right", "sector_mean[lo,hi]deg", …]
    stats = FeatureStats.fit(x_l_train)      # (N, L) training x_l; then stats.apply(x_l)

Numpy only: the training data (`svae_lab.data.features`, which computes x_h and x_l from run logs)
and the bundle on the robot (`svae_lab.deploy`) both read it.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # numpy only at import: the bundle reader on the robot uses this module
    from svae_lab.core.robot import RobotConfig

SECTOR_FEATURES = ("mean", "authors_flags")
"""The two readings of the sector features (`data.sector_features`, `svae_lab.data.features`)."""

SPEEDS = ("v_left", "v_right")
"""The first columns of x_l: the wheel speeds, as measured."""


def x_l_names(robot: RobotConfig, sector_features: str = "mean") -> list[str]:
    """The names of the L columns of x_l in order: `v_left`, `v_right`, `sector_mean[lo,hi]deg`…
    (`authors_flags`: `clear_25cm[lo,hi)deg`…, then the speeds)."""
    speeds = list(SPEEDS) if robot.has_wheel_speeds else []
    if sector_features == "authors_flags":
        return [*(f"clear_25cm[{lo:g},{hi:g})deg" for lo, hi in robot.sectors_deg), *speeds]
    sectors = [f"sector_mean[{lo:g},{hi:g}]deg" for lo, hi in robot.sectors_deg]
    return [*speeds, *sectors]


def authors_sector_beams(robot: RobotConfig) -> list[slice]:
    """The beams of each sector as the authors index them: half-open [lo, hi) in angle."""
    angles = robot.lidar.angle_min_deg + np.arange(robot.n_beams) * robot.lidar.angle_increment_deg
    slices = []
    for lo, hi in robot.sectors_deg:
        inside = np.flatnonzero((angles >= lo - 1e-9) & (angles < hi - 1e-9))
        slices.append(slice(int(inside[0]), int(inside[-1]) + 1))
    return slices


def robot_sector_beams(robot: RobotConfig, sector_features: str = "mean") -> list[tuple[int, int]]:
    """[start, stop) beams of each sector as this reading of x_l indexes them."""
    slices = (
        authors_sector_beams(robot)
        if sector_features == "authors_flags"
        else robot.sector_beam_slices
    )
    return [(part.start, part.stop) for part in slices]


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
