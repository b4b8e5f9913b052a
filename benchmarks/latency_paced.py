"""One-scan latency when scans come at the sensor's rate, not back to back.

    python benchmarks/latency_paced.py [--method svae] [--scans 400] [--rate-hz 40]
                                       [--backend auto|native|onnxruntime]

`benchmarks/latency.py` steps the Detector back to back, so its weights, code and data stay in
the caches from one scan to the next: the best case. On the robot the detector node steps once a
system period (5 Hz on TerraSentia: 200 ms; every scan of the 40 Hz lidar with `--rate-hz 40`)
and waits in between. This script writes the method's bundle as `latency.py` does and steps it
at `--rate-hz` (default: the robot's system rate), in turns of 100 scans of each way of waiting
for the next scan, `--scans` scans each (the default takes about 4 minutes at 5 Hz):
- `back to back`: no wait (latency.py's case), for the ratio;
- `sleep`: the thread sleeps until 0.2 ms before the scan is due, then spins to it (a ROS
  callback's thread blocks the same way);
- `spin`: the thread busy-waits the whole period on its core;
- `sleep, warm 1 ms before`: as `sleep`, but runs the graph once on the last inputs 1 ms before
  the scan is due (a timer could do this on the robot; it costs a second graph run per scan).
It prints wall-clock p50 / p99 / worst and the on-CPU p50 / p99 (the thread's CPU clock, read
outside the wall clock's window): when on-CPU grows with the wall clock, the code itself ran
slower (caches refilled from memory), not the thread preempted.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from latency import cpu_name, seeded_bundle, simulated_scans  # benchmarks/latency.py

from svae_lab.deploy import Detector
from svae_lab.robot import load_robot

WAYS = ("back to back", "sleep", "spin", "sleep, warm 1 ms before")
TURN = 100
SPIN_NS = 200_000  # the last 0.2 ms before a scan is spun, not slept: sleep's wake-up is late
WARM_NS = 1_000_000


def wait_until(due_ns: int, way: str, warm) -> None:
    """Wait for the scan due at `due_ns` (perf_counter_ns) the given way."""
    clock = time.perf_counter_ns
    if way == "back to back":
        return
    if way != "spin":
        lead = WARM_NS if way.startswith("sleep, warm") else SPIN_NS
        while (left := due_ns - lead - clock()) > 0:
            time.sleep(left / 1e9)
        if lead == WARM_NS:
            warm()
    while clock() < due_ns:
        pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--method", default="svae")
    parser.add_argument("--scans", type=int, default=400, help="scans for each way of waiting")
    parser.add_argument("--rate-hz", type=float, default=None, help="default: system_rate_hz")
    parser.add_argument("--backend", default="auto", help="the Detector's (deploy/one_scan.py)")
    args = parser.parse_args()

    robot = load_robot("terrasentia")
    rate_hz = args.rate_hz or robot.system_rate_hz
    runs, ranges, speeds = simulated_scans(robot)
    turns = max(1, args.scans // TURN)
    paced = (len(WAYS) - 1) * turns * TURN / rate_hz
    with tempfile.TemporaryDirectory(prefix="svae_lab-paced-") as tmp:
        bundle, _ = seeded_bundle(args.method, robot.name, runs, Path(tmp) / args.method)
        detector = Detector(bundle, backend=args.backend)
    print(f"CPU: {cpu_name()}; load average before {os.getloadavg()[0]:.1f}; {args.method}, "
          f"{turns * TURN} scans each way at {rate_hz:g} Hz (about {paced:.0f} s), "
          f"backend {detector.backend}")  # fmt: skip
    wall, cpu = time.perf_counter_ns, time.thread_time_ns
    period_ns = int(1e9 / rate_hz)
    for k in range(500):  # warm-up
        detector.step(ranges[k % len(ranges)], 0.0, 0.0, t=k / rate_hz)
    elapsed = {way: [] for way in WAYS}
    on_cpu = {way: [] for way in WAYS}
    for turn in range(turns):
        for way in WAYS[turn % len(WAYS) :] + WAYS[: turn % len(WAYS)]:
            due = wall() + period_ns
            for _ in range(TURN):
                k += 1
                j = k % len(ranges)
                scan, v_left, v_right = ranges[j], float(speeds[j, 0]), float(speeds[j, 1])
                wait_until(due, way, detector._run)  # _run: the graph on the bound buffers
                start_cpu = cpu()
                start = wall()
                detector.step(scan, v_left, v_right, t=k / rate_hz)
                end = wall()
                on_cpu[way].append(cpu() - start_cpu)
                elapsed[way].append(end - start)
                due += period_ns
    print(f"\nload average after {os.getloadavg()[0]:.1f}; µs per scan\n")
    print("| waiting for the next scan | p50 | p99 | worst | on-CPU p50 | on-CPU p99 |")
    print("|---|---|---|---|---|---|")
    for way in WAYS:
        w, c = np.array(elapsed[way]) / 1e3, np.array(on_cpu[way]) / 1e3
        print(f"| {way} | {np.median(w):.1f} | {np.percentile(w, 99):.1f} | {w.max():.1f} | "
              f"{np.median(c):.1f} | {np.percentile(c, 99):.1f} |")  # fmt: skip


if __name__ == "__main__":
    main()
