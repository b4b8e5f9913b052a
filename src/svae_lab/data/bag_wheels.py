"""Wheel speeds of a ROS bag aligned to its scans (`ros.wheel_alignment`).

    speeds = align_wheels(bag, robot, scan_ns, scan_index, wheel_time_ns, wheel_values)  # (T, 2)

`latest` (default) takes the last wheel message stamped at or before each scan, as the node sees
them online; `nearest` the closest on either side; `interpolate` the linear blend of the messages
on both sides. A scan with no message within `ros.wheel_max_age_s` is an error naming it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from svae_lab.core.robot import RobotConfig
from svae_lab.data.ros_messages import BagError, where
from svae_lab.data.run_checks import first_row


def align_wheels(
    path: Path,
    robot: RobotConfig,
    scan_ns: np.ndarray,
    scan_index: list[int],
    time_ns: list[int],
    values: list,
) -> np.ndarray:
    """(T, 2) wheel speeds at the scan times `scan_ns`, from the wheel messages at `time_ns`
    with `values` ((W, 2) left and right), by `ros.wheel_alignment`; a `BagError` naming the
    scan's message (`scan_index`) that has no wheel message close enough."""
    ros = robot.ros
    wheel_ns = np.array(time_ns, dtype=np.int64)
    values = np.array(values, dtype=np.float64)  # (W, 2)
    after = np.searchsorted(wheel_ns, scan_ns, side="right")  # first wheel message after the scan
    before = after - 1  # the last at or before
    max_age = ros.wheel_max_age_s * 1e9
    has_before = before >= 0
    age_before = np.where(has_before, scan_ns - wheel_ns[np.maximum(before, 0)], np.inf)
    has_after = after < len(wheel_ns)
    age_after = np.where(
        has_after, wheel_ns[np.minimum(after, len(wheel_ns) - 1)] - scan_ns, np.inf
    )
    if ros.wheel_alignment == "latest":
        ok, need = age_before <= max_age, "at or before"
    elif ros.wheel_alignment == "nearest":
        ok, need = np.minimum(age_before, age_after) <= max_age, "around"
    else:
        exact = age_before == 0
        ok = exact | ((age_before <= max_age) & (age_after <= max_age))
        need = "on both sides of"
    if (step := first_row(~ok)) is not None:
        raise BagError(
            f"{where(path, ros.scan_topic, scan_index[step], 'header.stamp')}: no message on "
            f"{ros.wheel_topic} within ros.wheel_max_age_s: {ros.wheel_max_age_s} s {need} the "
            f"scan (ros.wheel_alignment: {ros.wheel_alignment})"
        )
    b, a = np.maximum(before, 0), np.minimum(after, len(wheel_ns) - 1)
    if ros.wheel_alignment == "latest":
        return values[b]
    if ros.wheel_alignment == "nearest":
        return np.where((age_before <= age_after)[:, None], values[b], values[a])
    span = np.where(age_before == 0, 1.0, (wheel_ns[a] - wheel_ns[b]).astype(np.float64))
    weight = np.where(age_before == 0, 0.0, age_before / span)[:, None]
    return np.where(weight == 0.0, values[b], values[b] + weight * (values[a] - values[b]))
