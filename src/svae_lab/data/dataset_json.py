"""`dataset.json`: read it, check every field, and check it against a robot config.

info = read_info(root)                        # RunLogError naming the file and the field
check_robot_matches(info, robot, where=str(root / "dataset.json"))
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from svae_lab.core.json_file import read_json_file
from svae_lab.core.swap import recover_interrupted
from svae_lab.data.schema import (
    FORMAT_VERSION,
    RANGE_SCALE,
    DatasetInfo,
    RunLogError,
    check_run_id,
)

if TYPE_CHECKING:
    from svae_lab.core.robot import RobotConfig

# field of dataset.json -> (accepted JSON types, what the message says is expected)
_INFO_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    "robot": ((str,), "a string"),
    "n_beams": ((int,), "a positive integer"),
    "angle_min_deg": ((int, float), "a number"),
    "angle_increment_deg": ((int, float), "a number"),
    "class_names": ((list,), "a list of strings"),
    "system_rate_hz": ((int, float), "a positive number"),
    "runs": ((dict,), "an object mapping run ids to step counts"),
    "range_units": ((str,), "'m' or 'mm'"),
    "format_version": ((int,), "an integer"),
    "source": ((dict,), "an object"),
    "wheel_speeds": ((bool,), "true or false"),
}


def read_info(root: str | Path) -> DatasetInfo:
    """Read and check `dataset.json`: every field present, of its type, and sensible."""
    path = Path(root) / "dataset.json"
    # A writer killed while swapping datasets may have left none here, or a stale `.old-` one
    # beside a complete dataset; siblings whose owner may still run are left alone.
    recover_interrupted(Path(root))
    raw = read_json_file(path, RunLogError, "a run-log dataset needs a dataset.json")
    if not isinstance(raw, dict):
        raise RunLogError(f"{path}: expected a JSON object at the top level")
    required = ("robot", "n_beams", "angle_min_deg", "angle_increment_deg", "class_names")
    for key in (*required, "system_rate_hz", "runs"):
        if key not in raw:
            raise RunLogError(f"{path}: field '{key}' is missing")
    unknown = set(raw) - set(DatasetInfo.__dataclass_fields__)
    if unknown:
        raise RunLogError(f"{path}: unknown field(s) {sorted(unknown)}")
    for key, value in raw.items():
        types, expected = _INFO_TYPES[key]
        if (isinstance(value, bool) and bool not in types) or not isinstance(value, types):
            raise RunLogError(f"{path}: field '{key}' is {value!r}, expected {expected}")
    info = DatasetInfo(**raw)
    if info.format_version != FORMAT_VERSION:
        raise RunLogError(
            f"{path}: field 'format_version' is {info.format_version}, "
            f"this svae_lab reads version {FORMAT_VERSION}"
        )
    if info.n_beams <= 0:
        raise RunLogError(f"{path}: field 'n_beams' must be a positive integer, got {info.n_beams}")
    if not math.isfinite(info.system_rate_hz) or info.system_rate_hz <= 0:
        raise RunLogError(
            f"{path}: field 'system_rate_hz' must be a positive number, got {info.system_rate_hz}"
        )
    if not info.class_names or not all(isinstance(name, str) for name in info.class_names):
        raise RunLogError(
            f"{path}: field 'class_names' is {info.class_names!r}, expected a list of strings"
        )
    if info.range_units not in RANGE_SCALE:
        raise RunLogError(
            f"{path}: field 'range_units' must be 'm' or 'mm', got {info.range_units}"
        )
    if not info.runs:
        raise RunLogError(f"{path}: field 'runs' must map run ids to step counts, and not be empty")
    for run_id, n_steps in info.runs.items():
        check_run_id(run_id, f"{path}: field 'runs'")
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 0:
            raise RunLogError(
                f"{path}: field 'runs', run {run_id!r}: {n_steps!r} steps, "
                "expected a number of steps"
            )
    return info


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
