"""Messages as a Pilz PSENscan driver publishes them: 6 LaserScan fragments per 30 ms revolution,
starting at -137.5°, -87.5°, …, 112.5°, 500 beams each but 250 in the last, at 0.1°."""

from __future__ import annotations

import numpy as np
import yaml

from svae_lab.core.paths import CONF_DIR
from svae_lab.core.robot import RobotConfig
from svae_lab.data.bag_writer import BAG_START_NS, FRAME_ID, write_messages
from svae_lab.data.ros_messages import LABEL_TYPE, SCAN_TYPE

STARTS_DEG = (-137.5, -87.5, -37.5, 12.5, 62.5, 112.5)  # the PSENscan's fragments
SIZES = (500, 500, 500, 500, 500, 250)
REVOLUTION_NS = 30_000_000
TIME_INCREMENT_S = 8.3e-6
WHEEL_TYPE = "sensor_msgs/msg/JointState"
WHEEL_PERIOD_NS = 20_000_000  # 50 Hz


def robot_dict(name: str) -> dict:
    """The robot config `conf/robot/<name>.yaml` as a dict, to build variants from."""
    data = yaml.safe_load((CONF_DIR / "robot" / f"{name}.yaml").read_text())
    data.pop("defaults")
    return data


def revolution_ranges(r: int) -> np.ndarray:
    """(2750,) ranges of revolution `r`, in 0.3 … 1.7 m (under the clip, so that what a detector
    sees changes from one revolution to the next)."""
    phase = 0.01 * np.arange(sum(SIZES)) + 0.7 * r
    return (1.0 + 0.7 * np.sin(phase)).astype(np.float32)


def fragments(n_revolutions: int, skip: frozenset = frozenset()):
    """(stamp_ns, angle_min, increment, ranges) of each fragment, less the (revolution, k)
    in `skip`."""
    increment = float(np.float32(np.deg2rad(0.1)))
    for r in range(n_revolutions):
        ranges, first = revolution_ranges(r), 0
        for k, (start, size) in enumerate(zip(STARTS_DEG, SIZES)):
            stamp = BAG_START_NS + r * REVOLUTION_NS + round(first * TIME_INCREMENT_S * 1e9)
            if (r, k) not in skip:
                angle = float(np.float32(np.deg2rad(start)))
                yield stamp, angle, increment, ranges[first : first + size]
            first += size


def wheel_speeds(stamp_ns: int) -> tuple[float, float]:
    """(left, right) m/s at `stamp_ns`: turning both ways, so that x_l changes."""
    t = (stamp_ns - BAG_START_NS) / 1e9
    return 0.4 + 0.3 * np.sin(5 * t), 0.4 - 0.3 * np.sin(3 * t)


def write_psenscan_bag(
    path,
    robot: RobotConfig,
    n_revolutions: int,
    labels=(),
    skip=frozenset(),
    gap_after=None,
    gap_ns: int = 10 * REVOLUTION_NS,
    wheels: bool = False,
):
    """A bag as a PSENscan driver records it: fragments on `ros.scan_topic`, labels, and (with
    `wheels`) JointState speeds in m/s on `ros.wheel_topic` at 50 Hz. Fragments stamped from
    `gap_after` revolutions on come `gap_ns` later."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    types = store.types
    messages, last_ns = [], BAG_START_NS
    for seq, (stamp, angle, increment, ranges) in enumerate(fragments(n_revolutions, skip)):
        if gap_after is not None and stamp >= BAG_START_NS + gap_after * REVOLUTION_NS:
            stamp += gap_ns
        scan = types[SCAN_TYPE](
            header=_header(types, seq, stamp), angle_min=angle,
            angle_max=angle + (len(ranges) - 1) * increment, angle_increment=increment,
            time_increment=TIME_INCREMENT_S, scan_time=0.03, range_min=0.1, range_max=5.5,
            ranges=ranges, intensities=np.zeros(0, dtype=np.float32),
        )  # fmt: skip
        last_ns = stamp + len(ranges) * 8300  # published when its last beam is measured
        messages.append((last_ns, robot.ros.scan_topic, SCAN_TYPE, scan))
    for seq, stamp in enumerate(range(BAG_START_NS, last_ns if wheels else 0, WHEEL_PERIOD_NS)):
        velocity = np.array(wheel_speeds(stamp), dtype=np.float64)
        wheel = types[WHEEL_TYPE](
            header=_header(types, seq, stamp), name=["left", "right"],
            position=np.zeros(0), velocity=velocity, effort=np.zeros(0),
        )  # fmt: skip
        messages.append((stamp + 1, robot.ros.wheel_topic, WHEEL_TYPE, wheel))
    for at_s, name in labels:
        message = types[LABEL_TYPE](data=name)
        messages.append((BAG_START_NS + round(at_s * 1e9), robot.ros.label_topic, LABEL_TYPE,
                         message))  # fmt: skip
    return write_messages(path, messages, store)


def _header(types, seq: int, stamp_ns: int):
    time = types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return types["std_msgs/msg/Header"](seq=seq, stamp=time, frame_id=FRAME_ID)
