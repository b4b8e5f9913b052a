"""One-scan latency of the Gemm weight layout and ONNX Runtime's prepacking, side by side.

    python benchmarks/latency_layout.py [--methods svae,vae_mlp,pca_mlr] [--blocks 100]

For each method, the seeded network of `benchmarks/latency.py` is written twice with
`write_bundle`: as export writes it now (every Gemm's constant weight stored (N, K), transB=1:
`deploy.folding.transpose_gemm_weights`) and as it was written before that pass (x_l's (H, L)
Gemm stored (K, N)). Each bundle is stepped by `Detector.step` under ONNX Runtime
(`backend="onnxruntime"`; the native loop, the default, reads neither setting) twice: in the
Detector's session (weights unpacked, ONNX Runtime's M = 1 kernels) and in a session with
ONNX Runtime's default prepacked weights, which the Detector used before. So "before" is the
old layout, packed, and "after" the new layout, unpacked: what a bundle exported before and
stepped by the old Detector costs, against one exported and stepped now.

The four are timed in one process over the same simulated scans, in blocks of `--blocks`
rounds of 100 scans each whose order rotates, so that the machine's drift and other processes
fall on all four alike; on a shared machine only these differences count, not the absolute
figures. It prints the largest difference of their probabilities from "before" and whether
every argmax agrees, then wall-clock and on-CPU percentiles in µs.
"""

from __future__ import annotations

import argparse
import gc
import os
import tempfile
import time
from pathlib import Path
from unittest import mock

import numpy as np
import onnxruntime as ort
import torch
from latency import BENCHMARK_SOURCE, cpu_name, method_graph, simulated_scans

import svae_lab.deploy.detector
import svae_lab.deploy.writer
from svae_lab.deploy import Detector
from svae_lab.deploy.writer import write_bundle
from svae_lab.robot import load_robot

UNPACKED = "session.disable_prepacking"


class PackedOptions(ort.SessionOptions):
    """ONNX Runtime's default session options: the Detector's, less its unpacked weights."""

    def add_session_config_entry(self, key: str, value: str) -> None:
        if key != UNPACKED:
            super().add_session_config_entry(key, value)


def detectors(method: str, runs, tmp: Path) -> dict[str, Detector]:
    graph, robot = method_graph(method, "terrasentia", runs)
    source = BENCHMARK_SOURCE
    write_bundle(graph.eval(), tmp / f"{method}-new", method=method, robot=robot, source=source)
    with mock.patch.object(svae_lab.deploy.writer, "transpose_gemm_weights", lambda model: False):
        write_bundle(graph.eval(), tmp / f"{method}-old", method=method, robot=robot, source=source)
    out = {}
    for name, layout, packed in [
        ("before: old layout, packed", "old", True),
        ("old layout, unpacked", "old", False),
        ("new layout, packed", "new", True),
        ("after: new layout, unpacked", "new", False),
    ]:
        options = PackedOptions if packed else ort.SessionOptions
        with mock.patch.object(svae_lab.deploy.detector.ort, "SessionOptions", options):
            out[name] = Detector(tmp / f"{method}-{layout}", threads=1, backend="onnxruntime")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--methods", default="svae,vae_mlp,pca_mlr")
    parser.add_argument("--blocks", type=int, default=100, help="rounds of 100 scans each")
    args = parser.parse_args()
    torch.set_num_threads(1)
    robot = load_robot("terrasentia")
    runs, ranges, speeds = simulated_scans(robot)
    print(f"CPU: {cpu_name()}; {os.cpu_count()} cores; onnxruntime {ort.__version__}; "
          f"load average before {os.getloadavg()[0]:.1f}")  # fmt: skip
    wall, cpu = time.perf_counter_ns, time.thread_time_ns
    n = len(ranges)
    with tempfile.TemporaryDirectory(prefix="svae_lab-layout-") as tmp:
        for method in args.methods.split(","):
            steps = detectors(method, runs, Path(tmp))
            # Every variant's probabilities over all the scans, which also warms it up.
            probs = {
                name: np.stack([d.step(ranges[i], *speeds[i]).probs for i in range(n)])
                for name, d in steps.items()
            }
            before = next(iter(probs.values()))
            names = list(steps)
            elapsed = {name: [] for name in names}
            on_cpu = {name: [] for name in names}
            gc.disable()
            for block in range(args.blocks):
                turn = block % len(names)
                for name in names[turn:] + names[:turn]:
                    step = steps[name].step
                    for j in range(100):
                        k = (block * 100 + j) % n
                        scan, v_left, v_right = ranges[k], float(speeds[k, 0]), float(speeds[k, 1])
                        start_cpu = cpu()  # outside the wall clock's window: a system call
                        start = wall()
                        step(scan, v_left, v_right)
                        end = wall()
                        on_cpu[name].append(cpu() - start_cpu)
                        elapsed[name].append(end - start)
            gc.enable()
            print(f"\n{method}: {args.blocks * 100} scans each, load average after "
                  f"{os.getloadavg()[0]:.1f}; µs")  # fmt: skip
            print("| variant | max Δp vs before | argmax agrees | wall p50 | wall p99 "
                  "| wall p99.9 | on-CPU p50 | on-CPU p99 |")  # fmt: skip
            print("|---|---|---|---|---|---|---|---|")
            for name in names:
                w, c = np.array(elapsed[name]) / 1e3, np.array(on_cpu[name]) / 1e3
                delta = np.abs(probs[name] - before).max()
                agree = (probs[name].argmax(1) == before.argmax(1)).all()
                w50, w99, w999 = np.percentile(w, [50, 99, 99.9])
                c50, c99 = np.percentile(c, [50, 99])
                print(f"| {name} | {delta:.1e} | {'yes' if agree else 'NO'} | {w50:.1f} | "
                      f"{w99:.1f} | {w999:.1f} | {c50:.1f} | {c99:.1f} |")  # fmt: skip


if __name__ == "__main__":
    main()
