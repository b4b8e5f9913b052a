"""Per-scan latency of the ROS detector node, for one or more bundles, on a real roscore.

    python benchmarks/ros_latency.py BUNDLE [BUNDLE ...] [--run-index 0] [--rate 1.0]
                                     [--backends auto]

Simulates one run of the default simulator for the bundles' robot, writes it as a ROS 1 bag and,
for each bundle, plays it to the node (`svae_lab.ros.demo`: roscore on a free loopback port,
roslaunch, rosbag play/record), checks the node's answers against `svae_lab.predict` and prints
the latency the node measured per scan (scan callback start → class, probabilities and decision
published): p50, p99, max, for each of `--backends` (comma-separated values of the node's
`~backend`; `native,onnxruntime` compares them on the same bag, one after the other). Needs ROS
1 and `make ros-bridge`. Name the CPU beside the figures; the latency of one scan is sensitive
to other load on the machine.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from svae_lab.data.bag_writer import write_bag
from svae_lab.deploy.bundle import read_spec
from svae_lab.robot import load_robot
from svae_lab.ros.demo import ros_unavailable, run_demo
from svae_lab.simulate.config import load_simulator
from svae_lab.simulate.drive import simulate_run


def cpu_name() -> str:
    try:
        lines = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return platform.processor() or "unknown CPU"
    names = [line.split(":", 1)[1].strip() for line in lines.splitlines() if "Model name" in line]
    return names[0] if names else "unknown CPU"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bundles", nargs="+", type=Path)
    parser.add_argument("--run-index", type=int, default=0, help="which simulated run to play")
    parser.add_argument("--rate", type=float, default=1.0, help="rosbag play's rate")
    parser.add_argument("--backends", default="auto", help="the node's ~backend, comma-separated")
    args = parser.parse_args(argv)
    if reason := ros_unavailable():
        print(f"error: {reason}", file=sys.stderr)
        return 2
    robots = {read_spec(bundle).robot.name for bundle in args.bundles}
    if len(robots) != 1:
        print(f"error: the bundles are for different robots {sorted(robots)}", file=sys.stderr)
        return 2
    robot = load_robot(robots.pop())
    work = Path(tempfile.mkdtemp(prefix="svae_lab_ros_latency."))
    run = simulate_run(robot, load_simulator("default"), args.run_index)
    bag = write_bag(run, robot, work / f"{run.run_id}.bag")
    print(
        f"{run.run_id} of the default simulator ({run.n_steps} scans at {robot.system_rate_hz:g} "
        f"Hz), played at rate {args.rate:g}; CPU: {cpu_name()}"
    )
    print(
        f"{'bundle':<28} {'method':<10} {'backend':<12} {'answered':>9} {'p50 ms':>8} "
        f"{'p99 ms':>8} {'max ms':>8}"
    )
    failed = False
    for bundle, backend in [(b, k) for b in args.bundles for k in args.backends.split(",")]:
        result = run_demo(bundle, bag, work / f"{bundle.name}-{backend}", args.rate, None, backend)
        p50, p99, worst = np.percentile(result.latency_ms, [50, 99, 100])
        method = read_spec(bundle).method
        answered = f"{len(result.latency_ms)}/{run.n_steps}"
        print(f"{bundle.name:<28} {method:<10} {backend:<12} {answered:>9} {p50:8.2f} "
              f"{p99:8.2f} {worst:8.2f}")  # fmt: skip
        for problem in result.mismatches():
            failed = True
            print(f"  MISMATCH with predict: {problem}")
    print(f"logs and outputs: {work}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
