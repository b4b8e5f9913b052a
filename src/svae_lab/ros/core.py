"""What the detector node does per message, once for both transports (ROS 1 and ROS 2).

    core = NodeCore(detector, robot, warn=print, error=print)
    core.on_wheel(message, stamp_ns)          # a `ros.wheel_type` message (stamp None: no header)
                                              # (none for a LiDAR-only robot: scans alone)
    core.on_reset()                           # a message on `ros.reset_topic`
    answer = core.on_scan(ScanMessage(...))   # None: between two system steps, or not scored
    answer.raw_class, answer.probs, answer.decision

The transports (`svae_lab.ros.node` on rospy, `svae_lab.ros2.node` on Cyclone DDS) only subscribe,
turn their messages into these calls and publish the `Answer` (`NodeCore.answer_messages`). A scan
that cannot be scored yet (no wheel speed) or at all (a NaN the bundle refuses) is logged, at most
once per `THROTTLE_S`, and skipped; a scan of another scanner's geometry raises `BagError`, which
stops the node, since no later scan can be scored either.

With `ros.scan_fragments: assemble` each scan message is a fragment, joined into revolutions by
the importer's `ScanAssembler`, so the node scores the scans the importer makes of the same
messages. The revolutions it drops (begun before the node, or cut by a gap) are counted in
`dropped_revolutions` and reported in a throttled warning; an overlapping or missing fragment is
a throttled error, its revolution is abandoned and assembly resumes at the next revolution start.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from svae_lab.core.robot import RobotConfig, load_robot
from svae_lab.data.ros_messages import BagError, read_field
from svae_lab.data.scan_fragments import ScanAssembler
from svae_lab.deploy.detector import Detector, ScanError
from svae_lab.ros.stream import NoWheelSpeed, ScanStream

ROBOT_KEYS = (
    "scan_topic",
    "scan_fragments",
    "wheel_topic",
    "wheel_type",
    "wheel_left_field",
    "wheel_right_field",
    "wheel_units",
    "reset_topic",
    "reset_gap_s",
)
"""The robot config's `ros.*` keys a node parameter of the same name overrides."""
THROTTLE_S = {"warn": 5.0, "error": 10.0}  # bad messages at 40 Hz must not flood the log
FRAGMENT_QUEUE = 16
"""Scan messages a transport queues when they are fragments: a fragment dropped from the queue
loses its whole revolution, while one message per revolution is best dropped when late."""


@dataclass(frozen=True)
class ScanMessage:
    """The fields of a `sensor_msgs/LaserScan` the detector reads, whatever the transport."""

    stamp_ns: int
    ranges: Any  # (n,) a sequence or array of float32, REP 117
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float


@dataclass(frozen=True)
class Answer:
    """The node's three outputs for one system step."""

    raw_class: int  # the most probable class
    probs: np.ndarray  # (C,) float32, in the bundle's class order
    decision: int  # the held (and debounced) decision


class AnswerMessages:
    """An `Answer` as the three messages a node publishes, in its transport's `std_msgs` types.

    Args:
        std_msgs: Where the transport's message types are: `std_msgs.msg` on ROS 1,
            `svae_lab.ros2.messages` on ROS 2.
        n_classes: The bundle's classes: the probabilities' one dimension, labelled `class`.
    """

    def __init__(self, std_msgs: Any, n_classes: int) -> None:
        self.std_msgs = std_msgs
        dimension = std_msgs.MultiArrayDimension(label="class", size=n_classes, stride=n_classes)
        self.layout = std_msgs.MultiArrayLayout(dim=[dimension], data_offset=0)

    def __call__(self, answer: Answer) -> tuple[Any, Any, Any]:
        """The class (`Int8`), the probabilities (`Float32MultiArray`), the decision (`Int8`)."""
        return (
            self.std_msgs.Int8(data=answer.raw_class),
            self.std_msgs.Float32MultiArray(layout=self.layout, data=answer.probs.tolist()),
            self.std_msgs.Int8(data=answer.decision),
        )


def robot_with_overrides(
    detector: Detector, robot: str | None, overrides: dict[str, Any], where: str
) -> RobotConfig:
    """The robot config `robot` (None: the bundle's), with `ros.*` keys replaced by `overrides`
    (ROBOT_KEYS only); `where` names the parameter in errors."""
    config = load_robot(robot or detector.spec.robot.name)
    detector.spec.check_robot(config, where=where)
    if not overrides:
        return config
    unknown = sorted(set(overrides) - set(ROBOT_KEYS))
    if unknown:
        raise ValueError(f"{where}: no such robot key {unknown}; the node overrides {ROBOT_KEYS}")
    merged = asdict(config)
    merged["ros"].update(overrides)
    config = load_robot(merged)
    detector.spec.check_robot(config, where=where)  # a wheel_topic override must fit the bundle
    return config


def wheels_line(ros: Any, wheel_type: str) -> str:
    """Where a node reads the wheel speeds (messages of `wheel_type`), for its start-up line."""
    if ros.wheel_topic is None:
        return "no wheel speeds (LiDAR-only)"
    return f"wheels on {ros.wheel_topic} ({wheel_type})"


class NodeCore:
    """The node's state and per-message steps, over `ros.stream.ScanStream`."""

    def __init__(
        self,
        detector: Detector,
        robot: RobotConfig,
        warn: Callable[[str], None],
        error: Callable[[str], None],
    ) -> None:
        self.detector, self.robot = detector, robot
        self.stream = ScanStream(detector, robot)
        assemble = robot.ros.scan_fragments == "assemble"
        self.assembler = ScanAssembler(robot) if assemble else None
        self.n_scans = self.n_wheels = 0
        self._log = {"warn": warn, "error": error}
        self._logged_at: dict[tuple[str, str], float] = {}
        self._dropped_reported = 0

    @property
    def scan_queue(self) -> int:
        """How many scan messages the transport should queue (1: always the newest)."""
        return 1 if self.assembler is None else FRAGMENT_QUEUE

    @property
    def dropped_revolutions(self) -> int:
        """Incomplete revolutions left out so far (`ros.scan_fragments: assemble`)."""
        return 0 if self.assembler is None else self.assembler.dropped

    def answer_messages(self, std_msgs: Any) -> AnswerMessages:
        """What the transport publishes for each answer, in its `std_msgs` types."""
        return AnswerMessages(std_msgs, self.detector.spec.n_classes)

    def on_wheel(self, message: Any, stamp_ns: int | None) -> None:
        """Keep the speeds at `ros.wheel_left_field` / `wheel_right_field` of `message`."""
        ros, index = self.robot.ros, self.n_wheels
        if ros.wheel_topic is None:
            raise ValueError(f"robot '{self.robot.name}' is LiDAR-only (ros.wheel_topic: null)")
        self.n_wheels += 1
        where = f"{ros.wheel_topic} message {index}"
        try:
            left = read_field(message, ros.wheel_left_field, where)
            right = read_field(message, ros.wheel_right_field, where)
        except BagError as error:
            self._throttled("error", str(error))
            return
        self.stream.on_wheel(stamp_ns, float(left), float(right))

    def on_reset(self) -> None:
        self.stream.on_reset()

    def on_scan(self, message: ScanMessage) -> Answer | None:
        """Score one scan message at the system rate; raises BagError for a foreign scanner.

        With `ros.scan_fragments: assemble` the message is a fragment, and the answer is that of
        the revolution it completes, if any (module docstring).
        """
        index = self.n_scans
        self.n_scans += 1
        topic = self.robot.ros.scan_topic
        where = f"{topic} message {index}"
        if self.assembler is None:
            return self._score(
                message.stamp_ns, message.ranges, message.angle_min, message.angle_increment,
                message.range_min, message.range_max, where,
            )  # fmt: skip
        try:
            revolutions = self.assembler.push(
                message.stamp_ns, message.angle_min, message.angle_increment, message.ranges,
                message.range_min, message.range_max, where, origin=index,
            )  # fmt: skip
        except BagError as error:
            self._throttled(
                "error", f"{error}; assembly resumes at the next revolution start", "fragments"
            )
            return None
        self._report_dropped()
        answer = None
        for scan in revolutions:  # none or one
            answer = self._score(
                scan.stamp_ns, scan.ranges, scan.angle_min, scan.angle_increment,
                scan.range_min, scan.range_max, f"{topic} message {scan.origin}",
            )  # fmt: skip
        return answer

    def _score(
        self,
        stamp_ns: int,
        ranges: Any,
        angle_min: float,
        angle_increment: float,
        range_min: float | np.ndarray,
        range_max: float | np.ndarray,
        where: str,
    ) -> Answer | None:
        """One whole scan through the stream: its answer, or None between steps or unscored."""
        try:
            result = self.stream.on_scan(
                stamp_ns, ranges, angle_min, angle_increment, range_min, range_max, where
            )
        except (NoWheelSpeed, ScanError) as error:
            self._throttled("warn", f"{where}: not scored: {error}")
            return None
        if result is None:
            return None  # between two system steps
        out = result.output
        return Answer(out.raw_class, out.probs.astype(np.float32), out.decision)

    def _report_dropped(self) -> None:
        dropped = self.assembler.dropped
        if dropped == self._dropped_reported:
            return
        message = (
            f"{self.robot.ros.scan_topic}: {dropped} incomplete revolution(s) dropped so far "
            "(fragments before a revolution start, or a revolution cut by a gap or a new start)"
        )
        if self._throttled("warn", message, about="dropped"):
            self._dropped_reported = dropped

    def _throttled(self, kind: str, message: str, about: str = "") -> bool:
        """Log `message` unless one of the same `kind` and `about` was logged less than
        `THROTTLE_S[kind]` ago; True if logged."""
        now = time.monotonic()
        if now - self._logged_at.get((kind, about), -np.inf) < THROTTLE_S[kind]:
            return False
        self._logged_at[kind, about] = now
        self._log[kind](message)
        return True


class LatencyLog:
    """Per-scan latency: a CSV line each (optional) and a summary every `every` scans."""

    def __init__(self, info: Callable[[str], None], path: str, every: int) -> None:
        self.info, self.every = info, max(1, every)
        self.file = open(path, "w", buffering=1) if path else None  # kept open: a line per scan
        if self.file:
            self.file.write("stamp_ns,latency_ms\n")
        self.window: list[float] = []
        self.count = 0

    def add(self, stamp_ns: int, seconds: float) -> None:
        self.count += 1
        if self.file:
            self.file.write(f"{stamp_ns},{seconds * 1e3:.4f}\n")
        self.window.append(seconds)
        if len(self.window) >= self.every:
            self.summary()

    def summary(self) -> None:
        if not self.window:
            return
        p50, p99 = np.percentile(np.array(self.window) * 1e3, [50, 99])
        self.info(
            f"{self.count} scans; latency of the last {len(self.window)}: "
            f"p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {max(self.window) * 1e3:.2f} ms"
        )
        self.window = []

    def close(self) -> None:
        self.summary()
        if self.file:
            self.file.close()
