"""The ROS 2 node's messages on the wire, its parameters and its topic names, without DDS traffic:
the node's Cyclone types give the very bytes `rosbags`' ROS 2 CDR serializer gives."""

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from svae_lab.core.robot import load_robot
from svae_lab.data.bag_writer import write_bag
from svae_lab.data.bags import read_bag
from svae_lab.data.runlog import read_dataset
from svae_lab.ros2 import dds
from svae_lab.ros2.demo import at_scanner_rate, steps_of
from svae_lab.ros2.messages import TYPES
from svae_lab.ros2.parameters import ParameterError, read_parameters

ROBOT = load_robot("terrasentia")
STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types


@pytest.fixture(scope="module")
def ros2_bag(tiny_dataset, tmp_path_factory):
    """A simulated run with a reset, at the scanner's rate, as a ROS 2 bag."""
    run = next(r for r in read_dataset(tiny_dataset, ROBOT).runs if r.reset.any())
    first = int(np.flatnonzero(run.reset)[0]) - 4
    run = steps_of(run, slice(first, first + 10))
    bag = write_bag(at_scanner_rate(run, ROBOT), ROBOT, tmp_path_factory.mktemp("b") / "run", 2)
    return run, bag


@pytest.mark.parametrize("msgtype", sorted(TYPES))
def test_types_have_ros2_dds_names_and_fields_in_order(msgtype):
    kind = TYPES[msgtype]
    package, _, name = msgtype.split("/")
    assert kind.__idl_typename__ == f"{package}::msg::dds_::{name}_"
    ours = [f for f in kind.__dataclass_fields__ if not f.startswith("_")]
    assert ours == [f for f in T[msgtype].__dataclass_fields__ if not f.startswith("_")]


def test_bag_messages_serialise_to_the_same_bytes(ros2_bag):
    """Every message rosbags wrote (scans, JointState wheels, resets) reads into the Cyclone type
    and serialises back to the very bytes, header `00 01 00 00` included."""
    _, bag = ros2_bag
    seen = {}
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            if connection.msgtype not in TYPES:
                continue  # the label topic (std_msgs/String) is not the node's
            message = TYPES[connection.msgtype].deserialize(bytes(raw))
            assert message.serialize() == bytes(raw), connection.topic
            seen[connection.msgtype] = seen.get(connection.msgtype, 0) + 1
    assert seen == {
        "sensor_msgs/msg/LaserScan": 80, "sensor_msgs/msg/JointState": 80, "std_msgs/msg/Empty": 1,
    }  # fmt: skip


def cdr(message, msgtype: str) -> bytes:
    return bytes(STORE.serialize_cdr(message, msgtype))


def test_hand_built_messages_serialise_like_rosbags():
    """Values where the alignment or encoding could go wrong: an odd-length frame_id before a
    float64 sequence (8-byte alignment in XCDR1), NaN and ±inf ranges, negative int8."""
    time, header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    stamp = time(sec=1_577_836_800, nanosec=999_999_999)
    ranges = np.array([0.5, np.inf, -np.inf, np.nan, 29.75], dtype=np.float32)
    scan = T["sensor_msgs/msg/LaserScan"](
        header=header(stamp=stamp, frame_id="l"), angle_min=-2.356, angle_max=2.356,
        angle_increment=0.00436, time_increment=1.7e-5, scan_time=0.025, range_min=0.02,
        range_max=30.0, ranges=ranges, intensities=np.array([1.0], dtype=np.float32),
    )  # fmt: skip
    ours = TYPES["sensor_msgs/msg/LaserScan"].deserialize(cdr(scan, "sensor_msgs/msg/LaserScan"))
    assert ours.header.stamp.nanosec == 999_999_999 and np.isnan(ours.ranges[3])
    assert ours.serialize() == cdr(scan, "sensor_msgs/msg/LaserScan")
    joints = T["sensor_msgs/msg/JointState"](
        header=header(stamp=stamp, frame_id="odd"), name=["left_wheel", "r"],
        position=np.zeros(0), velocity=np.array([1.25, -0.5]), effort=np.array([3.0]),
    )  # fmt: skip
    kind = TYPES["sensor_msgs/msg/JointState"]
    built = kind(
        header=ours.header.__class__(stamp=ours.header.stamp, frame_id="odd"),
        name=["left_wheel", "r"], position=[], velocity=[1.25, -0.5], effort=[3.0],
    )  # fmt: skip
    assert built.serialize() == cdr(joints, "sensor_msgs/msg/JointState")
    dim = T["std_msgs/msg/MultiArrayDimension"](label="class", size=4, stride=4)
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
    probs = np.array([0.7, 0.1, 0.15, 0.05], dtype=np.float32)
    array = T["std_msgs/msg/Float32MultiArray"](layout=layout, data=probs)
    ours = TYPES["std_msgs/msg/Float32MultiArray"].deserialize(
        cdr(array, "std_msgs/msg/Float32MultiArray")
    )
    assert ours.layout.dim[0].label == "class"
    assert ours.serialize() == cdr(array, "std_msgs/msg/Float32MultiArray")
    int8 = TYPES["std_msgs/msg/Int8"](data=-3).serialize()
    assert int8 == cdr(T["std_msgs/msg/Int8"](data=-3), "std_msgs/msg/Int8")


def test_scanner_rate_bag_imports_as_the_steps(ros2_bag):
    """The scans between two steps are skipped by the importer: the run's steps come back, t
    counted from the first, the reset on the same step."""
    run, bag = ros2_bag
    imported = read_bag(bag, ROBOT)
    assert imported.scan_index.tolist() == list(range(0, 80, 8))
    np.testing.assert_allclose(imported.run.t, run.t - run.t[0], atol=1e-9)
    np.testing.assert_array_equal(imported.run.ranges, run.ranges)
    assert imported.run.reset.tolist() == run.reset.tolist()
    assert imported.run.reset[4]


def test_parameters_from_arguments_and_a_parameters_file(tmp_path):
    path = tmp_path / "detector.yaml"
    path.write_text(
        "/**:\n  ros__parameters:\n    threads: 2\n    scan_topic: /front/scan\n"
        "svae_lab_detector:\n  ros__parameters:\n    bundle: bundles/svae\n    threads: 3\n"
    )
    parameters, overrides = read_parameters(
        ["--ros-args", "--params-file", str(path), "-p", "reset_gap_s:=0.4", "-p", "robot:=x"]
    )
    assert (parameters["bundle"], parameters["threads"], parameters["robot"]) == (
        "bundles/svae", 3, "x"
    )  # fmt: skip
    assert parameters["decision_topic"] == "/svae_lab/decision"
    assert overrides == {"scan_topic": "/front/scan", "reset_gap_s": 0.4}
    with pytest.raises(ParameterError, match=r"unknown parameter \['backend'\]"):
        read_parameters(["--ros-args", "-p", "bundle:=b", "-p", "backend:=native"])
    with pytest.raises(ParameterError, match="bundle is not set"):
        read_parameters(["--ros-args", "-p", "threads:=1"])
    with pytest.raises(ParameterError, match="threads: expected an integer, got 'two'"):
        read_parameters(["--ros-args", "-p", "bundle:=b", "-p", "threads:=two"])
    with pytest.raises(ParameterError, match="expected NAME:=VALUE"):
        read_parameters(["--ros-args", "-p", "bundle=b"])
    path.write_text("other_node:\n  ros__parameters:\n    bundle: b\n")
    with pytest.raises(ParameterError, match="no ros__parameters for any of"):
        read_parameters(["--ros-args", "--params-file", str(path)])


def test_topic_names_and_domain():
    assert dds.dds_topic("/terrasentia/scan") == "rt/terrasentia/scan"
    assert dds.dds_topic("scan") == "rt/scan"
    with pytest.raises(dds.DdsError, match="expected a ROS topic name"):
        dds.dds_topic("/")
    assert dds.domain_id({}) == 0 and dds.domain_id({"ROS_DOMAIN_ID": " 42 "}) == 42
    with pytest.raises(dds.DdsError, match="ROS_DOMAIN_ID='233'"):
        dds.domain_id({"ROS_DOMAIN_ID": "233"})
