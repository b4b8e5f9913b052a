"""The detector node: its per-message logic on a bag's messages, and the node itself against a
real ROS master (roscore), fed by `rosbag play`, compared with `svae_lab.predict`."""

import ipaddress
import os
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from rosbags.highlevel import AnyReader

from bundle_factory import make_toy_bundle
from svae_lab.core.robot import load_robot
from svae_lab.data.bag_writer import write_bag
from svae_lab.data.bags import BagError, read_bag
from svae_lab.data.ros_messages import stamp_ns
from svae_lab.data.runlog import DatasetInfo, RunLog, read_dataset, write_dataset
from svae_lab.deploy import Detector
from svae_lab.deploy.decision import DecisionSettings, decide
from svae_lab.deploy.detector import ScanError
from svae_lab.predict import predict
from svae_lab.ros.demo import ros_unavailable, run_demo
from svae_lab.ros.session import netns_unavailable
from svae_lab.ros.stream import NoWheelSpeed, ScanStream

ROBOT = load_robot("terrasentia")
# A hold and a debounce, so that the resets must reach the node at the right scan.
SETTINGS = DecisionSettings(hold_s=0.6, max_gap_s=None, debounce_k=2, debounce_n=3)


@pytest.fixture(scope="module")
def test_run(tiny_dataset):
    """The simulated run with the most resets (then the most classes)."""
    runs = read_dataset(tiny_dataset, ROBOT).runs
    return max(runs, key=lambda r: (int(r.reset.sum()), len(set(r.label.tolist()))))


@pytest.fixture(scope="module")
def toy_bundle(test_run, tmp_path_factory):
    """A seeded toy bundle whose classes vary over the run and whose held (debounced) decisions
    differ from them somewhere, so that equal outputs are a real check: the first such seed."""
    root = tmp_path_factory.mktemp("bundle")
    speeds = np.stack([test_run.v_left, test_run.v_right], axis=1)
    for seed in range(20):
        path = root / f"toy_{seed}"
        make_toy_bundle(path, ROBOT, seed=seed, decision=SETTINGS)
        classes = Detector(path).predict_proba(test_run.ranges, speeds)["probs"].argmax(axis=1)
        held = decide(classes, test_run.t, test_run.reset, SETTINGS)
        if len(set(classes.tolist())) >= 2 and (held != classes).any():
            return path
    pytest.fail("no toy bundle seed in 0..19 gives varied classes on the test run")


@pytest.fixture(scope="module")
def played_run(test_run, toy_bundle, tmp_path_factory):
    """The run, its bag, and `svae_lab.predict` on it."""
    root = tmp_path_factory.mktemp("played")
    data = write_dataset(root / "data", DatasetInfo.for_robot(ROBOT), [test_run])
    predict(toy_bundle, data, root / "preds.parquet", threads=1, progress=False)
    table = pq.read_table(root / "preds.parquet").to_pandas()
    bag = write_bag(test_run, ROBOT, root / f"{test_run.run_id}.bag")
    return {"run": test_run, "bag": bag, "predicted": table}


def stream_bag(stream: ScanStream, bag) -> list[tuple[int, object]]:
    """Feed a bag's messages in log order to the node's logic; (scan index, result) of each scan."""
    ros = ROBOT.ros
    results = []
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            if connection.topic == ros.wheel_topic:
                stream.on_wheel(stamp_ns(message), *message.velocity[:2])
            elif connection.topic == ros.reset_topic:
                stream.on_reset()
            elif connection.topic == ros.scan_topic:
                result = stream.on_scan(
                    stamp_ns(message), message.ranges, message.angle_min,
                    message.angle_increment, message.range_min, message.range_max,
                )  # fmt: skip
                results.append((len(results), result))
    return results


def test_stream_of_bag_messages_decides_like_predict(played_run, toy_bundle):
    """The node's logic, fed the bag's messages in log order, equals predict step for step."""
    outputs = [result for _, result in stream_bag(ScanStream(Detector(toy_bundle), ROBOT),
                                                  played_run["bag"])]  # fmt: skip
    predicted, run = played_run["predicted"], played_run["run"]
    assert len(outputs) == run.n_steps and None not in outputs
    np.testing.assert_array_equal([o.t for o in outputs], run.t)
    np.testing.assert_array_equal([o.reset for o in outputs][1:], run.reset[1:])
    assert [o.output.raw_class for o in outputs] == predicted["class"].tolist()
    assert [o.output.decision for o in outputs] == predicted.decision.tolist()
    assert any(o.output.held for o in outputs)


def test_stream_scores_a_40hz_scanner_at_the_system_rate(test_run, toy_bundle, tmp_path):
    """Scans between two system steps are skipped, the same ones the importer skips."""
    rng = np.random.default_rng(0)
    n = 8 * 12  # 2.4 s at 40 Hz, the scans jittered by up to 2 ms
    t = np.arange(n) / 40.0 + np.r_[0.0, rng.uniform(-0.002, 0.002, n - 1)]
    scans = np.resize(test_run.ranges, (n, ROBOT.n_beams))
    speeds = np.full(n, 0.2, np.float32)
    run = RunLog("fast", t, scans, speeds, speeds, np.zeros(n, np.int8), np.zeros(n, bool))
    bag = write_bag(run, ROBOT, tmp_path / "fast.bag")
    imported = read_bag(bag, ROBOT)
    scored = [(i, r) for i, r in stream_bag(ScanStream(Detector(toy_bundle), ROBOT), bag) if r]
    assert [i for i, _ in scored] == imported.scan_index.tolist() == list(range(0, n, 8))
    np.testing.assert_array_equal([r.t for _, r in scored], imported.run.t)


def test_stream_wheels_resets_gaps_and_refused_scans(toy_bundle):
    stream = ScanStream(Detector(toy_bundle), ROBOT)
    radius = ROBOT.encoders.wheel_radius_m
    scan = np.full(ROBOT.n_beams, 1.5, np.float32)
    geometry = (np.deg2rad(-135.0), np.deg2rad(0.25), 0.0, 30.0)
    second = 1_000_000_000
    with pytest.raises(NoWheelSpeed):
        stream.on_scan(5 * second, scan, *geometry)
    stream.on_wheel(5 * second, 1.0, 2.0)
    stream.on_wheel(6 * second, 3.0, 4.0)  # stamped after the next scans: not theirs
    assert stream.wheel_speeds(5 * second + 1) == (radius, 2 * radius)
    assert stream.wheel_speeds(6 * second) == (3 * radius, 4 * radius)
    first = stream.on_scan(5 * second, scan, *geometry)
    assert (first.t, first.reset) == (0.0, False)
    assert stream.on_scan(5 * second + second // 5, scan, *geometry).reset is False
    stream.on_reset()
    assert stream.on_scan(5 * second + 2 * second // 5, scan, *geometry).reset is True
    gap = stream.on_scan(7 * second, scan, *geometry)  # 1.6 s after the last: a reset
    assert (gap.t, gap.reset) == (2.0, True)
    broken = scan.copy()
    broken[7] = np.nan  # the bundle refuses NaN (inputs.nan_ranges = reject) ...
    with pytest.raises(ScanError, match="beam 7: NaN"):
        stream.on_scan(7 * second + second // 5, broken, *geometry)
    after = stream.on_scan(7 * second + second // 5, scan, *geometry)  # ... and forgets it
    assert (after.t, after.reset) == (2.2, False)
    again = stream.on_scan(5 * second, scan, *geometry)  # the bag played again: a new run
    assert (again.t, again.reset) == (0.0, False)
    with pytest.raises(BagError, match="1079 beams"):
        stream.on_scan(8 * second, scan[:-1], *geometry)


def with_descendants(pids: list[int]) -> set[int]:
    """`pids` and every process below them, from /proc."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])  # after "pid (comm) state"
        except OSError:
            continue  # exited meanwhile
        children.setdefault(ppid, []).append(int(stat.parent.name))
    found, todo = set(), list(pids)
    while todo:
        pid = todo.pop()
        if pid not in found:
            found.add(pid)
            todo.extend(children.get(pid, []))
    return found


def tcp_listeners(net: Path) -> dict[int, str]:
    """Socket inode → local address of the TCP sockets listening in the namespace of `net`."""
    listening = {}
    for table, width in (("tcp", 4), ("tcp6", 16)):
        try:
            lines = (net / table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if fields[3] != "0A":  # TCP_LISTEN
                continue
            address, port = fields[1].split(":")
            raw = bytes.fromhex(address)  # 32-bit words in host (little-endian) order
            raw = b"".join(raw[i : i + 4][::-1] for i in range(0, width, 4))
            listening[int(fields[9])] = f"{ipaddress.ip_address(raw)}:{int(port, 16)}"
    return listening


def is_loopback(address: str) -> bool:
    ip = ipaddress.ip_address(address.rsplit(":", 1)[0])
    return ip.is_loopback or bool(getattr(ip, "ipv4_mapped", None) and ip.ipv4_mapped.is_loopback)


def listening_outside_loopback(pids: list[int]) -> tuple[list[str], int]:
    """What `pids` and their descendants listen on, in this (the host's) network namespace, on
    an address other than loopback; and how many listening sockets they hold in any namespace
    (their own), so that an empty list means something."""
    host = tcp_listeners(Path("/proc/self/net"))
    outside, anywhere = [], 0
    for pid in with_descendants(pids):
        try:
            inodes = {
                int(link[8:-1])
                for fd in Path(f"/proc/{pid}/fd").iterdir()
                if (link := os.readlink(fd)).startswith("socket:[")
            }
            own = tcp_listeners(Path(f"/proc/{pid}/net"))
            command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue  # exited meanwhile
        anywhere += len(inodes & own.keys())
        outside += [
            f"{host[inode]} ({command[:80]})"
            for inode in inodes & host.keys()
            if not is_loopback(host[inode])
        ]
    return outside, anywhere


@pytest.mark.integration
def test_node_against_a_real_master_answers_every_scan_like_predict(
    played_run, toy_bundle, tmp_path, capsys
):
    """... and nothing the demo starts listens on the host's network interfaces meanwhile."""
    if reason := ros_unavailable():
        pytest.skip(reason)
    listening = []
    result = run_demo(
        toy_bundle,
        played_run["bag"],
        tmp_path,
        on_running=lambda pids: listening.append(listening_outside_loopback(pids)),
    )
    assert result.mismatches() == [], (result.logs / "node.log").read_text()[-3000:]
    assert len(listening) == 1, "the demo did not report its ROS processes while they ran"
    outside, anywhere = listening[0]
    assert anywhere >= 5, f"only {anywhere} listening sockets found: not the ROS processes?"
    why = netns_unavailable()  # the demo runs ROS in a network namespace of its own unless:
    assert outside == [], f"listening outside loopback on the host ({why}): {outside}"
    assert len(result.latency_ms) == played_run["run"].n_steps
    with capsys.disabled():  # the latency figures show in the suite's output
        print(f"\nROS node against roscore, the bag played in real time: {result.summary()}")


@pytest.mark.parametrize("std_msgs", ["std_msgs.msg", "svae_lab.ros2.messages"])
def test_an_answer_is_published_as_class_probabilities_and_decision(std_msgs):
    """The same three messages in ROS 1's and ROS 2's types: what both nodes publish."""
    from svae_lab.ros.core import Answer, AnswerMessages

    types = pytest.importorskip(std_msgs)
    answer = Answer(raw_class=2, probs=np.array([0.5, 0.125, 0.25, 0.125], np.float32), decision=1)
    raw_class, probs, decision = AnswerMessages(types, 4)(answer)
    assert isinstance(raw_class, types.Int8) and raw_class.data == 2
    assert isinstance(decision, types.Int8) and decision.data == 1
    assert isinstance(probs, types.Float32MultiArray)
    assert probs.data == [0.5, 0.125, 0.25, 0.125]
    (dimension,) = probs.layout.dim
    assert (dimension.label, dimension.size, dimension.stride) == ("class", 4, 4)
    assert probs.layout.data_offset == 0


def test_a_demo_exits_1_when_it_fails_2_on_bad_input_else_by_its_comparison(tmp_path, capsys):
    from svae_lab.deploy.bundle import BundleError
    from svae_lab.ros.demo import demo_status
    from svae_lab.ros.session import DemoError

    def raising(error):
        def demo():
            raise error

        return demo

    class Result:
        def __init__(self, problems):
            self.problems = problems

        def summary(self):
            return "3 of 3 scans answered"

        def mismatches(self):
            return self.problems

    logs = tmp_path / "ros"
    assert demo_status(raising(DemoError("the node died")), (DemoError,), logs, "scan", "") == 1
    assert capsys.readouterr().err == f"error: the node died (logs: {logs})\n"
    assert demo_status(raising(BundleError("no bundle")), (DemoError,), logs, "scan", "") == 2
    assert capsys.readouterr().err == "error: no bundle\n"
    assert demo_status(lambda: Result([]), (DemoError,), logs, "scan", "outputs: here") == 0
    out = capsys.readouterr().out
    assert "every scan answered" in out and out.endswith("outputs: here\n")
    assert demo_status(lambda: Result(["class: 1 step differs"]), (), logs, "scan", "") == 1
    assert "MISMATCH: class: 1 step differs" in capsys.readouterr().err
