"""End-to-end latency of one scan (raw ranges in → decision out), and predict's batch throughput.

    python benchmarks/latency.py [--methods svae,mlp] [--scans 10000] [--robot terrasentia]

For each method it builds the network its model config describes (`conf/model/<method>.yaml`,
sized for the robot), with seeded random weights: a dense network's time does not depend on
the values of its weights, so no trained run is needed. It writes the method's bundle exactly as
`python -m svae_lab.export` does and times, on one thread, `--scans` calls (after a warm-up) of
- native: `svae_lab.deploy.Detector.step` on the bundle, its default: input checks, the ONNX
  graph (preprocessing + network) run by the compiled one-scan loop (`deploy/one_scan.py`),
  argmax, the reset hold and debounce (left out where the install built no loop);
- onnxruntime: the same `Detector.step` with the graph run by ONNX Runtime
  (`backend="onnxruntime"`);
- torch eager: the same graph as an eager PyTorch module under `torch.inference_mode`, with the
  same input checks and decision state around it;
each call on the next scan of simulated runs (`conf/simulator/tiny.yaml`, no-return beams and
all), with the system period as the time step. It prints p50, p99, p99.9 and the worst call in
µs of wall-clock time, the same percentiles of the thread's CPU time per call (what the code
needs while it has a core; the wall-clock tail adds the time other processes held it), the
number of garbage collections that ran while timing (0: the step allocates nothing that
survives it), and the batch throughput of `Detector.predict_proba` (what `svae_lab.predict`
calls, 4096 scans per call) on `--batch-threads` threads in scans/s. Then what the runtime costs a
robot, each in a fresh interpreter: the time to import `svae_lab.deploy` and to import it with
`Detector` (median of 5), and for each method the peak resident memory (VmHWM) of a process that
loads the bundle into a `Detector` and steps 100 scans, with the training packages it loaded
(none: tests/test_deploy_imports.py).

The wall-clock p99 and beyond measure the machine as much as the code: on a shared machine other
processes and the host take the core from the benchmark. The CPU, the load average before and
after, and before and after the runs a second of wall-clock reads in a tight loop (how often it
lost more than 3 µs, and how much: `clock_gaps`) are printed with the figures. From that rate
the last line works out the chance that a step of the SVAE's median length holds such a gap:
above 1 %, the p99 is the median plus a gap, and what the host does sets it. The default,
10 000 scans for each of the five methods, takes a few minutes, most of it svae_uni's (about
3-4 ms a scan).
"""

from __future__ import annotations

import argparse
import gc
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from svae_lab.builders import build_model
from svae_lab.data.features import FeatureStats, run_features
from svae_lab.deploy import Detector
from svae_lab.deploy.bundle import read_spec
from svae_lab.deploy.decision import DecisionState
from svae_lab.deploy.detector import check_scans
from svae_lab.deploy.graph import DetectorGraph
from svae_lab.deploy.preprocessing import Preprocessing
from svae_lab.deploy.row_program import native_available
from svae_lab.deploy.spec import DetectorSpec, Source
from svae_lab.deploy.writer import write_bundle
from svae_lab.models.base import TaskSpec
from svae_lab.robot import RobotConfig, load_robot
from svae_lab.simulate.benchmark import generate_runs
from svae_lab.simulate.config import load_simulator
from svae_lab.train import compose_config

WARMUP = 500
PERCENTILES = (50.0, 99.0, 99.9)
TRAINING_STACK = ("torch", "lightning", "mlflow", "hydra", "omegaconf", "onnx")
IMPORT_TIME = "import time; start = time.perf_counter(); {}; print(time.perf_counter() - start)"
# The child's peak RSS is VmHWM, not ru_maxrss: Linux carries the peak of the process image an
# exec replaces into ru_maxrss, so a child of this (torch-sized) process would report ours.
STEP_100 = """
import re, sys
import numpy as np
from svae_lab.deploy import Detector
detector = Detector(sys.argv[1])
ranges, speeds = np.load(sys.argv[2]), np.load(sys.argv[3])
for i in range(100):
    detector.step(ranges[i], float(speeds[i, 0]), float(speeds[i, 1]), t=i * float(sys.argv[4]))
loaded = [name for name in sys.argv[5].split(",") if name in sys.modules]
peak_kib = re.search(r"VmHWM:\\s+(\\d+) kB", open("/proc/self/status").read()).group(1)
print(int(peak_kib) / 1024, ",".join(loaded) or "none")
"""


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


def time_steps(
    step, ranges: np.ndarray, speeds: np.ndarray, period_s: float, n: int
) -> tuple[np.ndarray, np.ndarray, int]:
    """(n,) wall-clock and (n,) on-CPU seconds per call of `step(ranges, v_left, v_right, t=…)`,
    cycling over the scans, and the number of garbage collections while timing. The on-CPU time
    (the thread's CPU clock) leaves out the time the thread was preempted, i.e. what the code
    needs when it has a core to itself; it includes the two wall-clock reads (about 0.1 µs)."""
    n_scans = len(ranges)
    wall, cpu = time.perf_counter_ns, time.thread_time_ns
    for i in range(WARMUP):
        j = i % n_scans
        step(ranges[j], float(speeds[j, 0]), float(speeds[j, 1]), t=i * period_s)
    elapsed, on_cpu = np.empty(n), np.empty(n)
    gc.collect()
    collections = sum(generation["collections"] for generation in gc.get_stats())
    for i in range(n):
        j = i % n_scans
        v_left, v_right, t = float(speeds[j, 0]), float(speeds[j, 1]), (WARMUP + i) * period_s
        # The wall clock reads inside the thread clock's: reading the thread's CPU clock is a
        # system call (about 1.1 µs here, against 0.1 µs for the wall clock's vDSO read), and
        # two of them inside the wall-clock window made every step 2.2 µs longer.
        start_cpu = cpu()
        start = wall()
        step(ranges[j], v_left, v_right, t=t)
        end = wall()
        on_cpu[i], elapsed[i] = cpu() - start_cpu, end - start
    collections = sum(generation["collections"] for generation in gc.get_stats()) - collections
    return elapsed * 1e-9, on_cpu * 1e-9, collections


def summary_us(elapsed: np.ndarray) -> list[float]:
    return [*np.percentile(elapsed, PERCENTILES) * 1e6, elapsed.max() * 1e6]


def batch_throughput(detector: Detector, ranges: np.ndarray, speeds: np.ndarray) -> float:
    """Scans per second of `predict_proba` on 4096-scan batches (median of 5 passes)."""
    reps = max(1, 4096 // len(ranges) + 1)
    batch_r, batch_s = np.tile(ranges, (reps, 1))[:4096], np.tile(speeds, (reps, 1))[:4096]
    detector.predict_proba(batch_r, batch_s)
    times = []
    for _ in range(5):
        start = time.perf_counter()
        detector.predict_proba(batch_r, batch_s)
        times.append(time.perf_counter() - start)
    return len(batch_r) / float(np.median(times))


def fresh_python(*args: str) -> str:
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, check=True
    ).stdout


def import_ms(statement: str, repeats: int = 5) -> float:
    """Median wall-clock ms of `statement` in a fresh interpreter."""
    times = [float(fresh_python("-c", IMPORT_TIME.format(statement))) for _ in range(repeats)]
    return statistics.median(times) * 1e3


def footprint(bundle: Path, scans: list[Path], period_s: float) -> str:
    """`RSS MiB, loaded training packages` of a fresh process that steps the 100 `scans`
    (ranges.npy, speeds.npy)."""
    args = [str(bundle), *map(str, scans), str(period_s)]
    rss_mib, loaded = fresh_python("-c", STEP_100, *args, ",".join(TRAINING_STACK)).split()
    return f"{float(rss_mib):.1f} MiB, training packages loaded: {loaded}"


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=5).stdout
    except OSError:
        return platform.processor() or "unknown CPU"
    names = [line.split(":", 1)[1].strip() for line in out.splitlines() if "Model name" in line]
    return names[0] if names else platform.processor() or "unknown CPU"


BENCHMARK_SOURCE = Source(run_id=None, git_commit="benchmark", dataset_fingerprint=None)


@dataclass(frozen=True)
class ClockGaps:
    """What a tight loop of wall-clock reads lost: the time the host, an interrupt or another
    process took from this thread, in gaps over `over_us`."""

    over_us: float
    span_ms: float
    gaps_us: np.ndarray

    @property
    def per_ms(self) -> float:
        return len(self.gaps_us) / self.span_ms

    def chance_in(self, step_us: float) -> float:
        """The chance that a step of `step_us` holds a gap (rare gaps: length × rate)."""
        return min(1.0, step_us * self.per_ms / 1e3)

    def describe(self) -> str:
        if not len(self.gaps_us):
            return f"no gap over {self.over_us:.0f} µs in {self.span_ms / 1e3:.2f} s"
        p50, p90 = np.percentile(self.gaps_us, [50, 90])
        share = self.gaps_us.sum() / (self.span_ms * 1e3)
        return (f"{self.per_ms:.2f} gaps over {self.over_us:.0f} µs per ms, p50 {p50:.1f} µs, "
                f"p90 {p90:.1f} µs, {share:.1%} of the time")  # fmt: skip


def clock_gaps(seconds: float = 1.0, over_ns: int = 3000) -> ClockGaps:
    """Read the wall clock in a tight loop for about `seconds`; the gaps over `over_ns`."""
    n = int(seconds * 4e6)  # a few million reads, about `seconds` at 0.2-0.3 µs each
    reads = np.empty(n, np.int64)
    wall = time.perf_counter_ns
    for i in range(n):
        reads[i] = wall()
    gaps = np.diff(reads)
    span_ms = (reads[-1] - reads[0]) / 1e6
    return ClockGaps(over_ns / 1e3, span_ms, gaps[gaps > over_ns] / 1e3)


def simulated_scans(robot: RobotConfig) -> tuple[list, np.ndarray, np.ndarray]:
    """The tiny simulator's runs for the robot, with their scans and wheel speeds stacked:
    (runs, (N, H) float32 ranges in metres with +inf for no return, (N, 2) speeds)."""
    runs = generate_runs(robot, load_simulator("tiny"))
    ranges = np.concatenate([run.ranges for run in runs]).astype(np.float32)
    speeds = np.concatenate([np.stack([run.v_left, run.v_right], axis=1) for run in runs])
    return runs, ranges, speeds


def seeded_bundle(method: str, robot_name: str, runs, folder: Path) -> tuple[Path, DetectorGraph]:
    """`method_graph` written to `folder` as `python -m svae_lab.export` writes a bundle."""
    graph, robot = method_graph(method, robot_name, runs)
    write_bundle(graph.eval(), folder, method=method, robot=robot, source=BENCHMARK_SOURCE)
    return folder, graph


def method_graph(method: str, robot_name: str, stats_runs) -> tuple[DetectorGraph, RobotConfig]:
    """The method's network as its config sizes it for the robot, seeded, behind preprocessing."""
    cfg = compose_config([f"model={method}", f"robot={robot_name}"])
    robot = load_robot(cfg.robot)
    torch.manual_seed(0)
    network = build_model(cfg, TaskSpec.for_robot(robot, n_train=1, n_train_batches=1)).network
    x_l = np.concatenate([run_features(run, robot)[1] for run in stats_runs])
    return DetectorGraph(Preprocessing.for_robot(robot, FeatureStats.fit(x_l)), network), robot


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--methods", default="svae,svae_uni,vae_mlp,mlp,pca_mlr")
    parser.add_argument("--scans", type=int, default=10_000)
    parser.add_argument("--robot", default="terrasentia")
    parser.add_argument("--batch-threads", type=int, default=2)
    args = parser.parse_args()

    torch.set_num_threads(1)
    robot = load_robot(args.robot)
    runs, ranges, speeds = simulated_scans(robot)
    period_s = 1.0 / robot.system_rate_hz
    load_before = os.getloadavg()
    print(f"CPU: {cpu_name()}; {os.cpu_count()} cores; onnxruntime {ort.__version__}, "
          f"torch {torch.__version__}; load average before {load_before[0]:.1f}")  # fmt: skip
    print(f"{args.scans} scans one at a time on 1 thread ({len(ranges)} simulated scans, cycled)")
    gaps = [clock_gaps()]
    print(f"host before (a tight loop of clock reads, 1 s): {gaps[0].describe()}\n")
    rows, footprints = [], []
    with tempfile.TemporaryDirectory(prefix="svae_lab-latency-") as tmp:
        scans = [Path(tmp) / "ranges.npy", Path(tmp) / "speeds.npy"]
        np.save(scans[0], ranges[:100])
        np.save(scans[1], speeds[:100])
        for method in args.methods.split(","):
            bundle, graph = seeded_bundle(method, args.robot, runs, Path(tmp) / method)
            backends = ["native"] if native_available() else []
            steppers = [(name, Detector(bundle, threads=1, backend=name).step)
                        for name in [*backends, "onnxruntime"]]  # fmt: skip
            steppers.append(("torch eager", EagerDetector(graph, read_spec(bundle)).step))
            batch = batch_throughput(Detector(bundle, threads=args.batch_threads), ranges, speeds)
            for backend, step in steppers:
                elapsed, on_cpu, collections = time_steps(
                    step, ranges, speeds, period_s, args.scans
                )
                rows.append([method, backend, *summary_us(elapsed), *summary_us(on_cpu)[:3]])
                rows[-1] += [collections, batch if backend == "onnxruntime" else None]
            footprints.append((method, footprint(bundle, scans, period_s)))
        imports = [
            import_ms("import svae_lab.deploy"),
            import_ms("from svae_lab.deploy import Detector"),
        ]
    load_after = os.getloadavg()[0]
    gaps.append(clock_gaps())
    print("| method | backend | p50 µs | p99 µs | p99.9 µs | worst µs | on-CPU p50 µs | "
          "on-CPU p99 µs | on-CPU p99.9 µs | GC runs | "
          f"predict scans/s ({args.batch_threads} threads) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for method, backend, *figures, collections, throughput in rows:
        cells = [f"{value:.1f}" if value < 1000 else f"{value:,.0f}" for value in figures]
        cells.append(str(collections))
        cells.append(f"{throughput:,.0f}" if throughput else "")
        print(f"| {method} | {backend} | {' | '.join(cells)} |")
    print(f"\nload average after: {load_after:.1f}; host after: {gaps[1].describe()}")
    print(f"\nimport svae_lab.deploy: {imports[0]:.0f} ms; with Detector: {imports[1]:.0f} ms "
          "(fresh interpreter, median of 5)")  # fmt: skip
    for method, figures in footprints:
        print(f"{method}: a Detector after 100 scans, peak RSS {figures}")
    default = "native" if native_available() else "onnxruntime"  # what Detector(bundle) runs
    svae = [row for row in rows if row[:2] == ["svae", default]]
    if svae:
        verdict = "met" if svae[0][3] <= 50.0 else "NOT met"
        print(f"target SVAE p99 <= 50 µs end to end ({default}, wall clock): {verdict} "
              f"({svae[0][3]:.1f} µs; on-CPU p99 {svae[0][7]:.1f} µs)")  # fmt: skip
        chance = max(gap.chance_in(svae[0][2]) for gap in gaps)
        print(f"a step of the SVAE's p50 ({svae[0][2]:.1f} µs) holds one of the host's gaps with "
              f"a chance of about {chance:.1%} (the larger of before and after): "
              + ("over 1 %, so the p99 is the median plus a gap" if chance > 0.01
                 else "under 1 %, so the p99 is the code's own"))  # fmt: skip


if __name__ == "__main__":
    main()
