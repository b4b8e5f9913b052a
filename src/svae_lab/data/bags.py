"""ROS bags → run logs, with the `rosbags` package (no ROS install needed).

    python -m svae_lab.data.importers rosbag BAG... DEST --robot terrasentia [--labels CSV]

One bag is one run: a ROS 1 `.bag` file, or a ROS 2 bag folder (sqlite3 or mcap). The topics and
fields come from the robot config's `ros.*` keys (`svae_lab.core.robot.RosConfig`):
- Scans: `sensor_msgs/LaserScan` on `ros.scan_topic`, read per REP 117: +inf (or a finite value
  above `range_max`) is no return and stays +inf; -inf (or a finite value below `range_min`) is
  an object too close to measure and becomes `range_min`; NaN is an invalid measurement and is
  read like the simulator's dropouts, as no return (+inf). `angle_min`, `angle_increment` and the
  beam count are checked against the robot config (`check_scan_geometry`).
- Steps are taken at the robot's system rate: the first scan, then each scan stamped at least one
  system period (less half a scan period, for jitter) after the last step. A step's time is its
  scan's `header.stamp`, counted from the bag's first step; the absolute start goes to
  dataset.json's `source`.
- Wheel speeds (`ros.wheel_topic`, two fields of `ros.wheel_type`) are aligned to each step by
  `ros.wheel_alignment`: `latest` (default, the last message stamped at or before the scan, which
  is what the ROS node sees online), `nearest`, or `interpolate` (linear between the messages on
  either side). A message's time is its `header.stamp`, or the bag's log time for types without
  a header. A step with no wheel message within `ros.wheel_max_age_s` is an error. A LiDAR-only
  robot (`ros.wheel_topic: null`) reads no wheel speeds: its runs hold NaN there (`schema`).
- Fragmented scans (`ros.scan_fragments: assemble`): consecutive `LaserScan` fragments are
  joined into one scan per revolution (`svae_lab.data.scan_fragments.ScanAssembler`) before
  anything else; a scan's message index is its first fragment's, and the incomplete revolutions
  dropped are counted (`BagRun.dropped_revolutions`, dataset.json's `source`).
- Labels: `std_msgs/String` class names on `ros.label_topic`, each holding from its log time until
  the next ("unlabelled" for -1), or a CSV of time spans (`read_label_spans`). Without either the
  steps are unlabelled (-1).
- Resets: a `std_msgs/Empty` on `ros.reset_topic` marks the next step; so does a gap in the scan
  stamps longer than `ros.reset_gap_s`.
Errors name the bag, the topic, the message's index on its topic and the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from svae_lab.core.robot import RobotConfig
from svae_lab.data.bag_wheels import align_wheels
from svae_lab.data.ros_messages import (
    LABEL_TYPE,
    RESET_TYPE,
    SCAN_TYPE,
    UNLABELLED_NAME,
    BagError,
    check_scan_geometry,
    normalise_type,
    read_field,
    scan_ranges,
    stamp_ns,
    step_spacing_ns,
    where,
)
from svae_lab.data.runlog import UNLABELLED, RunLog
from svae_lab.data.scan_fragments import AssembledScan, ScanAssembler


@dataclass
class _Stream:
    """Messages of one topic in log order: log time (ns), time (ns), index, value."""

    log_ns: list[int] = field(default_factory=list)
    time_ns: list[int] = field(default_factory=list)
    index: list[int] = field(default_factory=list)
    values: list[Any] = field(default_factory=list)


@dataclass
class BagRun:
    """One bag read as a run, with where each step came from."""

    run: RunLog
    start_ns: int  # the absolute header.stamp of the first step
    scan_index: np.ndarray  # (T,) each step's message index on the scan topic
    dropped_revolutions: int = 0  # incomplete revolutions left out (`ros.scan_fragments`)


def read_bag(
    path: str | Path,
    robot: RobotConfig,
    run_id: str | None = None,
    progress: bool = False,
    robot_file: str | None = None,
) -> BagRun:
    """Read one bag (a ROS 1 `.bag` file or a ROS 2 bag folder) as one run (`progress`: a bar
    over its messages; `robot_file`: the robot config's file, for the messages)."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag1 import ReaderError as Ros1Error
    from rosbags.rosbag2 import ReaderError as Ros2Error
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    ros = robot.ros
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except (AnyReaderError, FileNotFoundError, OSError) as error:
        # Only a ROS 1 file with contents can be a recording cut short (an index never written).
        cut_short = path.suffix == ".bag" and path.is_file() and path.stat().st_size > 0
        hint = "; a recording cut short is repaired by `rosbag reindex`" if cut_short else ""
        raise BagError(f"{path}: not a readable ROS bag ({error}){hint}") from None
    try:
        topics = reader.topics
        _check_topic(path, topics, ros.scan_topic, SCAN_TYPE, "ros.scan_topic")
        wanted = {ros.scan_topic}
        if robot.has_wheel_speeds:
            wheel_type = normalise_type(ros.wheel_type)
            _check_topic(path, topics, ros.wheel_topic, wheel_type, "ros.wheel_topic")
            wanted.add(ros.wheel_topic)
        for topic, msgtype, key in (
            (ros.label_topic, LABEL_TYPE, "ros.label_topic"),
            (ros.reset_topic, RESET_TYPE, "ros.reset_topic"),
        ):
            if topic is not None and topic in topics:
                _check_topic(path, topics, topic, msgtype, key)
                wanted.add(topic)
        streams, dropped = _read_streams(path, reader, robot, wanted, progress, robot_file)
    except (AnyReaderError, Ros1Error, Ros2Error) as error:
        raise BagError(f"{path}: damaged, reading stopped ({error})") from None
    finally:
        reader.close()
    read = _assemble(path, robot, streams, run_id or path.name.removesuffix(".bag"))
    read.dropped_revolutions = dropped
    return read


def _whole_scans(
    fragments: ScanAssembler | None, message: Any, index: int, at: str
) -> list[AssembledScan]:
    """The whole scans one LaserScan message gives: itself, or the revolutions it completes
    (each with the message index of its first fragment as its origin)."""
    fields = (message.angle_min, message.angle_increment, message.ranges)
    limits = (message.range_min, message.range_max)
    if fragments is None:
        n_ranges = len(message.ranges)
        limits = tuple(np.full(n_ranges, limit, dtype=np.float32) for limit in limits)
        return [AssembledScan(stamp_ns(message), *fields, *limits, origin=index)]
    return fragments.push(stamp_ns(message), *fields, *limits, where=at, origin=index)


def _check_topic(path: Path, topics: dict, topic: str, msgtype: str, key: str) -> None:
    if topic not in topics:
        listed = ", ".join(f"{name} ({info.msgtype})" for name, info in sorted(topics.items()))
        raise BagError(
            f"{path}: no topic {topic} (the robot config's {key}); the bag has: {listed or 'none'}"
        )
    if topics[topic].msgtype != msgtype:
        raise BagError(
            f"{path}: topic {topic} carries {topics[topic].msgtype}, the robot config's {key} "
            f"expects {msgtype}"
        )


def _read_streams(
    path: Path,
    reader: Any,
    robot: RobotConfig,
    wanted: set[str],
    progress: bool,
    robot_file: str | None,
) -> tuple[dict, int]:
    ros = robot.ros
    streams = {topic: _Stream() for topic in wanted}
    counts = dict.fromkeys(wanted, 0)
    period_ns = step_spacing_ns(robot)
    in_rad_s = robot.has_wheel_speeds and ros.wheel_units == "rad/s"
    wheel_scale = robot.encoders.wheel_radius_m if in_rad_s else 1.0
    fragments = ScanAssembler(robot) if ros.scan_fragments == "assemble" else None
    previous_scan_ns: int | None = None
    connections = [c for c in reader.connections if c.topic in wanted]
    messages = tqdm(
        reader.messages(connections=connections),
        total=sum(c.msgcount for c in connections),
        desc=path.name,
        unit="msg",
        disable=not progress,
    )
    for connection, log_ns, raw in messages:
        topic = connection.topic
        index = counts[topic]
        counts[topic] += 1
        try:
            message = reader.deserialize(raw, connection.msgtype)
        except Exception as error:  # noqa: BLE001 - any decoding failure names the message
            raise BagError(
                f"{path}: topic {topic}, message {index}: cannot decode ({error})"
            ) from None
        stream = streams[topic]
        if topic == ros.scan_topic:
            time_ns = stamp_ns(message)
            if previous_scan_ns is not None and time_ns <= previous_scan_ns:
                raise BagError(
                    f"{where(path, topic, index, 'header.stamp')}: {time_ns} ns does not come "
                    f"after the previous scan's {previous_scan_ns} ns"
                )
            previous_scan_ns = time_ns
            for scan in _whole_scans(
                fragments, message, index, where(path, topic, index, "ranges")
            ):
                at = where(path, topic, scan.origin, "ranges")
                beams = check_scan_geometry(
                    len(scan.ranges), scan.angle_min, scan.angle_increment, robot, at, robot_file
                )
                if stream.time_ns and scan.stamp_ns - stream.time_ns[-1] < period_ns:
                    continue  # between two system steps
                ranges = scan_ranges(
                    scan.ranges[beams], scan.range_min[beams], scan.range_max[beams]
                )
                stream.log_ns.append(log_ns)
                stream.time_ns.append(scan.stamp_ns)
                stream.index.append(scan.origin)
                stream.values.append(ranges)
            continue
        elif topic == ros.wheel_topic:
            time_ns = stamp_ns(message) if hasattr(message, "header") else log_ns
            speeds = []
            for name in (ros.wheel_left_field, ros.wheel_right_field):
                speed = read_field(message, name, where(path, topic, index, name))
                if not np.isfinite(speed):
                    raise BagError(f"{where(path, topic, index, name)}: {speed} is not finite")
                speeds.append(float(speed) * wheel_scale)
            if stream.time_ns and time_ns < stream.time_ns[-1]:
                field_name = "header.stamp" if hasattr(message, "header") else "log time"
                raise BagError(
                    f"{where(path, topic, index, field_name)}: {time_ns} ns is before the "
                    f"previous message's {stream.time_ns[-1]} ns"
                )
            value = speeds
        elif topic == ros.label_topic:
            time_ns, value = log_ns, _label(message.data, robot, where(path, topic, index, "data"))
        else:
            time_ns, value = log_ns, None
        stream.log_ns.append(log_ns)
        stream.time_ns.append(time_ns)
        stream.index.append(index)
        stream.values.append(value)
    return streams, 0 if fragments is None else fragments.dropped


def _label(name: str, robot: RobotConfig, context: str) -> int:
    if name == UNLABELLED_NAME:
        return UNLABELLED
    if name not in robot.class_names:
        raise BagError(
            f"{context}: {name!r} is not a class of robot '{robot.name}' "
            f"({list(robot.class_names)}, or {UNLABELLED_NAME!r})"
        )
    return robot.class_index(name)


def _assemble(path: Path, robot: RobotConfig, streams: dict, run_id: str) -> BagRun:
    ros = robot.ros
    scans = streams[ros.scan_topic]
    if not scans.time_ns:
        whole = " that make a whole revolution" if ros.scan_fragments == "assemble" else ""
        raise BagError(f"{path}: topic {ros.scan_topic} has no messages{whole}")
    scan_ns = np.array(scans.time_ns, dtype=np.int64)
    scan_log = np.array(scans.log_ns, dtype=np.int64)
    start = int(scan_ns[0])
    if robot.has_wheel_speeds:
        wheels = streams[ros.wheel_topic]
        if not wheels.time_ns:
            raise BagError(f"{path}: topic {ros.wheel_topic} has no messages")
        speeds = align_wheels(path, robot, scan_ns, scans.index, wheels.time_ns, wheels.values)
    else:  # a LiDAR-only robot: no speed is made up (`schema`)
        speeds = np.full((len(scan_ns), 2), np.nan)
    label = np.full(len(scan_ns), UNLABELLED, dtype=np.int8)
    if ros.label_topic in streams and streams[ros.label_topic].log_ns:
        labels = streams[ros.label_topic]
        # The label in force at each scan: the last label message logged at or before it.
        last = np.searchsorted(np.array(labels.log_ns), scan_log, side="right") - 1
        values = np.array(labels.values, dtype=np.int8)
        label = np.where(last >= 0, values[np.maximum(last, 0)], UNLABELLED).astype(np.int8)
    reset = np.zeros(len(scan_ns), dtype=bool)
    reset[1:] = np.diff(scan_ns) > ros.reset_gap_s * 1e9
    if ros.reset_topic in streams and streams[ros.reset_topic].log_ns:
        # A reset message marks the first step logged after it (at or after, for ties).
        marked = np.searchsorted(scan_log, np.array(streams[ros.reset_topic].log_ns), side="left")
        reset[marked[marked < len(scan_ns)]] = True
    run = RunLog(
        run_id=run_id,
        t=(scan_ns - start) / 1e9,
        ranges=np.stack(scans.values).astype(np.float32, copy=False),
        v_left=speeds[:, 0].astype(np.float32),
        v_right=speeds[:, 1].astype(np.float32),
        label=label,
        reset=reset,
    )
    return BagRun(run, start, np.array(scans.index))
