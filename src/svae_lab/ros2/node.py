"""The detector as a ROS 2 node on Cyclone DDS: a bundle scoring the scans, outputs on three topics.

    python -m svae_lab.ros2 --ros-args -p bundle:=bundles/svae [-p latency_log:=latency.csv]
    ROS_DOMAIN_ID=7 python -m svae_lab.ros2 --ros-args --params-file detector.yaml

The same node as `python -m svae_lab.ros` (ROS 1), with the same parameters
(`ros2/parameters.py`), talking ROS 2's wire protocol without rclpy: a Cyclone DDS participant
in the domain of `ROS_DOMAIN_ID`, reading `sensor_msgs/msg/LaserScan` on the robot's
`ros.scan_topic`, its `ros.wheel_type` on `ros.wheel_topic` and `std_msgs/msg/Empty` on
`ros.reset_topic`, publishing `std_msgs/msg/Int8` (class, decision) and
`std_msgs/msg/Float32MultiArray` (probabilities), with the QoS of `ros2/dds.py`. What it does
with each message is `ros.core.NodeCore`'s, as in the ROS 1 node (fragments joined with
`scan_fragments: assemble`, the scan subscription then as deep as `core.FRAGMENT_QUEUE`). One
thread waits on all three subscriptions and handles what arrived, wheels and resets before scans
(all the scans held, in order, for fragments; the newest otherwise); a scan's latency is from
its take to its three outputs written. SIGINT or SIGTERM stops it.
"""

from __future__ import annotations

import gc
import signal
import sys
import time
from pathlib import Path

from cyclonedds.domain import DomainParticipant
from cyclonedds.util import duration

from svae_lab.core.config import ConfigError
from svae_lab.data.ros_messages import BagError, normalise_type, stamp_ns
from svae_lab.deploy.bundle import BundleError
from svae_lab.deploy.detector import Detector
from svae_lab.ros.core import LatencyLog, NodeCore, ScanMessage, robot_with_overrides, wheels_line
from svae_lab.ros2 import dds, messages
from svae_lab.ros2.messages import (
    TYPES,
    WHEEL_TYPES,
    Empty,
    Float32MultiArray,
    Int8,
    LaserScan,
)
from svae_lab.ros2.parameters import ParameterError, read_parameters

POLL_S = 0.1  # how soon a signal is noticed: Python runs its handler between waits


def log(level: str, message: str) -> None:
    print(f"[{level}] [svae_lab_detector]: {message}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    try:
        parameters, overrides = read_parameters(sys.argv[1:] if argv is None else argv)
        detector = Detector(Path(parameters["bundle"]), threads=parameters["threads"])
        robot = robot_with_overrides(detector, parameters["robot"], overrides, "parameter robot")
        domain = dds.domain_id()
        for key in ("class_topic", "probabilities_topic", "decision_topic"):
            dds.dds_topic(parameters[key])
    except (ParameterError, BundleError, ConfigError, ValueError, dds.DdsError) as error:
        log("FATAL", str(error))
        return 2
    ros = robot.ros
    wheel_type = normalise_type(ros.wheel_type)
    if ros.wheel_topic is not None and wheel_type not in WHEEL_TYPES:
        log("FATAL", f"wheel_type {wheel_type}: the ROS 2 node reads {list(WHEEL_TYPES)}")
        return 2
    core = NodeCore(
        detector,
        robot,
        warn=lambda message: log("WARN", message),
        error=lambda message: log("ERROR", message),
    )
    participant = DomainParticipant(domain)
    scans = dds.subscribe(participant, ros.scan_topic, LaserScan, dds.scan_qos(core.scan_queue))
    wheels = None  # a LiDAR-only robot (ros.wheel_topic: null): scans alone
    if ros.wheel_topic is not None:
        wheels = dds.subscribe(participant, ros.wheel_topic, TYPES[wheel_type], dds.WHEEL_QOS)
    resets = (
        dds.subscribe(participant, ros.reset_topic, Empty, dds.RESET_QOS)
        if ros.reset_topic
        else None
    )
    publish_class = dds.advertise(participant, parameters["class_topic"], Int8, dds.OUTPUT_QOS)
    publish_probs = dds.advertise(
        participant, parameters["probabilities_topic"], Float32MultiArray, dds.OUTPUT_QOS
    )
    publish_decision = dds.advertise(
        participant, parameters["decision_topic"], Int8, dds.OUTPUT_QOS
    )
    publishers = (publish_class, publish_probs, publish_decision)
    answer_messages = core.answer_messages(messages)
    latency = LatencyLog(
        lambda message: log("INFO", message), parameters["latency_log"], parameters["log_every"]
    )
    waitset = dds.waitset_on(participant, [r for r in (scans, wheels, resets) if r is not None])
    stopping: list[int] = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda signum, _frame: stopping.append(signum))
    # Everything loaded by now goes to the permanent generation, so that a full collection
    # during a scan walks only what scans make (as in the ROS 1 node).
    gc.freeze()
    outputs = [parameters[key] for key in ("class_topic", "probabilities_topic", "decision_topic")]
    log(
        "INFO",
        f"bundle {parameters['bundle']} ({detector.spec.method}, robot {robot.name}), domain "
        f"{domain}: scans on {ros.scan_topic}, {wheels_line(ros, wheel_type)}, "
        f"resets on {ros.reset_topic}; publishing {', '.join(outputs)}",
    )
    status = 0
    while not stopping:
        waitset.wait(duration(seconds=POLL_S))
        for message in dds.take(wheels, 100) if wheels is not None else ():
            core.on_wheel(message, stamp_ns(message) if hasattr(message, "header") else None)
        if resets is not None and dds.take(resets, 100):
            core.on_reset()
        for message in dds.take(scans, core.scan_queue):
            start = time.perf_counter()
            scan = ScanMessage(
                stamp_ns(message), message.ranges, message.angle_min, message.angle_increment,
                message.range_min, message.range_max,
            )  # fmt: skip
            try:
                answer = core.on_scan(scan)
            except BagError as error:  # the scanner is not the bundle's: nothing can be scored
                log("FATAL", f"stopped: {error}")
                stopping.append(0)
                status = 1
                break
            if answer is None:
                continue
            for publisher, output in zip(publishers, answer_messages(answer), strict=True):
                publisher.write(output)
            latency.add(scan.stamp_ns, time.perf_counter() - start)
    latency.close()
    return status
