"""ROS bags: the writer (run log → bag) and the reader (bag → run log), round trip and errors."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from rosbags.convert import convert
from rosbags.typesys import Stores, get_typestore

from svae_lab.core.robot import load_robot
from svae_lab.data.bag_writer import write_bag, write_messages
from svae_lab.data.bags import BagError, read_bag
from svae_lab.data.ros_messages import scan_ranges
from svae_lab.data.runlog import RunLog, read_dataset

FIELDS = ("t", "ranges", "v_left", "v_right", "label", "reset")
STORE = get_typestore(Stores.ROS1_NOETIC)
T0 = 1_700_000_000 * 10**9


def assert_same_run(expected: RunLog, actual: RunLog) -> None:
    for name in FIELDS:
        a, b = getattr(expected, name), getattr(actual, name)
        assert a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)


@pytest.mark.parametrize("robot_name", ["terrasentia", "orchard_scout"])
def test_simulated_run_round_trips_through_a_bag_exactly(
    robot_name, tiny_dataset, tiny_dataset_orchard, tmp_path
):
    robot = load_robot(robot_name)
    root = tiny_dataset if robot_name == "terrasentia" else tiny_dataset_orchard
    runs = [run for run in read_dataset(root, robot).runs if run.reset.any()][:2]
    assert runs and all(np.isinf(run.ranges).any() for run in runs)
    for run in runs:
        read = read_bag(write_bag(run, robot, tmp_path / f"{run.run_id}.bag"), robot)
        assert read.run.run_id == run.run_id
        assert_same_run(run, read.run)
        np.testing.assert_array_equal(read.scan_index, np.arange(run.n_steps))


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_bags_read_like_ros1(storage, tiny_dataset, tmp_path):
    robot = load_robot("terrasentia")
    run = read_dataset(tiny_dataset, robot).runs[0]
    ros1 = write_bag(run, robot, tmp_path / "run.bag")
    ros2 = tmp_path / f"run_{storage}"
    convert([ros1], ros2, storage, 9, None, "file", None, None, [], [], [], [])
    assert_same_run(run, read_bag(ros2, robot).run)


def test_simulate_cli_writes_the_named_run(tiny_dataset, tmp_path):
    bag = tmp_path / "demo.bag"
    command = [
        sys.executable, "-m", "svae_lab.simulate", "simulator=tiny", "--out",
        str(tmp_path / "data"), "--bag", str(bag), "--run", "run_0002",
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    robot = load_robot("terrasentia")
    run = next(r for r in read_dataset(tiny_dataset, robot).runs if r.run_id == "run_0002")
    assert_same_run(run, read_bag(bag, robot).run)


def test_rep117_ranges():
    raw = np.array([1.0, np.inf, -np.inf, np.nan, 0.01, 40.0, 0.05], dtype=np.float32)
    np.testing.assert_array_equal(
        scan_ranges(raw, range_min=0.05, range_max=30.0),
        np.array([1.0, np.inf, 0.05, np.inf, 0.05, np.inf, 0.05], dtype=np.float32),
    )


def make_run(robot, t, seed=0):
    rng = np.random.default_rng(seed)
    n = len(t)
    ranges = rng.uniform(0.2, 5.0, (n, robot.n_beams)).astype(np.float32)
    return RunLog(
        "r",
        np.asarray(t, dtype=np.float64),
        ranges,
        rng.uniform(0, 0.5, n).astype(np.float32),
        rng.uniform(0, 0.5, n).astype(np.float32),
        np.zeros(n, np.int8),
        np.zeros(n, bool),
    )


def test_a_40hz_scan_stream_becomes_steps_at_the_system_rate(tmp_path):
    robot = load_robot("terrasentia")
    rng = np.random.default_rng(1)
    t = np.arange(80) / 40.0 + rng.uniform(-0.002, 0.002, 80)  # 2 s at 40 Hz with jitter
    t[0] = 0.0
    run = make_run(robot, t)
    read = read_bag(write_bag(run, robot, tmp_path / "r.bag"), robot)
    kept = np.arange(0, 80, 8)
    np.testing.assert_array_equal(read.scan_index, kept)
    np.testing.assert_allclose(read.run.t, t[kept], atol=1e-9)
    np.testing.assert_array_equal(read.run.ranges, run.ranges[kept])
    np.testing.assert_array_equal(read.run.v_left, run.v_left[kept])


def test_a_gap_in_the_scans_marks_a_reset(tmp_path):
    robot = load_robot("terrasentia")
    t = np.arange(10) / 5.0
    t[6:] += 5.0  # the operator carried the robot for 5 s with the logger paused
    read = read_bag(write_bag(make_run(robot, t), robot, tmp_path / "r.bag"), robot)
    np.testing.assert_array_equal(read.run.reset, np.arange(10) == 6)


def write_custom_bag(path, scans, wheels, wheel_type="sensor_msgs/msg/JointState", labels=()):
    """scans: (stamp_ns, ranges, angle_min, angle_increment[, log_ns]); wheels: (stamp_ns, left,
    right), logged at their stamp; labels: (log_ns, class name)."""
    types = STORE.types
    Time, Header = types["builtin_interfaces/msg/Time"], types["std_msgs/msg/Header"]

    def header(ns):
        return Header(seq=0, stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="laser")

    messages = []
    for ns, ranges, angle_min, increment, *log_ns in scans:
        scan = types["sensor_msgs/msg/LaserScan"](
            header=header(ns), angle_min=angle_min, angle_max=0.0, angle_increment=increment,
            time_increment=0.0, scan_time=0.025, range_min=0.0, range_max=30.0,
            ranges=np.asarray(ranges, np.float32), intensities=np.zeros(0, np.float32),
        )  # fmt: skip
        messages.append(
            ((log_ns or [ns])[0], "/terrasentia/scan", "sensor_msgs/msg/LaserScan", scan)
        )
    for ns, left, right in wheels:
        wheel = types[wheel_type](
            header=header(ns), name=["l", "r"], position=np.zeros(0),
            velocity=np.array([left, right]), effort=np.zeros(0),
        )  # fmt: skip
        messages.append((ns, "/terrasentia/wheel_states", wheel_type, wheel))
    for ns, name in labels:
        label = types["std_msgs/msg/String"](data=name)
        messages.append((ns, "/svae_lab/label", "std_msgs/msg/String", label))
    return write_messages(path, messages, STORE)


HOKUYO_MIN, HOKUYO_STEP = float(np.deg2rad(-135.0)), float(np.deg2rad(0.25))


def scans_at(times_s, n_beams=1080, angle_min=HOKUYO_MIN, increment=HOKUYO_STEP):
    return [(T0 + round(t * 1e9), np.full(n_beams, 1.0), angle_min, increment) for t in times_s]


def test_wheel_alignment_latest_nearest_interpolate(tmp_path):
    base = load_robot("terrasentia")
    radius = base.encoders.wheel_radius_m
    # wheels at 10 Hz, 0.03 s after each 5 Hz scan's tenth: speeds ramp with time
    wheel_times = np.arange(0, 2.0, 0.1) + 0.03
    wheels = [(T0 + round(t * 1e9), t / radius, -t / radius) for t in wheel_times]
    bag = write_custom_bag(tmp_path / "w.bag", scans_at(np.arange(1, 9) / 5.0), wheels)
    t_scan = np.arange(1, 9) / 5.0
    expected = {
        "latest": t_scan - 0.07,  # the message 0.07 s before
        "nearest": t_scan + 0.03,  # the one 0.03 s after is nearer
        "interpolate": t_scan,  # the ramp itself
    }
    for alignment, speeds in expected.items():
        robot = dataclasses.replace(
            base, ros=dataclasses.replace(base.ros, wheel_alignment=alignment)
        )
        run = read_bag(bag, robot).run
        np.testing.assert_allclose(run.v_left, speeds, atol=1e-6, err_msg=alignment)
        np.testing.assert_allclose(run.v_right, -speeds, atol=1e-6, err_msg=alignment)


def test_geometry_errors_name_the_difference_and_the_key(tmp_path):
    robot = load_robot("terrasentia")
    wheels = [(T0, 0.0, 0.0)]
    bag = write_custom_bag(tmp_path / "a.bag", scans_at([0.0], n_beams=1081), wheels)
    with pytest.raises(BagError) as error:
        read_bag(bag, robot)
    message = str(error.value)
    assert "a.bag: topic /terrasentia/scan, message 0, field 'ranges'" in message
    assert "1081 beams" in message and "lidar.n_beams: 1080" in message
    assert "ros.scan_first_beam: 0" in message
    # with the key set, the first 1080 beams are the robot's
    first = dataclasses.replace(robot, ros=dataclasses.replace(robot.ros, scan_first_beam=0))
    assert read_bag(bag, first).run.ranges.shape == (1, 1080)

    shifted = scans_at([0.0], angle_min=float(np.deg2rad(-134.75)))
    bag = write_custom_bag(tmp_path / "b.bag", shifted, wheels)
    with pytest.raises(BagError, match=r"angle_min is .*-134\.75°.*lidar.angle_min_deg: -135.0"):
        read_bag(bag, robot)
    coarse = scans_at([0.0], increment=float(np.deg2rad(0.5)))
    bag = write_custom_bag(tmp_path / "c.bag", coarse, wheels)
    with pytest.raises(BagError, match=r"angle_increment .*0\.5°.*angle_increment_deg: 0.25"):
        read_bag(bag, robot)


def test_errors_name_bag_topic_message_and_field(tmp_path):
    robot = load_robot("terrasentia")
    wheels = [(T0, 0.1, 0.1)]
    bag = write_custom_bag(tmp_path / "stale.bag", scans_at([0.0, 0.4, 0.8]), wheels)
    expected = (
        r"stale.bag: topic /terrasentia/scan, message 2, field "
        r"'header.stamp': no message on /terrasentia/wheel_states within"
    )
    with pytest.raises(BagError, match=expected):
        read_bag(bag, robot)

    scans = scans_at([0.0, 0.2, 0.4])
    labels = [(T0, "normal"), (T0 + 300_000_000, "crash")]
    wheels = [(T0 + k * 100_000_000, 0.1, 0.1) for k in range(5)]
    bag = write_custom_bag(tmp_path / "label.bag", scans, wheels, labels=labels)
    expected = (
        r"label.bag: topic /svae_lab/label, message 1, field "
        r"'data': 'crash' is not a class"
    )
    with pytest.raises(BagError, match=expected):
        read_bag(bag, robot)

    odd = dataclasses.replace(
        robot, ros=dataclasses.replace(robot.ros, wheel_left_field="effort[0]")
    )
    bag = write_custom_bag(tmp_path / "field.bag", scans, wheels)
    expected = (
        r"field.bag: topic /terrasentia/wheel_states, message 0, "
        r"field 'effort\[0\]': effort has 0 elements"
    )
    with pytest.raises(BagError, match=expected):
        read_bag(bag, odd)

    # the third scan goes back behind the second, which falls between two steps
    backwards = [scan + (T0 + k,) for k, scan in enumerate(scans_at([0.0, 0.1, 0.05]))]
    bag = write_custom_bag(tmp_path / "order.bag", backwards, wheels)
    expected = (
        r"order.bag: topic /terrasentia/scan, message 2, field "
        r"'header.stamp': .* does not come after"
    )
    with pytest.raises(BagError, match=expected):
        read_bag(bag, robot)

    missing = dataclasses.replace(robot, ros=dataclasses.replace(robot.ros, scan_topic="/scan"))
    expected = (
        r"no topic /scan \(the robot config's ros.scan_topic\); "
        r"the bag has: .*/terrasentia/scan \(sensor_msgs/msg/LaserScan\)"
    )
    with pytest.raises(BagError, match=expected):
        read_bag(bag, missing)
