"""The node core both transports share, fed the ROS 2 node's own message types without DDS:
a ROS 2 bag's messages in log order are answered as `svae_lab.predict` answers the bag; a
PSENscan's fragments are joined as the importer joins them."""

from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader

from bundle_factory import make_toy_bundle
from psenscan_factory import fragments, robot_dict, write_psenscan_bag
from svae_lab.core.robot import load_robot
from svae_lab.data.bag_writer import write_bag
from svae_lab.data.ros_messages import stamp_ns
from svae_lab.data.runlog import read_dataset
from svae_lab.deploy import Detector
from svae_lab.deploy.spec import BundleError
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


# A wheeled robot with the PSENscan's fragments: the node's assembly with wheel speeds.
FRAGMENTED = load_robot(
    {
        **robot_dict("psenscan_rover"),
        "name": "psenscan_wheeled",
        "encoders": {"counts_per_rev": 64, "wheel_radius_m": 0.085},
        "ros": {
            "scan_topic": "/laser_1/scan",
            "scan_fragments": "assemble",
            "wheel_topic": "/wheel_states",
            "wheel_units": "m/s",
            "reset_topic": "/svae_lab/reset",
            "reset_gap_s": 0.6,
        },
    }
)


def fragment_message(stamp, angle, increment, ranges) -> ScanMessage:
    return ScanMessage(stamp, ranges, angle, increment, 0.1, 5.5)


@pytest.fixture(scope="module")
def fragmented_bundle(tmp_path_factory):
    path = tmp_path_factory.mktemp("bundle") / "fragmented"
    make_toy_bundle(path, FRAGMENTED, seed=1)
    return path


def test_core_assembles_fragments_as_the_importer_does(fragmented_bundle, tmp_path):
    """Begun mid-revolution, with a 1 s gap in revolution 40's fragments: three partial
    revolutions dropped (the first, and one either side of the gap), a reset after the gap, and
    every answer equal to predict's on the imported bag."""
    bag = write_psenscan_bag(
        tmp_path / "run.bag", FRAGMENTED, 90, skip=frozenset({(0, 0)}),
        gap_after=40.5, gap_ns=10**9, wheels=True,
    )  # fmt: skip
    steps, predicted = predicted_on_bag(fragmented_bundle, bag, FRAGMENTED, tmp_path)
    warnings, errors = [], []
    core = NodeCore(Detector(fragmented_bundle), FRAGMENTED, warnings.append, errors.append)
    ros, answers = FRAGMENTED.ros, []
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            if connection.topic == ros.wheel_topic:
                core.on_wheel(message, stamp_ns(message))
            elif connection.topic == ros.scan_topic:
                scan = scan_message(message)
                if (answer := core.on_scan(scan)) is not None:
                    answers.append(answer)
    assert errors == [] and core.n_scans == 6 * 90 - 1 and core.dropped_revolutions == 3
    assert len(warnings) == 1 and "/laser_1/scan: 1 incomplete revolution(s)" in warnings[0]
    assert steps.n_steps == len(answers) == 13 and steps.reset.sum() == 1
    assert len(set(predicted["class"].tolist())) > 1  # the comparison below is not of constants
    assert [a.raw_class for a in answers] == predicted["class"].tolist()
    assert [a.decision for a in answers] == predicted["decision"].tolist()
    np.testing.assert_allclose([a.probs for a in answers], predicted["probs"], atol=1e-5)


def test_a_bad_fragment_is_logged_and_assembly_resumes_at_the_next_revolution(
    fragmented_bundle, monkeypatch
):
    """A lost fragment in revolution 0 and an overlapping one in revolution 8: each an error,
    the node going on to score revolutions 1, 9 and 16 (one step per 7 revolutions at most)."""
    monkeypatch.setattr("svae_lab.ros.core.THROTTLE_S", {"warn": 0.0, "error": 0.0})
    stream = [f for i, f in enumerate(fragments(22)) if i != 2]  # revolution 0 loses its third
    overlapping = 6 * 8 + 3 - 1  # revolution 8's fourth fragment, one message earlier
    stamp, angle, increment, ranges = stream[overlapping]
    stream[overlapping] = (stamp, angle - 10 * increment, increment, ranges)
    warnings, errors = [], []
    core = NodeCore(Detector(fragmented_bundle), FRAGMENTED, warnings.append, errors.append)
    core.on_wheel(SimpleNamespace(velocity=[0.3, 0.3]), None)
    answers = [core.on_scan(fragment_message(*fragment)) for fragment in stream]
    scored = [i for i, answer in enumerate(answers) if answer is not None]
    assert scored == [6 * 1 + 5 - 1, 6 * 9 + 5 - 1, 6 * 16 + 5 - 1] and warnings == []
    assert len(errors) == 2 and all("resumes at the next revolution start" in e for e in errors)
    assert "/laser_1/scan message 2: the fragment starts at 12.5°" in errors[0]
    assert "500 beams missing" in errors[0]
    assert f"/laser_1/scan message {overlapping}: " in errors[1]
    assert "overlapping" in errors[1] and "(10 beams)" in errors[1]
    assert core.dropped_revolutions == 0  # the abandoned revolutions are errors, not drops


LIDAR_ONLY = load_robot("psenscan_rover")


def test_core_steps_a_lidar_only_robot_on_its_fragments_alone_as_predict_does(tmp_path):
    """No wheel topic, no wheel message: every answer on the fragment stream equals predict's
    on the imported bag, whose speed columns are NaN."""
    bundle = tmp_path / "lidar_only"
    make_toy_bundle(bundle, LIDAR_ONLY, seed=2)
    bag = write_psenscan_bag(tmp_path / "run.bag", LIDAR_ONLY, 90, skip=frozenset({(0, 0)}))
    steps, predicted = predicted_on_bag(bundle, bag, LIDAR_ONLY, tmp_path)
    assert np.isnan(steps.v_left).all()
    warnings, errors = [], []
    core = NodeCore(Detector(bundle), LIDAR_ONLY, warnings.append, errors.append)
    answers = []
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            assert connection.topic == LIDAR_ONLY.ros.scan_topic  # the bag holds no wheels
            message = reader.deserialize(raw, connection.msgtype)
            if (answer := core.on_scan(scan_message(message))) is not None:
                answers.append(answer)
    assert errors == [] and core.n_wheels == 0 and core.dropped_revolutions == 1
    assert steps.n_steps == len(answers) == 13
    assert len(set(predicted["class"].tolist())) > 1  # the comparison below is not of constants
    assert [a.raw_class for a in answers] == predicted["class"].tolist()
    assert [a.decision for a in answers] == predicted["decision"].tolist()
    np.testing.assert_allclose([a.probs for a in answers], predicted["probs"], atol=1e-5)


def test_a_robot_without_the_bundles_wheel_speeds_is_refused(fragmented_bundle):
    """The wheeled bundle's robot with its wheel topic gone (`ros.wheel_topic: null`)."""
    no_wheels = load_robot({**robot_dict("psenscan_rover"), "name": FRAGMENTED.name})
    with pytest.raises(BundleError, match=r"bundle takes wheel speeds, robot .* has none"):
        Detector(fragmented_bundle, robot=no_wheels)
    with pytest.raises(ValueError, match=r"ros.wheel_topic: None, but bundle .* takes wheel"):
        NodeCore(Detector(fragmented_bundle), no_wheels, print, print)
