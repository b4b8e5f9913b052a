"""The ROS 2 node over DDS on loopback: answering a plain Cyclone participant that publishes the
bytes rosbags serialised, and a simulated run's ROS 2 bag played at 40 Hz by a separate player
process, step for step as `svae_lab.predict` answers it."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest
from cyclonedds.domain import Domain, DomainParticipant
from rosbags.typesys import Stores, get_typestore

from bundle_factory import make_toy_bundle
from conftest import killed_at_exit
from svae_lab.core.robot import load_robot
from svae_lab.data.runlog import read_dataset
from svae_lab.deploy import Detector
from svae_lab.deploy.decision import DecisionSettings, decide
from svae_lab.ros2 import dds
from svae_lab.ros2.demo import node_environment, run_demo, steps_of
from svae_lab.ros2.messages import TYPES, Float32MultiArray, Int8

pytestmark = pytest.mark.integration
ROBOT = load_robot("terrasentia")
SETTINGS = DecisionSettings(hold_s=0.6, max_gap_s=None, debounce_k=2, debounce_n=3)
# Domains of this test process only: other DDS users of the machine are on other domains, and
# each test has its own, since a process configures a domain once.
DOMAIN = 100 + os.getpid() % 60


@pytest.fixture(scope="module")
def played(tiny_dataset):
    """Steps 20-39 of a simulated run with a reset at step 28 and more than one class."""
    run = next(r for r in read_dataset(tiny_dataset, ROBOT).runs if r.run_id == "run_0000")
    run = steps_of(run, slice(20, 40))
    assert run.reset.any() and len(set(run.label.tolist())) > 1
    return run


@pytest.fixture(scope="module")
def toy_bundle(played, tmp_path_factory):
    """A toy bundle whose classes vary over the played steps and whose held decisions differ
    from them somewhere, so that equal outputs are a real check: the first such seed."""
    root = tmp_path_factory.mktemp("bundle")
    speeds = np.stack([played.v_left, played.v_right], axis=1)
    for seed in range(30):
        path = root / f"toy_{seed}"
        make_toy_bundle(path, ROBOT, seed=seed, decision=SETTINGS)
        classes = Detector(path).predict_proba(played.ranges, speeds)["probs"].argmax(axis=1)
        held = decide(classes, played.t - played.t[0], played.reset, SETTINGS)
        if len(set(classes.tolist())) >= 2 and (held != classes).any():
            return path
    pytest.fail("no toy bundle seed in 0..29 gives varied classes on the played steps")


def test_node_answers_a_plain_participant_publishing_rosbags_bytes(played, toy_bundle, tmp_path):
    """Wheel speeds and two scans one system period apart, serialised by rosbags, published as
    such by a Cyclone participant: the node answers both, as the Detector does."""
    store, domain = get_typestore(Stores.ROS2_JAZZY), DOMAIN
    T = store.types
    keep = Domain(domain, dds.LOOPBACK_URI)
    participant = DomainParticipant(domain)
    ros = ROBOT.ros
    inputs = {
        ros.scan_topic: "sensor_msgs/msg/LaserScan",
        ros.wheel_topic: "sensor_msgs/msg/JointState",
    }
    writers = {
        topic: dds.advertise(participant, topic, TYPES[msgtype], dds.OUTPUT_QOS)
        for topic, msgtype in inputs.items()
    }
    outputs = {
        "/svae_lab/class": Int8, "/svae_lab/probabilities": Float32MultiArray,
        "/svae_lab/decision": Int8,
    }  # fmt: skip
    everything = dds.Qos(dds.RELIABLE, dds.Policy.History.KeepAll)
    readers = {t: dds.subscribe(participant, t, k, everything) for t, k in outputs.items()}
    command = [sys.executable, "-m", "svae_lab.ros2", "--ros-args", "-p", f"bundle:={toy_bundle}"]
    log = tmp_path / "node.log"
    with open(log, "w") as out, killed_at_exit([]) as processes:
        node = subprocess.Popen(
            command, env=node_environment(domain), stdout=out, stderr=subprocess.STDOUT
        )
        processes.append(node)
        dds.wait_until(
            lambda: all(w.get_matched_subscriptions() for w in writers.values())
            and all(r.get_matched_publications() for r in readers.values()),
            60, "matching the node",
        )  # fmt: skip
        time.sleep(0.3)  # the node's side of the match
        radius = ROBOT.encoders.wheel_radius_m
        header, stamp = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
        detector = Detector(toy_bundle)
        expected = []
        for step in (0, 1):
            ns = 1_577_836_800 * 10**9 + step * 200_000_000
            at = header(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="laser")
            speeds = np.array([played.v_left[step], played.v_right[step]], dtype=np.float64)
            wheel = T["sensor_msgs/msg/JointState"](
                header=at, name=["l", "r"], position=np.zeros(0), velocity=speeds / radius,
                effort=np.zeros(0),
            )  # fmt: skip
            scan = T["sensor_msgs/msg/LaserScan"](
                header=at, angle_min=float(np.float32(np.deg2rad(-135.0))), angle_max=2.356,
                angle_increment=float(np.float32(np.deg2rad(0.25))), time_increment=0.0,
                scan_time=0.025, range_min=0.0, range_max=30.0,
                ranges=played.ranges[step].astype(np.float32), intensities=np.zeros(0, np.float32),
            )  # fmt: skip
            for topic, message in ((ros.wheel_topic, wheel), (ros.scan_topic, scan)):
                msgtype = inputs[topic]
                raw = bytes(store.serialize_cdr(message, msgtype))
                writers[topic].write(TYPES[msgtype].deserialize(raw))
                time.sleep(0.05)
            expected.append(detector.step(played.ranges[step], *speeds, t=0.2 * step))
        received = {topic: [] for topic in outputs}
        deadline = time.monotonic() + 10
        while len(received["/svae_lab/decision"]) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
            for topic, reader in readers.items():
                received[topic] += dds.take(reader, 10)
        node.terminate()
        node.wait(10)
    del keep
    assert len(received["/svae_lab/decision"]) == 2, log.read_text()[-2000:]
    assert [m.data for m in received["/svae_lab/class"]] == [e.raw_class for e in expected]
    assert [m.data for m in received["/svae_lab/decision"]] == [e.decision for e in expected]
    probs = np.array([m.data for m in received["/svae_lab/probabilities"]])
    np.testing.assert_allclose(probs, [e.probs for e in expected], atol=1e-6)
    layout = received["/svae_lab/probabilities"][0].layout
    assert (layout.dim[0].label, layout.dim[0].size) == ("class", ROBOT.n_classes)


@pytest.mark.slow
def test_bag_played_over_dds_answers_every_step_like_predict(played, toy_bundle, tmp_path, capsys):
    """20 steps at 40 Hz (160 scans, 140 of them skipped between steps), a reset among them."""
    result = run_demo(toy_bundle, played, tmp_path, domain=DOMAIN + 60)
    assert result.mismatches() == [], (result.logs / "node.log").read_text()[-3000:]
    assert len(result.latency_ms) == played.n_steps and (result.latency_ms > 0).all()
    held = np.array([m.data for m in result.received["/svae_lab/decision"]])
    assert (held != result.predicted["class"]).any()  # the held decisions were checked too
    with capsys.disabled():
        print(f"\nROS 2 node over Cyclone DDS, a ROS 2 bag played at 40 Hz: {result.summary()}")
