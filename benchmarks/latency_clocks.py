"""What the clocks cost: one Detector's steps timed three ways, side by side.

    python benchmarks/latency_clocks.py [--method svae] [--blocks 60]

`benchmarks/latency.py` reads two clocks around each step: the wall clock (`perf_counter_ns`,
a vDSO read) and the thread's CPU clock (`thread_time_ns`, a system call). This script prints
what one read of each costs, then times the same `Detector.step` (the method's bundle as
`latency.py` writes it) over rotating blocks of 200 scans in three ways:
- `cpu clock inside`: the wall-clock window holds both CPU-clock reads (latency.py before
  2026-12-17 evening);
- `cpu clock outside`: the CPU-clock reads around the wall-clock window (latency.py now);
- `wall clock only`: no CPU-clock read at all.
The first is longer by the two system calls; the last two should agree. Before and after, it
reads the wall clock in a tight loop for a second and prints how often the loop lost more than
3 µs and how much: time taken from this thread by an interrupt, the host or another process,
which lands in a step with the chance (its length) × (that rate) and sets the p99.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from latency import clock_gaps, cpu_name, seeded_bundle, simulated_scans  # benchmarks/

from svae_lab.deploy import Detector
from svae_lab.robot import load_robot

WAYS = ("cpu clock inside", "cpu clock outside", "wall clock only")
BLOCK = 200


def read_ns(clock, n: int = 200_000) -> float:
    """ns per call of `clock()` in a Python loop (the loop's own cost included)."""
    start = time.perf_counter_ns()
    for _ in range(n):
        clock()
    return (time.perf_counter_ns() - start) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--method", default="svae")
    parser.add_argument("--blocks", type=int, default=60, help="blocks of 200 scans, all ways")
    args = parser.parse_args()

    robot = load_robot("terrasentia")
    runs, ranges, speeds = simulated_scans(robot)
    wall, cpu = time.perf_counter_ns, time.thread_time_ns
    print(f"CPU: {cpu_name()}; load average before {os.getloadavg()[0]:.1f}")
    print(f"one read: perf_counter_ns {read_ns(wall):.0f} ns, thread_time_ns {read_ns(cpu):.0f} ns")
    print(f"wall-clock loop before: {clock_gaps().describe()}")
    with tempfile.TemporaryDirectory(prefix="svae_lab-clocks-") as tmp:
        bundle, _ = seeded_bundle(args.method, robot.name, runs, Path(tmp) / args.method)
        step = Detector(bundle).step
        elapsed = {way: [] for way in WAYS}
        k = 0
        for block in range(args.blocks):
            turn = block % len(WAYS)
            for way in WAYS[turn:] + WAYS[:turn]:
                for _ in range(BLOCK):
                    j, k = k % len(ranges), k + 1
                    scan, v_left, v_right = ranges[j], float(speeds[j, 0]), float(speeds[j, 1])
                    if way == "cpu clock inside":
                        start, start_cpu = wall(), cpu()
                        step(scan, v_left, v_right, t=k / robot.system_rate_hz)
                        _, took = cpu() - start_cpu, wall() - start
                    elif way == "cpu clock outside":
                        start_cpu = cpu()
                        start = wall()
                        step(scan, v_left, v_right, t=k / robot.system_rate_hz)
                        end = wall()
                        _, took = cpu() - start_cpu, end - start
                    else:
                        start = wall()
                        step(scan, v_left, v_right, t=k / robot.system_rate_hz)
                        took = wall() - start
                    elapsed[way].append(took)
    print(f"\n{args.method}: {args.blocks * BLOCK} scans each way, load average after "
          f"{os.getloadavg()[0]:.1f}; wall clock, µs")  # fmt: skip
    print(f"wall-clock loop after: {clock_gaps().describe()}")
    print("| timed with | p50 | p99 | p99.9 |")
    print("|---|---|---|---|")
    for way, times in elapsed.items():
        p50, p99, p999 = np.percentile(np.array(times) / 1e3, [50, 99, 99.9])
        print(f"| {way} | {p50:.1f} | {p99:.1f} | {p999:.1f} |")


if __name__ == "__main__":
    main()
