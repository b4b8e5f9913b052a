"""A simulated run as a ROS 2 bag, played over DDS to the ROS 2 node, its answers checked.

    python -m svae_lab.ros2.demo BUNDLE [--simulator default] [--steps 0] [--work DIR]
    python -m svae_lab.ros2.demo --train [--simulator tiny] --work DIR     # make ros2-demo

It takes the first test run of the simulated benchmark of the bundle's robot (its first
`--steps` steps; 0: all), puts the scanner's scans between the steps, so that scans come at the
lidar's rate (40 Hz for TerraSentia) as a driver publishes them, and writes that as a ROS 2 bag
(`data.bag_writer`, sqlite3). Then, in one DDS domain kept on loopback (`dds.LOOPBACK_URI`),
it starts the node (`python -m svae_lab.ros2`), subscribes to its three outputs, and starts the
player (`python -m svae_lab.ros2.player`), a separate process, which plays the scans, wheel
speeds and resets in real time once the node subscribes. Every process it starts is stopped by
its PID, also on failure. It compares the answers with `svae_lab.predict` on the bag imported as
a run (every step answered, classes and held decisions identical, probabilities to 1e-5) and
prints the end-to-end latency over the steps (p50, p99, max): a step's scan written by the
player → its decision received here, both on CLOCK_MONOTONIC.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from svae_lab.core.robot import RobotConfig, load_robot
from svae_lab.data.bag_writer import write_bag
from svae_lab.data.bags import read_bag
from svae_lab.data.runlog import RunLog, read_dataset
from svae_lab.data.splits import split_runs
from svae_lab.deploy.bundle import read_spec
from svae_lab.ros.demo import OUTPUTS, DemoResult, demo_status, predicted_on_bag, train_bundle
from svae_lab.ros.node import OUTPUT_TOPICS
from svae_lab.ros.session import DemoError, stop
from svae_lab.ros2 import dds
from svae_lab.ros2.messages import Float32MultiArray, Int8
from svae_lab.simulate.benchmark import ensure_benchmark
from svae_lab.simulate.simulator_config import load_simulator

DECISIONS = OUTPUT_TOPICS["decision_topic"]


@dataclass
class Ros2DemoResult(DemoResult):
    """`DemoResult` with `latency_ms` end to end: scan written → decision received."""

    def summary(self) -> str:
        p50, p99, worst = np.percentile(self.latency_ms, [50, 99, 100])
        return (
            f"{len(self.latency_ms)} of {self.run.n_steps} steps of {self.run.run_id} answered "
            f"over DDS; end-to-end latency (scan published → decision received) p50 {p50:.2f} "
            f"ms, p99 {p99:.2f} ms, max {worst:.2f} ms"
        )


def at_scanner_rate(run: RunLog, robot: RobotConfig) -> RunLog:
    """`run` with the scans a driver publishes between two steps (the step's scan again, at the
    lidar's period), which the node and the importer skip: the same steps come back."""
    per_step = round(robot.lidar.rate_hz / robot.system_rate_hz)
    offsets = np.arange(per_step) / robot.lidar.rate_hz  # (K,) seconds after the step
    rows = np.repeat(np.arange(run.n_steps), per_step)  # (T K,)
    first = np.tile(np.arange(per_step) == 0, run.n_steps)  # a reset marks only the step's scan
    t = (run.t[:, None] + offsets[None]).reshape(-1)
    return RunLog(
        run.run_id, t, run.ranges[rows], run.v_left[rows], run.v_right[rows], run.label[rows],
        run.reset[rows] & first,
    )  # fmt: skip


def node_environment(domain: int) -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), CYCLONEDDS_URI=dds.LOOPBACK_URI)


def play_to_node(
    bundle: Path, bag: Path, robot: RobotConfig, n_steps: int, work: Path, domain: int
) -> tuple[dict[str, list], np.ndarray, np.ndarray]:
    """Play `bag` to a fresh node in `domain`; its outputs, and the CLOCK_MONOTONIC times (ns)
    of each scan written by the player and of each decision received."""
    from cyclonedds.domain import Domain, DomainParticipant

    ros, env = robot.ros, node_environment(domain)
    work.mkdir(parents=True, exist_ok=True)
    keep = Domain(domain, dds.LOOPBACK_URI)  # this process's participant on loopback as well
    participant = DomainParticipant(domain)
    kinds = {OUTPUTS[0]: Int8, OUTPUTS[1]: Float32MultiArray, OUTPUTS[2]: Int8}
    everything = dds.Qos(dds.RELIABLE, dds.Policy.History.KeepAll)
    readers = {t: dds.subscribe(participant, t, kinds[t], everything) for t in OUTPUTS}
    received: dict[str, list] = {topic: [] for topic in OUTPUTS}
    decided_ns: list[int] = []
    processes: list[tuple[str, subprocess.Popen]] = []

    def start(name: str, command: list[str]) -> subprocess.Popen:
        with open(work / f"{name}.log", "w") as log:
            process = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT)
        processes.append((name, process))
        return process

    def check_running(what: str) -> None:
        for name, process in processes:
            if process.poll() not in (None, 0):
                raise DemoError(f"{name} exited ({process.returncode}) while {what}")

    try:
        node = start("node", [
            sys.executable, "-m", "svae_lab.ros2", "--ros-args", "-p", f"bundle:={bundle}",
            "-p", f"robot:={robot.name}", "-p", f"latency_log:={work / 'latency.csv'}",
            "-p", "log_every:=20",
        ])  # fmt: skip
        deadline = time.monotonic() + 60
        while not all(reader.get_matched_publications() for reader in readers.values()):
            check_running("starting the node")
            if node.poll() is not None or time.monotonic() > deadline:
                raise DemoError(f"the node did not publish within 60 s (see {work / 'node.log'})")
            time.sleep(0.05)
        player = start("player", [
            sys.executable, "-m", "svae_lab.ros2.player", str(bag), "--topics",
            *[t for t in (ros.scan_topic, ros.wheel_topic, ros.reset_topic) if t],
            "--wait-for-subscribers", "--delay", "0.5", "--published", str(work / "published.csv"),
        ])  # fmt: skip
        waitset = dds.waitset_on(participant, readers.values())
        last_seen = time.monotonic()
        while len(decided_ns) < n_steps:
            waitset.wait(dds.duration(milliseconds=50))
            now = time.monotonic_ns()
            for topic, reader in readers.items():
                samples = dds.take(reader, 1000)
                received[topic].extend(samples)
                if topic == DECISIONS:
                    decided_ns.extend([now] * len(samples))
                if samples:
                    last_seen = time.monotonic()
            check_running("playing the bag")
            if player.poll() is not None and time.monotonic() - last_seen > 5:
                break  # the bag is played and nothing came for a while: some steps unanswered
        player.wait(timeout=60)
        if player.returncode != 0:
            raise DemoError(f"the player exited {player.returncode} (see {work / 'player.log'})")
    finally:
        for _, process in reversed(processes):
            stop(process)
        del keep
    published = np.genfromtxt(
        work / "published.csv", delimiter=",", names=True, dtype=None, encoding="utf-8"
    )
    scans_ns = published["published_ns"][published["topic"] == ros.scan_topic]
    return received, scans_ns.astype(np.int64), np.array(decided_ns, dtype=np.int64)


def run_demo(bundle: Path, run: RunLog, work: Path, domain: int | None = None) -> Ros2DemoResult:
    """Play `run` (at the scanner's rate, as a ROS 2 bag) to the node over DDS and compare with
    `svae_lab.predict` on the bag (`domain`: ROS_DOMAIN_ID, else one of this process's own)."""
    robot = load_robot(read_spec(bundle).robot.name)
    domain = dds.domain_id() if domain is None else domain
    bag = write_bag(at_scanner_rate(run, robot), robot, work / "ros2_bag" / run.run_id, 2)
    imported = read_bag(bag, robot)
    steps, predicted = predicted_on_bag(bundle, bag, robot, work)
    received, scans_ns, decided_ns = play_to_node(
        bundle.resolve(), bag, robot, steps.n_steps, work / "dds", domain
    )
    answered = min(len(decided_ns), steps.n_steps)
    step_scans_ns = scans_ns[imported.scan_index[:answered]]
    latency_ms = (decided_ns[:answered] - step_scans_ns) / 1e6
    return Ros2DemoResult(steps, received, predicted, latency_ms, work / "dds")


def steps_of(run: RunLog, keep: slice) -> RunLog:
    """The steps `keep` of `run`, as a run of their own."""
    return replace(
        run, t=run.t[keep], ranges=run.ranges[keep], v_left=run.v_left[keep],
        v_right=run.v_right[keep], label=run.label[keep], reset=run.reset[keep],
    )  # fmt: skip


def simulated_test_run(robot: RobotConfig, simulator: str, n_steps: int = 0) -> RunLog:
    """The first test run of a simulated benchmark (its first `n_steps`; 0: all)."""
    runs = read_dataset(ensure_benchmark(robot, load_simulator(simulator)), robot).runs
    run_id = split_runs(runs, robot.n_classes).test[0]
    run = next(r for r in runs if r.run_id == run_id)
    return steps_of(run, slice(0, n_steps or None))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m svae_lab.ros2.demo", description=__doc__)
    parser.add_argument("bundle", nargs="?", type=Path, help="the bundle (or --train one)")
    parser.add_argument("--train", action="store_true", help="train and export an SVAE first")
    parser.add_argument("--simulator", default="default", help="the benchmark of the run")
    parser.add_argument("--steps", type=int, default=0, help="play the first N steps (0: all)")
    parser.add_argument("--work", type=Path, help="keep the bag, logs and outputs here")
    args = parser.parse_args(argv)
    if (args.bundle is None) == (not args.train):
        parser.error("give a BUNDLE or --train")
    work = args.work or Path(tempfile.mkdtemp(prefix="svae_lab_ros2_demo."))
    work.mkdir(parents=True, exist_ok=True)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # the finally blocks stop the node

    def demo() -> Ros2DemoResult:
        bundle = args.bundle or train_bundle(args.simulator, work)
        robot = load_robot(read_spec(bundle).robot.name)
        return run_demo(bundle, simulated_test_run(robot, args.simulator, args.steps), work)

    failures = (DemoError, dds.DdsError)
    return demo_status(demo, failures, work / "dds", "step", f"bag, logs and outputs: {work}")


if __name__ == "__main__":
    sys.exit(main())
