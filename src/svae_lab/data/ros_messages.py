"""What the ROS messages the platform reads mean: types, field paths, stamps, and LaserScan
ranges and geometry per REP 117; shared by the bag importer (`svae_lab.data.bags`), the bag
writer and the ROS node.

    beams = check_scan_geometry(len(scan.ranges), scan.angle_min, scan.angle_increment, robot, at)
    ranges = scan_ranges(scan.ranges[beams], scan.range_min, scan.range_max)   # metres, +inf
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from svae_lab.core.robot import RobotConfig, robot_config_file
from svae_lab.data.schema import RunLogError

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
LABEL_TYPE = "std_msgs/msg/String"
RESET_TYPE = "std_msgs/msg/Empty"
UNLABELLED_NAME = "unlabelled"
ANGLE_TOLERANCE_RAD = 1e-5  # LaserScan angles are float32: about 1e-7 rad of rounding at 2.4 rad
_FIELD_PART = re.compile(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$")


class BagError(RunLogError):
    """A bag cannot be read as a run; the message names the bag, topic, message index and field."""


def where(bag: str | Path, topic: str, index: int, field_name: str) -> str:
    return f"{bag}: topic {topic}, message {index}, field '{field_name}'"


def normalise_type(msgtype: str) -> str:
    """`pkg/Name` (ROS 1 spelling) → `pkg/msg/Name` (rosbags' spelling)."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


def read_field(message: Any, path: str, context: str) -> Any:
    """The value at a field path like `velocity[0]` or `twist.linear.x` of a message."""
    value = message
    for part in path.split("."):
        match = _FIELD_PART.match(part)
        if match is None:
            raise BagError(f"{context}: {path!r} is not a field path like 'velocity[0]'")
        name, index = match.group(1), match.group(2)
        if not hasattr(value, name):
            fields = getattr(value, "__slots__", None) or getattr(value, "__dataclass_fields__", {})
            known = sorted(k for k in fields if k[0] != "_")
            raise BagError(f"{context}: the message has no field {name!r} (fields: {known})")
        value = getattr(value, name)
        if index is not None:
            if int(index) >= len(value):
                raise BagError(f"{context}: {name} has {len(value)} elements, no [{index}]")
            value = value[int(index)]
    return value


def stamp_ns(message: Any) -> int:
    stamp = message.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def check_scan_geometry(
    n_ranges: int,
    angle_min: float,
    angle_increment: float,
    robot: RobotConfig,
    context: str,
    config_file: str | None = None,
) -> slice:
    """The beams of a scan that are the robot's beams, or a `BagError` saying what differs and
    which key of the robot config (`config_file`, the file it was read from; default the
    `conf/robot/<name>.yaml` its name is) to set."""
    config_file = config_file or robot_config_file(robot.name)
    lidar, config = robot.lidar, f"robot '{robot.name}' ({config_file})"
    first = robot.ros.scan_first_beam
    if first is None and n_ranges != lidar.n_beams:
        hint = (
            f"set lidar.n_beams: {n_ranges} (and train for it), or keep {lidar.n_beams} of them "
            f"with ros.scan_first_beam: 0 (the first {lidar.n_beams}, as the authors do with the "
            f"1081-beam Hokuyo) or another first beam"
        )
        raise BagError(
            f"{context}: the scan has {n_ranges} beams but {config} has lidar.n_beams: "
            f"{lidar.n_beams}, {n_ranges - lidar.n_beams:+d} beams; {hint}"
        )
    first = first or 0
    if first + lidar.n_beams > n_ranges:
        raise BagError(
            f"{context}: the scan has {n_ranges} beams, too few for ros.scan_first_beam: {first} "
            f"plus lidar.n_beams: {lidar.n_beams} of {config}"
        )
    increment = np.deg2rad(lidar.angle_increment_deg)
    if abs(angle_increment - increment) > ANGLE_TOLERANCE_RAD / max(lidar.n_beams, 1):
        raise BagError(
            f"{context}: angle_increment is {angle_increment:.7g} rad "
            f"({np.rad2deg(angle_increment):.6g}°) but {config} has lidar.angle_increment_deg: "
            f"{lidar.angle_increment_deg}; set it to {np.rad2deg(angle_increment):.6g}"
        )
    start = angle_min + first * angle_increment
    if abs(start - np.deg2rad(lidar.angle_min_deg)) > ANGLE_TOLERANCE_RAD:
        at = f"beam {first} is at" if first else "angle_min is"
        degrees = float(np.rad2deg(start))
        raise BagError(
            f"{context}: {at} {start:.7g} rad ({degrees:.6g}°) but {config} has "
            f"lidar.angle_min_deg: {lidar.angle_min_deg}, {degrees - lidar.angle_min_deg:+.6g}° "
            f"apart; set lidar.angle_min_deg: {degrees:.6g}"
            + ("" if first else " or pick the first beam with ros.scan_first_beam")
        )
    return slice(first, first + lidar.n_beams)


def step_spacing_ns(robot: RobotConfig) -> float:
    """A scan is a new step this long after the last step's: one system period, less half a scan
    period for the scanner's jitter (the importer and the ROS node both step by it)."""
    return 1e9 / robot.system_rate_hz - 0.5e9 / robot.lidar.rate_hz


def scan_ranges(
    ranges: np.ndarray, range_min: float, range_max: float, keep_nan: bool = False
) -> np.ndarray:
    """REP 117 LaserScan ranges → run-log ranges (metres, +inf for no return; NaN too, unless
    `keep_nan`, which leaves NaN to the detector bundle's own policy). `range_min` and
    `range_max` are numbers, or one per beam (a scan joined from fragments)."""
    ranges = np.asarray(ranges, dtype=np.float32)
    out = ranges.copy()
    out[ranges > range_max] = np.inf
    if not keep_nan:
        out[np.isnan(ranges)] = np.inf
    too_close = ranges < range_min  # -inf or below range_min
    out[too_close] = np.broadcast_to(np.float32(range_min), ranges.shape)[too_close]
    return out
