"""Which one-scan steps an interrupt or a context switch fell into, and what each cost them.

    python benchmarks/latency_interrupts.py [--method svae] [--scans 20000] [--cpu 1]

It writes the method's bundle as `benchmarks/latency.py` does (seeded weights, the config's
sizes), then steps a `Detector` over the tiny simulator's scans in a child process pinned to
`--cpu`, recording each step's start and end (CLOCK_MONOTONIC) and its on-CPU time, while
`perf record -a -k CLOCK_MONOTONIC` records the kernel's interrupt and scheduler tracepoints on
every core. Each step is then matched with the events of its core that fall inside it. It prints
the share of steps that took a local timer interrupt (the scheduler tick, CONFIG_HZ a second,
and other hrtimers), any interrupt, or a context switch; how much longer such a step was at the
median; what share of the slowest 1 % they make; and the percentiles of the steps that took
none: what the p99 would be without them.

Needs `perf` and read access to the tracepoints (root, or kernel.perf_event_paranoid <= -1).
benchmarks/LATENCY.md ("What bounds the p99") has what it found on this project's machine.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from latency import seeded_bundle, simulated_scans  # benchmarks/latency.py: the same network

from svae_lab.robot import load_robot

TIMER = "irq_vectors:local_timer_entry"
SWITCH = "sched:sched_switch"
EVENTS = [
    TIMER,
    "irq_vectors:call_function_entry",
    "irq_vectors:call_function_single_entry",
    "irq_vectors:reschedule_entry",
    "irq:irq_handler_entry",
    SWITCH,
]
CHILD = """
import os, sys, time, gc
import numpy as np
from svae_lab.deploy import Detector
bundle, data, out, cpu, n, period = sys.argv[1:7]
os.sched_setaffinity(0, {int(cpu)})
detector = Detector(bundle)
scans = np.load(data)
ranges, speeds = scans["ranges"], scans["speeds"]
n, period = int(n), float(period)
start, end, on_cpu = (np.zeros(n, np.int64) for _ in range(3))
wall, thread = time.monotonic_ns, time.thread_time_ns
for i in range(500):
    j = i % len(ranges)
    detector.step(ranges[j], float(speeds[j, 0]), float(speeds[j, 1]), t=i * period)
gc.collect()
for i in range(n):
    j = (500 + i) % len(ranges)
    v_left, v_right, t = float(speeds[j, 0]), float(speeds[j, 1]), (500 + i) * period
    c = thread()  # the thread clock is a system call: read outside the wall clock's window
    s = wall()
    detector.step(ranges[j], v_left, v_right, t=t)
    e = wall()
    on_cpu[i], end[i], start[i] = thread() - c, e, s
np.savez(out, start=start, end=end, on_cpu=on_cpu)
"""


def read_events(perf_data: Path, cpu: int) -> dict[str, np.ndarray]:
    """Sorted CLOCK_MONOTONIC ns of each tracepoint on `cpu`."""
    script = subprocess.run(
        ["perf", "script", "-i", str(perf_data), "-F", "cpu,time,event"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    times: dict[str, list[int]] = {name: [] for name in EVENTS}
    for line in script.splitlines():
        fields = line.split()
        if len(fields) < 3 or not fields[0].startswith("["):
            continue
        name = fields[2].rstrip(":")
        if int(fields[0].strip("[]")) == cpu and name in times:
            times[name].append(round(float(fields[1].rstrip(":")) * 1e9))
    return {name: np.sort(np.array(values, np.int64)) for name, values in times.items()}


def inside(events: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(N,) how many of `events` fall inside each step [start, end]."""
    return np.searchsorted(events, end) - np.searchsorted(events, start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--method", default="svae")
    parser.add_argument("--scans", type=int, default=20_000)
    parser.add_argument("--cpu", type=int, default=1)
    parser.add_argument("--robot", default="terrasentia")
    args = parser.parse_args()
    if shutil.which("perf") is None:
        sys.exit("perf is not installed")

    robot = load_robot(args.robot)
    runs, ranges, speeds = simulated_scans(robot)
    period_s = 1.0 / robot.system_rate_hz
    with tempfile.TemporaryDirectory(prefix="svae_lab-interrupts-") as tmp:
        tmp = Path(tmp)
        seeded_bundle(args.method, args.robot, runs, tmp / "bundle")
        np.savez(tmp / "scans.npz", ranges=ranges, speeds=speeds)
        load_before = os.getloadavg()[0]
        child = [sys.executable, "-c", CHILD, str(tmp / "bundle"), str(tmp / "scans.npz"),
                 str(tmp / "steps.npz"), str(args.cpu), str(args.scans), str(period_s)]  # fmt: skip
        perf = ["perf", "record", "-q", "-a", "-k", "CLOCK_MONOTONIC", "-o", str(tmp / "perf.data")]
        for event in EVENTS:
            perf += ["-e", event]
        subprocess.run([*perf, "--", *child], check=True)
        load_after = os.getloadavg()[0]
        with np.load(tmp / "steps.npz") as steps:
            start, end, on_cpu = steps["start"], steps["end"], steps["on_cpu"] / 1e3  # ns, µs
        events = read_events(tmp / "perf.data", args.cpu)

    timer = inside(events[TIMER], start, end) > 0
    switch = inside(events[SWITCH], start, end) > 0
    interrupt = sum(inside(times, start, end) for name, times in events.items()
                    if name != SWITCH) > 0  # fmt: skip
    clean = ~interrupt & ~switch
    slowest = on_cpu > np.percentile(on_cpu, 99)
    seconds = (end[-1] - start[0]) / 1e9
    print(f"{args.method}: {len(on_cpu)} steps pinned to CPU {args.cpu} in {seconds:.2f} s; "
          f"load average {load_before:.1f} before, {load_after:.1f} after")  # fmt: skip
    print(f"local timer interrupts on CPU {args.cpu}: {len(events[TIMER]) / seconds:.0f} a second")
    print("| steps | share | on-CPU p50 µs | on-CPU p99 µs | share of the slowest 1 % |")
    print("|---|---|---|---|---|")
    for label, mask in [
        ("all", np.ones_like(clean)),
        ("with a local timer interrupt", timer),
        ("with a local timer interrupt, no switch", timer & ~switch),
        ("with any interrupt", interrupt),
        ("with a context switch", switch),
        ("with neither", clean),
    ]:
        if not mask.any():
            print(f"| {label} | 0 % | | | |")
            continue
        p50, p99 = np.percentile(on_cpu[mask], [50, 99])
        share, of_slowest = mask.mean() * 100, (mask & slowest).sum() / slowest.sum() * 100
        print(f"| {label} | {share:.2f} % | {p50:.1f} | {p99:.1f} | {of_slowest:.0f} % |")


if __name__ == "__main__":
    main()
