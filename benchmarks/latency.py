"""Latency of one scan: `Detector.step` beside eager PyTorch, and the ROS node end to end.

    python benchmarks/latency.py [--methods svae,mlp] [--scans 3000] [--ros-method svae]
                                 [--no-ros] [--markdown docs/results/latency.md]

For each method it builds the network its model config describes (`conf/model/<method>.yaml`,
sized for the robot) with seeded random weights: a dense network's time does not depend on the
values of its weights, so no trained run is needed. It writes the method's bundle as
`python -m svae_lab.export` does and times, on one thread, `--scans` calls (after a warm-up) of
- `Detector.step` on the bundle: input checks, the ONNX graph (preprocessing + network) on ONNX
  Runtime, argmax, the reset hold and debounce;
- eager PyTorch: the same graph as a torch module under `torch.inference_mode`, with the same
  input checks and decision state around it;
each call on the next scan of the tiny simulator's runs (no-return beams and all), one system
period apart. It prints the p50 and p99 in µs of wall-clock time of each, the p99 of the thread's
CPU time (without the time other processes held the core), and checks the target: the
Detector's wall-clock p99 at most a quarter of eager PyTorch's.

Then, unless `--no-ros`, the ROS node end to end: one run of the default simulator written as a
ROS 1 bag (scans at the lidar's rate, 40 Hz for TerraSentia) and played in real time to the node
on a real roscore (`svae_lab.ros.demo`: roscore on a free loopback port, roslaunch, rosbag
play/record), with the `--ros-method` bundle. The node's answers are checked against
`svae_lab.predict` and its own per-scan latency (scan callback start → class, probabilities and
decision published) printed as p50, p99 and max, against the target p99 ≤ 2 ms. Needs ROS 1 and
`make ros-bridge`. The exit status is 1 where the node answered otherwise than predict.

The CPU model is printed with the figures, and `--markdown PATH` writes them as a page
(`docs/results/latency.md`). The tails measure the machine as much as the code: other processes
on the same cores lengthen them.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import astuple, dataclass
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.robot import RobotConfig, load_robot
from svae_lab.data.bag_writer import write_bag
from svae_lab.data.features import run_features
from svae_lab.deploy import Detector
from svae_lab.deploy.bundle import read_spec
from svae_lab.deploy.decision import DecisionState
from svae_lab.deploy.detector import check_scans
from svae_lab.deploy.spec import DetectorSpec, Source
from svae_lab.export.bundle_writer import write_bundle
from svae_lab.export.graph import DetectorGraph
from svae_lab.export.preprocessing import Preprocessing
from svae_lab.models.task import TaskSpec
from svae_lab.ros.demo import ros_unavailable, run_demo
from svae_lab.simulate.benchmark import generate_runs
from svae_lab.simulate.drive import simulate_run
from svae_lab.simulate.simulator_config import load_simulator
from svae_lab.train import compose_config
from svae_lab.training.builders import build_model

WARMUP = 300
STEP_RATIO_TARGET = 0.25
"""The Detector's step p99 at most this fraction of eager PyTorch's."""
NODE_P99_TARGET_MS = 2.0
BENCHMARK_SOURCE = Source(run_id=None, git_commit="benchmark", dataset_fingerprint=None)


class EagerDetector:
    """`Detector.step` with the graph run by eager PyTorch instead of ONNX Runtime."""

    def __init__(self, graph: torch.nn.Module, spec: DetectorSpec) -> None:
        self.graph = graph.eval()
        self.spec = spec
        self.state = DecisionState(spec.decision, period_s=1.0 / spec.robot.system_rate_hz)
        self.speeds = torch.zeros(1, 2)

    def step(self, ranges, v_left, v_right, t=None, reset=False):
        scans = check_scans(ranges, self.spec.robot.n_beams, self.spec.inputs.nan_ranges, "scan")
        self.speeds[0, 0], self.speeds[0, 1] = v_left, v_right
        with torch.inference_mode():
            outputs = self.graph(torch.from_numpy(scans), self.speeds)
        probs = outputs[0][0].numpy()
        raw_class = int(probs.argmax())
        return probs, raw_class, self.state.step(raw_class, t, reset)


@dataclass(frozen=True)
class Timing:
    """One stepper's latencies per call, µs."""

    p50: float  # wall clock
    p99: float  # wall clock
    on_cpu_p99: float  # the thread's CPU time: without the time other processes held the core


@dataclass(frozen=True)
class StepRow:
    method: str
    detector: Timing
    eager: Timing

    @property
    def ratio(self) -> float:
        return self.detector.p99 / self.eager.p99

    @property
    def on_cpu_ratio(self) -> float:
        return self.detector.on_cpu_p99 / self.eager.on_cpu_p99

    def verdict(self) -> str:
        return "met" if self.ratio <= STEP_RATIO_TARGET else "NOT met"


def time_steps(step, ranges: np.ndarray, speeds: np.ndarray, period_s: float, n: int) -> Timing:
    """Per call of `step(ranges, v_left, v_right, t=…)`, cycling over the scans."""
    elapsed, on_cpu = np.empty(n), np.empty(n)
    wall, cpu = time.perf_counter_ns, time.thread_time_ns
    for i in range(-WARMUP, n):
        j = i % len(ranges)
        v_left, v_right, t = float(speeds[j, 0]), float(speeds[j, 1]), (WARMUP + i) * period_s
        # The wall clock inside the CPU clock: reading the thread's CPU clock is a system call,
        # the wall clock's is not, so the wall-clock window holds no system call of its own.
        start_cpu = cpu()
        start = wall()
        step(ranges[j], v_left, v_right, t=t)
        end = wall()
        if i >= 0:
            elapsed[i], on_cpu[i] = end - start, cpu() - start_cpu
    p50, p99 = np.percentile(elapsed, [50, 99]) / 1e3
    return Timing(p50, p99, float(np.percentile(on_cpu, 99)) / 1e3)


def method_graph(method: str, robot: RobotConfig, stats_runs) -> DetectorGraph:
    """The method's network as its config sizes it for the robot, seeded, behind preprocessing."""
    cfg = compose_config([f"model={method}", f"robot={robot.name}"])
    torch.manual_seed(0)
    network = build_model(cfg, TaskSpec.for_robot(robot, n_train=1, n_train_batches=1)).network
    x_l = np.concatenate([run_features(run, robot)[1] for run in stats_runs])
    return DetectorGraph(Preprocessing.for_robot(robot, FeatureStats.fit(x_l)), network).eval()


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=5).stdout
    except OSError:
        return platform.processor() or "unknown CPU"
    names = [line.split(":", 1)[1].strip() for line in out.splitlines() if "Model name" in line]
    return names[0] if names else platform.processor() or "unknown CPU"


def ros_node(bundle: Path, robot: RobotConfig, work: Path) -> tuple[list[str], bool]:
    """The node end to end on a real roscore: report lines, and whether it answered as
    `svae_lab.predict` does."""
    if reason := ros_unavailable():
        return [f"ROS node: not measured ({reason})"], True
    run = simulate_run(robot, load_simulator("default"), 0)
    bag = write_bag(run, robot, work / f"{run.run_id}.bag")
    result = run_demo(bundle, bag, work / "ros")
    p50, p99, worst = np.percentile(result.latency_ms, [50, 99, 100])
    verdict = "met" if p99 <= NODE_P99_TARGET_MS else "NOT met"
    mismatches = result.mismatches()
    lines = [
        f"ROS node ({read_spec(bundle).method} bundle) on a real roscore: {run.run_id} of the "
        f"default simulator played in real time, scans at {robot.lidar.rate_hz:g} Hz, scored at "
        f"{robot.system_rate_hz:g} Hz; {len(result.latency_ms)} of {run.n_steps} steps answered",
        f"end to end per scored scan: p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {worst:.2f} ms; "
        f"target p99 <= {NODE_P99_TARGET_MS:g} ms: {verdict}",
    ]
    lines += [f"MISMATCH with predict: {problem}" for problem in mismatches]
    return lines, not mismatches


def markdown(header: list[str], rows: list[StepRow], ros_lines: list[str], command: str) -> str:
    table = [
        "| method | Detector.step p50 µs | p99 µs | on-CPU p99 µs | eager PyTorch p50 µs | "
        "p99 µs | on-CPU p99 µs | p99 ratio | on-CPU p99 ratio | target |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        cells = [*astuple(row.detector), *astuple(row.eager)]
        table.append(f"| {row.method} | {' | '.join(f'{c:.1f}' for c in cells)} | "
                     f"{row.ratio:.2f} | {row.on_cpu_ratio:.2f} | {row.verdict()} |")  # fmt: skip
    return "\n".join([
        "# Latency of one scan",
        "",
        f"Written by `{command}`; rerun it to refresh this page.",
        "",
        *[f"- {line}" for line in header],
        "",
        "The wall-clock tails measure the machine as much as the code: where other processes "
        "share the cores, the scheduler's time slices set the p99.",
        "",
        "## `Detector.step` beside eager PyTorch",
        "",
        "Time per call on one thread, the same graph, input checks and decision state on both "
        "sides: wall clock, and the thread's CPU time (on-CPU: without the time other processes "
        f"held the core). Target: the Detector's wall-clock p99 at most {STEP_RATIO_TARGET:g} "
        "of eager PyTorch's.",
        "",
        *table,
        "",
        "## The ROS node end to end",
        "",
        *[f"- {line}" for line in ros_lines],
        "",
    ])  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default="svae,svae_uni,vae_mlp,mlp,pca_mlr")
    parser.add_argument("--scans", type=int, default=3000)
    parser.add_argument("--robot", default="terrasentia")
    parser.add_argument("--ros-method", default="svae", help="the bundle played to the ROS node")
    parser.add_argument("--no-ros", action="store_true", help="leave out the ROS node")
    parser.add_argument("--markdown", type=Path, help="also write the figures as a page here")
    args = parser.parse_args(argv)

    torch.set_num_threads(1)
    robot = load_robot(args.robot)
    runs = generate_runs(robot, load_simulator("tiny"))
    ranges = np.concatenate([run.ranges for run in runs]).astype(np.float32)  # (N, H)
    speeds = np.concatenate([np.stack([run.v_left, run.v_right], axis=1) for run in runs])
    period_s = 1.0 / robot.system_rate_hz
    header = [
        f"CPU: {cpu_name()} ({platform.machine()}); onnxruntime {ort.__version__}, "
        f"torch {torch.__version__}, Python {platform.python_version()}",
        f"robot {robot.name}: {robot.lidar.n_beams} beams; {args.scans} scans one at a time "
        f"({len(ranges)} simulated scans of the tiny simulator, cycled)",
        f"{os.cpu_count()} cores; load average before the runs {os.getloadavg()[0]:.1f}",
    ]
    print("\n".join(header))
    rows, agrees = [], True
    with tempfile.TemporaryDirectory(prefix="svae_lab-latency-") as tmp:
        for method in args.methods.split(","):
            graph = method_graph(method, robot, runs)
            bundle = Path(tmp) / method
            write_bundle(graph, bundle, method=method, robot=robot, source=BENCHMARK_SOURCE)
            detector = Detector(bundle, threads=1)
            eager = EagerDetector(graph, read_spec(bundle))
            row = StepRow(
                method,
                time_steps(detector.step, ranges, speeds, period_s, args.scans),
                time_steps(eager.step, ranges, speeds, period_s, args.scans),
            )
            rows.append(row)
            print(f"{method:<9} Detector.step p50 {row.detector.p50:7.1f} µs p99 "
                  f"{row.detector.p99:7.1f} (on-CPU {row.detector.on_cpu_p99:7.1f}) | eager "
                  f"PyTorch p50 {row.eager.p50:7.1f} p99 {row.eager.p99:7.1f} (on-CPU "
                  f"{row.eager.on_cpu_p99:7.1f}) | p99 ratio {row.ratio:.2f} (on-CPU "
                  f"{row.on_cpu_ratio:.2f}); target <= {STEP_RATIO_TARGET:g}: "
                  f"{row.verdict()}")  # fmt: skip
        ros_lines = ["ROS node: not measured (--no-ros)"]
        if not args.no_ros:
            if args.ros_method not in args.methods.split(","):
                graph = method_graph(args.ros_method, robot, runs)
                write_bundle(graph, Path(tmp) / args.ros_method, method=args.ros_method,
                             robot=robot, source=BENCHMARK_SOURCE)  # fmt: skip
            ros_lines, agrees = ros_node(Path(tmp) / args.ros_method, robot, Path(tmp))
        print("\n".join(ros_lines))
    header.append(f"load average after the runs {os.getloadavg()[0]:.1f}")
    print(header[-1])
    if args.markdown:
        command = "python benchmarks/latency.py " + " ".join(argv or sys.argv[1:])
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(markdown(header, rows, ros_lines, command.strip()))
        print(f"wrote {args.markdown}")
    return 0 if agrees else 1


if __name__ == "__main__":
    sys.exit(main())
