"""The detector as a ROS 1 node (rospy): a bundle scoring the scans, outputs on three topics.

    python -m svae_lab.ros _bundle:=bundles/svae [_latency_log:=latency.csv] [__name:=...]
    ROS_PACKAGE_PATH=$PWD/ros roslaunch svae_lab detector.launch bundle:=$PWD/bundles/svae

Parameters (private, `~name`; every one but `bundle` has a default):
- `bundle`: the bundle folder; `robot`: the robot config (default: the bundle's robot), whose
  `ros.*` keys give the defaults of `scan_topic`, `scan_fragments`, `wheel_topic`,
  `wheel_type`, `wheel_left_field`, `wheel_right_field`, `wheel_units`, `reset_topic` and
  `reset_gap_s`.
- `class_topic` (`std_msgs/Int8`, the most probable class), `probabilities_topic`
  (`std_msgs/Float32MultiArray`, one per class in the bundle's order), `decision_topic`
  (`std_msgs/Int8`, the held decision): default `/svae_lab/class`, `/svae_lab/probabilities`,
  `/svae_lab/decision`.
- `threads` (ONNX Runtime's, 1), `latency_log` (a CSV of each scan's
  stamp and latency; empty: none), `log_every` (a latency summary every this many scans, 100).
The scan subscriber has `queue_size=1` (a late scan is dropped, never queued behind; with
`scan_fragments: assemble`, `core.FRAGMENT_QUEUE`, since a dropped fragment loses its
revolution), the wheel and reset subscribers keep a few messages. Scans are scored at the
robot's system rate (those between two steps are skipped, as the importer skips them), each with
what `stream.ScanStream` says.
A scan's latency is from its callback's start to its three outputs published. What the node
does with each message is `ros.core.NodeCore`'s, shared with the ROS 2 node (`svae_lab.ros2`).
"""

from __future__ import annotations

import gc
import os
import sys
import time
from pathlib import Path

from svae_lab.core.config import ConfigError
from svae_lab.core.robot import RobotConfig
from svae_lab.data.ros_messages import BagError, normalise_type
from svae_lab.deploy.bundle import BundleError
from svae_lab.deploy.detector import Detector
from svae_lab.ros.core import (
    ROBOT_KEYS,
    LatencyLog,
    NodeCore,
    ScanMessage,
    robot_with_overrides,
    wheels_line,
)

NODE_NAME = "svae_lab_detector"
OUTPUT_TOPICS = {
    "class_topic": "/svae_lab/class",
    "probabilities_topic": "/svae_lab/probabilities",
    "decision_topic": "/svae_lab/decision",
}


def import_rospy():
    try:
        import rospy
    except ImportError as error:
        sys.exit(
            f"svae_lab.ros: cannot import rospy ({error}). Install ROS 1 (the Debian packages of "
            "scripts/system-packages.txt) and run `make ros-bridge` (a runtime-only install: "
            "`python -m svae_lab.ros.bridge`), which links the system's rospy into this environment"
        )
    return rospy


def robot_from_parameters(rospy, detector: Detector) -> RobotConfig:
    """The robot config, with the `ros.*` keys the parameter server overrides."""
    overrides = {
        key: rospy.get_param(f"~{key}") for key in ROBOT_KEYS if rospy.has_param(f"~{key}")
    }
    return robot_with_overrides(
        detector, rospy.get_param("~robot", None), overrides, "parameter ~robot"
    )


def main() -> None:
    rospy = import_rospy()
    from roslib.message import get_message_class
    from sensor_msgs.msg import LaserScan
    from std_msgs import msg as std_msgs
    from std_msgs.msg import Empty, Float32MultiArray, Int8

    try:
        rospy.init_node(NODE_NAME)
    except OSError as error:
        master = os.environ.get("ROS_MASTER_URI", "http://localhost:11311")
        sys.exit(f"svae_lab.ros: no ROS master at ROS_MASTER_URI={master} ({error}); start roscore")
    bundle = rospy.get_param("~bundle", "")
    if not bundle:
        rospy.logfatal("parameter ~bundle is not set: give the bundle folder (_bundle:=PATH)")
        sys.exit(2)
    try:
        detector = Detector(Path(bundle), threads=int(rospy.get_param("~threads", 1)))
        robot = robot_from_parameters(rospy, detector)
    except (BundleError, ConfigError, ValueError) as error:  # ValueError: a ~threads not a number
        rospy.logfatal(str(error))
        sys.exit(2)
    ros = robot.ros
    core = NodeCore(detector, robot, warn=rospy.logwarn, error=rospy.logerr)
    wheel_type = normalise_type(ros.wheel_type).replace("/msg/", "/")
    wheel_class = get_message_class(wheel_type) if ros.wheel_topic is not None else None
    if ros.wheel_topic is not None and wheel_class is None:
        rospy.logfatal(f"~wheel_type {wheel_type}: no such message type in this ROS install")
        sys.exit(2)
    outputs = {key: rospy.get_param(f"~{key}", default) for key, default in OUTPUT_TOPICS.items()}
    # Outputs queue enough not to drop any when a subscriber is briefly slow.
    publish_class = rospy.Publisher(outputs["class_topic"], Int8, queue_size=100)
    publish_probs = rospy.Publisher(
        outputs["probabilities_topic"], Float32MultiArray, queue_size=100
    )
    publish_decision = rospy.Publisher(outputs["decision_topic"], Int8, queue_size=100)
    publishers = (publish_class, publish_probs, publish_decision)
    answer_messages = core.answer_messages(std_msgs)
    latency = LatencyLog(
        rospy.loginfo, rospy.get_param("~latency_log", ""), int(rospy.get_param("~log_every", 100))
    )
    stop_reason: list[str] = []

    def on_wheel(message) -> None:
        stamp = message.header.stamp.to_nsec() if hasattr(message, "header") else None
        core.on_wheel(message, stamp)

    def on_reset(_message) -> None:
        core.on_reset()

    def on_scan(message) -> None:
        start = time.perf_counter()
        stamp = message.header.stamp.to_nsec()
        scan = ScanMessage(
            stamp, message.ranges, message.angle_min, message.angle_increment,
            message.range_min, message.range_max,
        )  # fmt: skip
        try:
            answer = core.on_scan(scan)
        except BagError as error:  # the scanner is not the bundle's: nothing can be scored
            stop_reason.append(str(error))
            rospy.signal_shutdown(str(error))
            return
        if answer is None:
            return
        for publisher, output in zip(publishers, answer_messages(answer), strict=True):
            publisher.publish(output)
        latency.add(stamp, time.perf_counter() - start)

    # What is loaded by now (torch, ONNX Runtime, the bundle) goes to the permanent generation,
    # so a full collection during a scan walks only what scans make (docs/how-to/ros-node.md).
    gc.freeze()
    if ros.wheel_topic is not None:  # a LiDAR-only robot (ros.wheel_topic: null): scans alone
        rospy.Subscriber(ros.wheel_topic, wheel_class, on_wheel, queue_size=10)
    if ros.reset_topic:
        rospy.Subscriber(ros.reset_topic, Empty, on_reset, queue_size=10)
    # A large buffer, so that queue_size=1 drops old scans instead of reading them late.
    rospy.Subscriber(
        ros.scan_topic, LaserScan, on_scan, queue_size=core.scan_queue, buff_size=2**24
    )
    rospy.loginfo(
        f"bundle {bundle} ({detector.spec.method}, robot {robot.name}): scans on "
        f"{ros.scan_topic}, {wheels_line(ros, wheel_type)}, resets on "
        f"{ros.reset_topic}; publishing {', '.join(outputs.values())}"
    )
    rospy.on_shutdown(latency.close)
    rospy.spin()
    if stop_reason:
        print(f"svae_lab.ros: stopped: {stop_reason[0]}", file=sys.stderr)
        sys.exit(1)
