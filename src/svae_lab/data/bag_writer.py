"""A run log → a ROS 1 bag (or a ROS 2 bag folder) with the robot's topics, for tests and demos
without a robot.

    python -m svae_lab.simulate simulator=tiny --bag OUT.bag [--run run_0003]
    write_bag(run, robot, "run_ros2", ros_version=2)      # sqlite3, ROS 2 Jazzy's message types

The bag holds what a robot would record, so that `svae_lab.data.bags.read_bag` gives the run
back exactly (t to the nanosecond, ranges, wheel speeds, labels, resets):
- each step's scan (`sensor_msgs/LaserScan`, REP 117: +inf for no return), stamped at the step's
  time and logged one scan period later, when the sweep is complete and a driver publishes it;
  `range_max` is the scanner's, or the run's largest finite range if noise put one beyond it;
- the wheel speeds as `ros.wheel_type` (`sensor_msgs/JointState`: velocity in `ros.wheel_units`;
  or `std_msgs/Float32MultiArray`, `Float64MultiArray`), stamped and logged at the step's time;
- the label (`std_msgs/String`, the class name) on `ros.label_topic` whenever it changes;
- an operator's reset (`std_msgs/Empty` on `ros.reset_topic`) half a system period before the
  step it precedes.
Times start at `BAG_START_NS` (2020-01-01T00:00:00Z), not at 0, which ROS reads as "unset".
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np

from svae_lab.core.config import ConfigError
from svae_lab.core.robot import RobotConfig
from svae_lab.data.ros_messages import (
    LABEL_TYPE,
    RESET_TYPE,
    SCAN_TYPE,
    UNLABELLED_NAME,
    normalise_type,
)
from svae_lab.data.runlog import RunLog

BAG_START_NS = 1_577_836_800 * 1_000_000_000
FRAME_ID = "laser"
ARRAY_TYPES = ("std_msgs/msg/Float32MultiArray", "std_msgs/msg/Float64MultiArray")
WHEEL_TYPES = ("sensor_msgs/msg/JointState", *ARRAY_TYPES)


def write_bag(run: RunLog, robot: RobotConfig, path: str | Path, ros_version: int = 1) -> Path:
    """Write `run` as a ROS 1 bag file or, with `ros_version=2`, a ROS 2 bag folder at `path`
    (replaced if it exists)."""
    from rosbags.typesys import Stores, get_typestore

    if ros_version not in (1, 2):
        raise ValueError(f"ros_version: expected 1 or 2, got {ros_version!r}")
    ros, lidar = robot.ros, robot.lidar
    wheel_type = normalise_type(ros.wheel_type)
    fields = _wheel_fields(robot, wheel_type)
    store = get_typestore(Stores.ROS1_NOETIC if ros_version == 1 else Stores.ROS2_JAZZY)
    types = store.types
    Time, Header = types["builtin_interfaces/msg/Time"], types["std_msgs/msg/Header"]

    def header(seq: int, ns: int) -> object:
        stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        if ros_version == 2:  # ROS 2's Header has no seq
            return Header(stamp=stamp, frame_id=FRAME_ID)
        return Header(seq=seq, stamp=stamp, frame_id=FRAME_ID)

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.is_dir():
        shutil.rmtree(path)
    path.unlink(missing_ok=True)
    stamps = BAG_START_NS + np.round(np.asarray(run.t, dtype=np.float64) * 1e9).astype(np.int64)
    scan_ns = round(1e9 / lidar.rate_hz)
    half_period_ns = round(0.5e9 / robot.system_rate_hz)
    increment = np.float32(np.deg2rad(lidar.angle_increment_deg))
    angle_min = np.float32(np.deg2rad(lidar.angle_min_deg))
    finite = run.ranges[np.isfinite(run.ranges)]
    range_max = max(lidar.range_max_m, float(finite.max()) if finite.size else 0.0)
    wheel_radius = robot.encoders.wheel_radius_m if ros.wheel_units == "rad/s" else 1.0
    messages: list[tuple[int, str, str, object]] = []  # (log time, topic, type, message)
    for i, ns in enumerate(int(s) for s in stamps):
        if run.reset[i] and ros.reset_topic is not None:
            messages.append((ns - half_period_ns, ros.reset_topic, RESET_TYPE, types[RESET_TYPE]()))
        if ros.label_topic is not None and (i == 0 or run.label[i] != run.label[i - 1]):
            name = UNLABELLED_NAME if run.label[i] < 0 else robot.class_names[run.label[i]]
            messages.append((ns, ros.label_topic, LABEL_TYPE, types[LABEL_TYPE](data=name)))
        speeds = np.array([run.v_left[i], run.v_right[i]], dtype=np.float64) / wheel_radius
        if wheel_type == "sensor_msgs/msg/JointState":
            velocity = np.zeros(max(fields) + 1)
            velocity[list(fields)] = speeds
            wheel = types[wheel_type](
                header=header(i, ns),
                name=[f"joint_{k}" for k in range(len(velocity))],
                position=np.zeros(0),
                velocity=velocity,
                effort=np.zeros(0),
            )
        else:
            data = np.zeros(max(fields) + 1, dtype=np.float32 if "32" in wheel_type else np.float64)
            data[list(fields)] = speeds
            layout = types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
            wheel = types[wheel_type](layout=layout, data=data)
        messages.append((ns, ros.wheel_topic, wheel_type, wheel))
        scan = types[SCAN_TYPE](
            header=header(i, ns),
            angle_min=float(angle_min),
            angle_max=float(angle_min + np.float32(lidar.n_beams - 1) * increment),
            angle_increment=float(increment),
            time_increment=1.0 / lidar.rate_hz * lidar.angle_increment_deg / 360.0,
            scan_time=1.0 / lidar.rate_hz,
            range_min=0.0,
            range_max=range_max,
            ranges=np.asarray(run.ranges[i], dtype=np.float32),
            intensities=np.zeros(0, dtype=np.float32),
        )
        messages.append((ns + scan_ns, ros.scan_topic, SCAN_TYPE, scan))
    return write_messages(path, messages, store, ros_version)


def write_messages(path: Path, messages: list[tuple], store, ros_version: int = 1) -> Path:
    """Write `(log_ns, topic, msgtype, message)` tuples as a ROS 1 bag (or a ROS 2 bag) at
    `path`, in log-time order (a stable sort: messages of equal log time keep their order)."""
    if ros_version == 1:
        from rosbags.rosbag1 import Writer

        writer, serialize = Writer(path), store.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        writer, serialize = Writer(path, version=9), store.serialize_cdr
    with writer:
        connections = {}
        for log_ns, topic, msgtype, message in sorted(messages, key=lambda item: item[0]):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(connections[topic], log_ns, serialize(message, msgtype))
    return path


def _wheel_fields(robot: RobotConfig, wheel_type: str) -> tuple[int, int]:
    """The element indices of the left and right speeds (`velocity[i]` or `data[i]`)."""
    expected = "velocity" if wheel_type == "sensor_msgs/msg/JointState" else "data"
    if wheel_type not in WHEEL_TYPES:
        raise ConfigError(
            f"robot.ros.wheel_type: the bag writer writes {list(WHEEL_TYPES)}, "
            f"robot '{robot.name}' has {robot.ros.wheel_type!r}"
        )
    indices = []
    for key in ("wheel_left_field", "wheel_right_field"):
        value = getattr(robot.ros, key)
        match = re.fullmatch(rf"{expected}\[(\d+)\]", value)
        if match is None:
            raise ConfigError(
                f"robot.ros.{key}: the bag writer writes {wheel_type} speeds as "
                f"'{expected}[i]', got {value!r}"
            )
        indices.append(int(match.group(1)))
    if indices[0] == indices[1]:
        raise ConfigError("robot.ros.wheel_left_field and wheel_right_field are the same element")
    return indices[0], indices[1]
