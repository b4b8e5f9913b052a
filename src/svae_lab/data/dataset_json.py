"""`dataset.json`: read it into its model, and check it against a robot config.

info = read_info(root)                        # RunLogError naming the file and the field
check_robot_matches(info, robot, where=str(root / "dataset.json"))
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import Field, field_validator

from svae_lab.core.json_file import read_json_file, validate_json
from svae_lab.core.swap import recover_interrupted
from svae_lab.data.schema import FORMAT_VERSION, DatasetInfo, RunLogError, StepCounts

if TYPE_CHECKING:
    from svae_lab.core.robot import RobotConfig


class DatasetFile(DatasetInfo):
    """`dataset.json` as a finished dataset holds it: its runs listed (a dataset being written
    starts with none), in the format this svae_lab reads."""

    runs: StepCounts = Field(min_length=1)

    @field_validator("format_version")
    @classmethod
    def _readable(cls, version: int) -> int:
        if version != FORMAT_VERSION:
            raise ValueError(f"this svae_lab reads version {FORMAT_VERSION}, got {version}")
        return version


def read_info(root: str | Path) -> DatasetInfo:
    """Read and check `dataset.json`: every field present, of its type, and sensible."""
    path = Path(root) / "dataset.json"
    # A writer killed while swapping datasets may have left none here, or a stale `.old-` one
    # beside a complete dataset; siblings whose owner may still run are left alone.
    recover_interrupted(Path(root))
    raw = read_json_file(path, RunLogError, "a run-log dataset needs a dataset.json")
    return validate_json(path, raw, DatasetFile, RunLogError)


def first_mismatch(info: DatasetInfo, expected: Mapping[str, Any]) -> tuple[str, Any] | None:
    """The first field of `info` that differs from `expected` (floats: up to rounding), with its
    value in `info`; None if all agree."""
    for key, value in expected.items():
        actual = getattr(info, key)
        if not (math.isclose(actual, value) if isinstance(value, float) else actual == value):
            return key, actual
    return None


def check_robot_matches(info: DatasetInfo, robot: RobotConfig, where: str) -> None:
    """A dataset is only used with the robot whose beams, classes and rate it was recorded with."""
    expected = {
        "n_beams": robot.lidar.n_beams,
        "angle_min_deg": robot.lidar.angle_min_deg,
        "angle_increment_deg": robot.lidar.angle_increment_deg,
        "class_names": list(robot.class_names),
        "system_rate_hz": float(robot.system_rate_hz),
        "wheel_speeds": robot.has_wheel_speeds,
    }
    if (mismatch := first_mismatch(info, expected)) is not None:
        key, actual = mismatch
        raise RunLogError(
            f"{where}: field '{key}' is {actual!r} but robot '{robot.name}' has {expected[key]!r}"
        )
