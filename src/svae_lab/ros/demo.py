"""A bag played to the detector node on a real ROS master, its answers compared with predict.

    python -m svae_lab.ros.demo BUNDLE [BAG] [--simulator default] [--work DIR] [--rate 1.0]
    python -m svae_lab.ros.demo --train [--simulator tiny] --work DIR      # make ros-demo

Without BAG it plays the first test run of the simulated benchmark of the bundle's robot (the
run split of training's defaults), written with `python -m svae_lab.simulate ... --bag`. With
`--train` instead of BUNDLE it first trains an SVAE on that benchmark (a short budget, in an
MLflow store of its own under the work folder) and exports it (`python -m svae_lab.export`).

It starts `roscore` on a free loopback port (`svae_lab.ros.session`: in a private network
namespace with only loopback where the machine allows one, so that nothing the demo starts can
be reached from outside), then `rosbag record` of the node's three outputs and the node
(`roslaunch svae_lab detector.launch`, with a per-scan latency log), waits until the
node's outputs are connected to the recorder, plays BAG's scan, wheel and reset topics with
`rosbag play --wait-for-subscribers`, waits for an answer to every scan and stops everything by
its PID (also on failure). Then it imports BAG as a run (`svae_lab.data.bags`), runs
`svae_lab.predict` on it, and compares: every scan answered, classes and held decisions
identical, probabilities equal to 1e-5; it prints the per-scan latency (p50, p99, max) measured
in the node, from the scan callback's start to its three outputs published.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from svae_lab.core.config import ConfigError
from svae_lab.core.paths import PROJECT_DIR
from svae_lab.core.robot import RobotConfig, load_robot
from svae_lab.data.bags import read_bag
from svae_lab.data.runlog import DatasetInfo, RunLog, RunLogError, read_dataset, write_dataset
from svae_lab.data.splits import split_runs
from svae_lab.deploy.bundle import BundleError, read_spec
from svae_lab.predict import predict
from svae_lab.ros.node import NODE_NAME, OUTPUT_TOPICS
from svae_lab.ros.session import DemoError, Session, play
from svae_lab.simulate import __main__ as simulate_cli
from svae_lab.simulate.benchmark import ensure_benchmark
from svae_lab.simulate.simulator_config import load_simulator

PACKAGE_PATH = PROJECT_DIR / "ros"  # the ROS package with the launch file (ros/svae_lab)
OUTPUTS = tuple(OUTPUT_TOPICS.values())


@dataclass
class DemoResult:
    run: RunLog
    received: dict[str, list]  # topic → messages, in the order the node published them
    predicted: dict[str, np.ndarray]  # predict's "class", "decision", "probs" of each step
    latency_ms: np.ndarray  # (answered scans,) as the node measured them
    logs: Path

    def mismatches(self) -> list[str]:
        """What differs between the node and predict (empty: nothing)."""
        problems = []
        n_steps = self.run.n_steps
        for topic in OUTPUTS:
            if len(self.received[topic]) != n_steps:
                problems.append(
                    f"{topic}: {len(self.received[topic])} messages for {n_steps} scans"
                )
        if problems:
            return problems
        for topic, key in ((OUTPUT_TOPICS["class_topic"], "class"),
                           (OUTPUT_TOPICS["decision_topic"], "decision")):  # fmt: skip
            node = np.array([message.data for message in self.received[topic]])
            differ = np.flatnonzero(node != self.predicted[key])
            if differ.size:
                step = int(differ[0])
                problems.append(
                    f"{topic}: {differ.size} steps differ from predict's {key}, first step {step} "
                    f"(node {node[step]}, predict {self.predicted[key][step]})"
                )
        probs = np.stack([m.data for m in self.received[OUTPUT_TOPICS["probabilities_topic"]]])
        error = float(np.abs(probs - self.predicted["probs"]).max())
        if error > 1e-5:
            problems.append(f"probabilities differ from predict's by up to {error:.2g}")
        return problems

    def summary(self) -> str:
        p50, p99, worst = np.percentile(self.latency_ms, [50, 99, 100])
        return (
            f"{len(self.latency_ms)} of {self.run.n_steps} scans of {self.run.run_id} answered; "
            f"per-scan latency p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {worst:.2f} ms"
        )


def ros_unavailable() -> str | None:
    """Why the demo cannot run here (None: it can)."""
    missing = [tool for tool in ("roscore", "rosbag", "roslaunch") if shutil.which(tool) is None]
    if missing:
        return f"ROS 1 tools {missing} are not installed (scripts/system-packages.txt)"
    try:
        import rospy  # noqa: F401
    except ImportError:
        return "rospy is not importable from this venv: run `make ros-bridge`"
    return None


def play_to_node(
    bundle: Path,
    bag: Path,
    robot: RobotConfig,
    work: Path,
    rate: float = 1.0,
    on_running: Callable[[list[int]], None] | None = None,
) -> tuple[dict[str, list], np.ndarray]:
    """Play `bag` to the node on a fresh master (`session.play`: in a private network namespace
    where possible); return its outputs and per-scan latencies. `on_running` gets the PIDs of
    the ROS processes while they all run."""
    from rosbags.highlevel import AnyReader

    ros = robot.ros
    with AnyReader([bag]) as reader:
        n_scans = sum(c.msgcount for c in reader.connections if c.topic == ros.scan_topic)
    session = Session(
        bundle=str(bundle.resolve()),
        bag=str(bag.resolve()),
        robot=robot.name,
        work=str(work.resolve()),
        rate=rate,
        node=NODE_NAME,
        outputs=list(OUTPUTS),
        inputs=[t for t in (ros.scan_topic, ros.wheel_topic, ros.reset_topic) if t],
        n_scans=n_scans,
        package_path=str(PACKAGE_PATH),
    )
    play(session, on_running)
    received: dict[str, list] = {topic: [] for topic in OUTPUTS}
    with AnyReader([work / "outputs.bag"]) as reader:
        for connection, _, raw in reader.messages():
            received[connection.topic].append(reader.deserialize(raw, connection.msgtype))
    latency = np.loadtxt(work / "latency.csv", delimiter=",", skiprows=1, ndmin=2)[:, 1]
    return received, latency


def run_demo(
    bundle: Path,
    bag: Path,
    work: Path,
    rate: float = 1.0,
    on_running: Callable[[list[int]], None] | None = None,
) -> DemoResult:
    """Play `bag` to the node and run `svae_lab.predict` on the same bag imported as a run
    (`on_running`: see `play_to_node`)."""
    robot = load_robot(read_spec(bundle).robot.name)
    run, predicted = predicted_on_bag(bundle, bag, robot, work)
    received, latency = play_to_node(bundle, bag, robot, work / "ros", rate, on_running)
    return DemoResult(run, received, predicted, latency, work / "ros")


def predicted_on_bag(
    bundle: Path, bag: Path, robot: RobotConfig, work: Path
) -> tuple[RunLog, dict[str, np.ndarray]]:
    """`bag` imported as a run (`svae_lab.data.bags`) and `svae_lab.predict`'s "class",
    "decision" and "probs" of each of its steps, with the files under `work`."""
    run = read_bag(bag, robot).run
    shutil.rmtree(work / "imported", ignore_errors=True)  # the demo's own, from an earlier call
    data = write_dataset(work / "imported", DatasetInfo.for_robot(robot), [run])
    predict(bundle, data, work / "predicted.parquet", threads=1, progress=False)
    table = pq.read_table(work / "predicted.parquet")
    return run, {
        "class": table.column("class").to_numpy(),
        "decision": table.column("decision").to_numpy(),
        "probs": np.stack(table.column("probs").to_numpy(zero_copy_only=False)),
    }


def simulated_test_bag(robot: RobotConfig, simulator: str, work: Path) -> Path:
    """The bag of the first test run of a simulated benchmark (`simulate --bag`)."""
    runs = read_dataset(ensure_benchmark(robot, load_simulator(simulator)), robot).runs
    run_id = split_runs(runs, robot.n_classes).test[0]
    bag = work / f"{run_id}.bag"
    simulate_cli.main(
        [f"robot={robot.name}", f"simulator={simulator}", "--bag", str(bag), "--run", run_id]
    )
    return bag


def train_bundle(simulator: str, work: Path, epochs: int = 20) -> Path:
    """Train an SVAE on a simulated benchmark in a store under `work`, export it as a bundle
    (reused by later calls: delete `work/bundle` to train again)."""
    from mlflow.tracking import MlflowClient

    from svae_lab.export.__main__ import ExportError, export_run

    bundle = work / "bundle"
    if (bundle / "detector.json").is_file():
        print(f"reusing the demo's bundle {bundle} (delete it to train again)")
        return bundle
    store = f"sqlite:///{(work / 'mlflow.db').resolve()}"
    command = [
        sys.executable, "-m", "svae_lab.train", "model=svae", f"data.simulator={simulator}",
        f"trainer.max_epochs={epochs}", "trainer.enable_progress_bar=false",
        f"tracking.artifact_location={(work / 'artifacts').resolve().as_uri()}",
        f"hydra.run.dir={work / 'hydra'}",
    ]  # fmt: skip
    done = subprocess.run(command, env=dict(os.environ, MLFLOW_TRACKING_URI=store), check=False)
    if done.returncode != 0:
        raise DemoError(f"training the demo's SVAE failed ({done.returncode})")
    client = MlflowClient(store)
    experiments = client.search_experiments()
    runs = client.search_runs(
        [e.experiment_id for e in experiments],
        "attributes.status = 'FINISHED'",
        order_by=["attributes.start_time DESC"],
        max_results=1,
    )
    if not runs:
        raise DemoError(f"no finished run in {store} after training")
    try:
        export_run(client, runs[0].info.run_id, bundle)
    except ExportError as error:
        raise DemoError(f"exporting the demo's SVAE failed: {error}") from None
    return bundle


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m svae_lab.ros.demo", description=__doc__)
    parser.add_argument("bundle", nargs="?", type=Path, help="the bundle (or --train one)")
    parser.add_argument(
        "--train", action="store_true", help="train and export an SVAE on the benchmark first"
    )
    parser.add_argument(
        "bag", nargs="?", type=Path, help="a ROS 1 bag of the bundle's robot (default: simulated)"
    )
    parser.add_argument("--simulator", default="default", help="the benchmark of the default bag")
    parser.add_argument("--work", type=Path, help="keep the logs and outputs here")
    parser.add_argument("--rate", type=float, default=1.0, help="rosbag play's rate (1: real time)")
    args = parser.parse_args(argv)
    if (args.bundle is None) == (not args.train):
        parser.error("give a BUNDLE or --train")
    if reason := ros_unavailable():
        print(f"error: {reason}", file=sys.stderr)
        return 2
    work = args.work or Path(tempfile.mkdtemp(prefix="svae_lab_ros_demo."))
    work.mkdir(parents=True, exist_ok=True)

    def demo() -> DemoResult:
        bundle = args.bundle or train_bundle(args.simulator, work)
        robot = load_robot(read_spec(bundle).robot.name)
        bag = args.bag or simulated_test_bag(robot, args.simulator, work)
        return run_demo(bundle, bag, work, args.rate)

    return demo_status(demo, (DemoError,), work / "ros", "scan", f"logs and outputs: {work}")


def demo_status(
    demo: Callable[[], DemoResult],
    failures: tuple[type[Exception], ...],
    logs: Path,
    answered: str,
    where: str,
) -> int:
    """Run `demo` and print its result (`print_result`) or its error: the command's exit status,
    1 for one of `failures` (its logs are in `logs`), 2 for a bundle, run log or config refused."""
    try:
        result = demo()
    except failures as error:
        print(f"error: {error} (logs: {logs})", file=sys.stderr)
        return 1
    except (BundleError, RunLogError, ConfigError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return print_result(result, answered, where)


def print_result(result, answered: str, where: str) -> int:
    """Print a demo's summary and each mismatch with predict; 1 if there is one, else 0."""
    print(result.summary())
    problems = result.mismatches()
    for problem in problems:
        print(f"MISMATCH: {problem}", file=sys.stderr)
    if not problems:
        print(
            f"every {answered} answered; classes, held decisions and probabilities equal predict's"
        )
    print(where)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
