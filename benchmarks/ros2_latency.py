"""End-to-end latency of the ROS 2 detector node over Cyclone DDS: scan out → decision in.

    python benchmarks/ros2_latency.py BUNDLE [--run-index 0] [--steps 0] [--simulator default]

Simulates one run of the simulator for the bundle's robot and plays it as `make ros2-demo` does
(`svae_lab.ros2.demo`): a ROS 2 bag at the scanner's rate (40 Hz for TerraSentia), the player and
the node separate processes, one DDS domain on loopback, this process receiving the outputs. It
checks the answers against `svae_lab.predict` and prints, over the answered steps, p50, p99 and
max of the end-to-end latency (the player's clock just before it writes a step's scan → this
process's clock when the decision is taken from its reader; both CLOCK_MONOTONIC) and of the
node's own (scan taken → three outputs written), with the CPU and the load average before and
after: the tails are sensitive to other load on the machine. Target: end-to-end p99 ≤ 2 ms.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from svae_lab.core.robot import load_robot
from svae_lab.deploy.bundle import read_spec
from svae_lab.ros2.demo import run_demo, steps_of
from svae_lab.simulate.drive import simulate_run
from svae_lab.simulate.simulator_config import load_simulator

TARGET_P99_MS = 2.0


def cpu_name() -> str:
    try:
        lines = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return platform.processor() or "unknown CPU"
    names = [line.split(":", 1)[1].strip() for line in lines.splitlines() if "Model name" in line]
    return names[0] if names else "unknown CPU"


def percentiles(values_ms: np.ndarray) -> str:
    p50, p99, worst = np.percentile(values_ms, [50, 99, 100])
    return f"p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {worst:.2f} ms"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bundle", type=Path)
    parser.add_argument("--run-index", type=int, default=0, help="which simulated run to play")
    parser.add_argument("--steps", type=int, default=0, help="its first N steps (0: all)")
    parser.add_argument("--simulator", default="default")
    args = parser.parse_args(argv)
    robot = load_robot(read_spec(args.bundle).robot.name)
    run = simulate_run(robot, load_simulator(args.simulator), args.run_index)
    run = steps_of(run, slice(0, args.steps or None))
    work = Path(tempfile.mkdtemp(prefix="svae_lab_ros2_latency."))
    print(
        f"{run.run_id} of the {args.simulator} simulator: {run.n_steps} steps at "
        f"{robot.system_rate_hz:g} Hz, scans at {robot.lidar.rate_hz:g} Hz, in real time; "
        f"CPU: {cpu_name()} ({os.cpu_count()} logical); load average before "
        f"{os.getloadavg()[0]:.1f}"
    )
    result = run_demo(args.bundle, run, work)
    problems = result.mismatches()
    node_ms = np.loadtxt(result.logs / "latency.csv", delimiter=",", skiprows=1, ndmin=2)[:, 1]
    print(f"bundle {args.bundle} ({read_spec(args.bundle).method}); load average after "
          f"{os.getloadavg()[0]:.1f}")  # fmt: skip
    print(f"answered: {len(result.latency_ms)}/{run.n_steps}; equal to predict: {not problems}")
    print(f"end to end (scan published → decision received): {percentiles(result.latency_ms)}")
    print(f"in the node (scan taken → outputs written):      {percentiles(node_ms)}")
    p99 = float(np.percentile(result.latency_ms, 99))
    verdict = "met" if p99 <= TARGET_P99_MS else "missed"
    print(f"target end-to-end p99 <= {TARGET_P99_MS:g} ms: {verdict} ({p99:.2f} ms)")
    for problem in problems:
        print(f"MISMATCH: {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
