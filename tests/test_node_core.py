"""The node core both transports share, fed the ROS 2 node's own message types without DDS:
a ROS 2 bag's messages in log order are answered as `svae_lab.predict` answers the bag."""

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from bundle_factory import make_toy_bundle
from svae_lab.data.bag_writer import write_bag
from svae_lab.data.ros_messages import stamp_ns
from svae_lab.data.runlog import read_dataset
from svae_lab.deploy import Detector
from svae_lab.robot import load_robot
from svae_lab.ros.core import NodeCore, ScanMessage, robot_with_overrides
from svae_lab.ros.demo import predicted_on_bag
from svae_lab.ros2.demo import at_scanner_rate, steps_of
from svae_lab.ros2.messages import TYPES, Float32MultiArray

ROBOT = load_robot("terrasentia")


@pytest.fixture(scope="module")
def toy_bundle(tmp_path_factory):
    path = tmp_path_factory.mktemp("bundle") / "toy"
    make_toy_bundle(path, ROBOT, seed=3)
    return path


def scan_message(message) -> ScanMessage:
    return ScanMessage(
        stamp_ns(message), message.ranges, message.angle_min, message.angle_increment,
        message.range_min, message.range_max,
    )  # fmt: skip


def test_core_answers_a_ros2_bag_like_predict(tiny_dataset, toy_bundle, tmp_path):
    run = next(r for r in read_dataset(tiny_dataset, ROBOT).runs if r.run_id == "run_0000")
    run = steps_of(run, slice(20, 40))  # a reset at the 9th step
    bag = write_bag(at_scanner_rate(run, ROBOT), ROBOT, tmp_path / "bag", ros_version=2)
    steps, predicted = predicted_on_bag(toy_bundle, bag, ROBOT, tmp_path)
    logged: list[str] = []
    core = NodeCore(Detector(toy_bundle), ROBOT, warn=logged.append, error=logged.append)
    ros, answers = ROBOT.ros, []
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            if connection.msgtype not in TYPES:
                continue
            message = TYPES[connection.msgtype].deserialize(bytes(raw))
            if connection.topic == ros.wheel_topic:
                core.on_wheel(message, stamp_ns(message))
            elif connection.topic == ros.reset_topic:
                core.on_reset()
            elif (answer := core.on_scan(scan_message(message))) is not None:
                answers.append(answer)
    assert logged == [] and core.n_scans == 8 * steps.n_steps == 160
    assert len(set(predicted["class"].tolist())) > 1  # the comparison below is not of constants
    assert [a.raw_class for a in answers] == predicted["class"].tolist()
    assert [a.decision for a in answers] == predicted["decision"].tolist()
    np.testing.assert_allclose([a.probs for a in answers], predicted["probs"], atol=1e-5)


def test_core_logs_bad_messages_once_per_interval_and_skips_them(toy_bundle):
    warnings, errors = [], []
    core = NodeCore(Detector(toy_bundle), ROBOT, warn=warnings.append, error=errors.append)
    layout_only = Float32MultiArray(data=[0.1, 0.2])  # no velocity[0]: not a JointState
    core.on_wheel(layout_only, None)
    core.on_wheel(layout_only, None)
    assert len(errors) == 1 and "/terrasentia/wheel_states message 0" in errors[0]
    assert "has no field 'velocity'" in errors[0]
    lidar = ROBOT.lidar
    scan = ScanMessage(
        10**9, np.full(lidar.n_beams, 2.0, np.float32), np.deg2rad(lidar.angle_min_deg),
        np.deg2rad(lidar.angle_increment_deg), 0.0, 30.0,
    )  # fmt: skip
    assert core.on_scan(scan) is None and core.on_scan(scan) is None
    assert len(warnings) == 1 and "message 0: not scored: no message on" in warnings[0]
    with pytest.raises(ValueError, match=r"no such robot key \['backend'\]"):
        robot_with_overrides(core.detector, None, {"backend": "native"}, "parameter robot")
    moved = robot_with_overrides(core.detector, None, {"scan_topic": "/front"}, "parameter robot")
    assert (moved.ros.scan_topic, moved.ros.wheel_topic) == ("/front", ROBOT.ros.wheel_topic)
