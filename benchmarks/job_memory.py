"""Peak memory of one process that runs several training jobs in a row, as a reused worker of a
parallel sweep does (the target: the largest process of `make reproduce` ≤ 2 GB).

    python benchmarks/job_memory.py [--method svae_uni] [--jobs 3] [--batches 20]

Each case is a subprocess that calls `svae_lab.train.train` for seeds 0 … jobs-1, each job on a
budget of `--batches` training batches and one epoch (the memory of a job peaks in its first
steps, its test pass and its artefacts, not later), logging to a throw-away SQLite store. Cases:
`released`, the platform as it is (a garbage collection, then `release_freed_memory`, at the end
of each job: `svae_lab.training.allocator.released_after`), and `before`, with both made no-ops,
which is how the jobs ran before. It prints the process's peak resident memory (ru_maxrss) after
each job. The numbers computed do not depend on the case.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

JOBS = """
import os, resource, sys
import svae_lab.training.allocator as allocator
import svae_lab.train as train_module
case, method, jobs, batches = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
if case == "before":  # as the jobs ran before: no collection and no trim at a job's end
    allocator.release_freed_memory = lambda: None
    allocator.gc = type("NoCollection", (), {"collect": staticmethod(lambda: 0)})
for seed in range(jobs):
    cfg = train_module.compose_config([
        f"model={method}", f"seed={seed}", "threads=1", "trainer.max_epochs=1",
        f"trainer.limit_train_batches={batches}", "trainer.limit_val_batches=2",
        "trainer.enable_progress_bar=false",
    ])
    train_module.train(cfg)
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"PEAK {seed} {peak_mib:.0f}", flush=True)
"""


def cpu_name() -> str:
    for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
        if line.startswith("Model name:"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def peaks(case: str, method: str, jobs: int, batches: int) -> list[float]:
    """The process's peak RSS (MiB) after each of its jobs."""
    with tempfile.TemporaryDirectory(prefix="svae_lab-job-memory-") as tmp:
        env = {"MLFLOW_TRACKING_URI": f"sqlite:///{Path(tmp) / 'mlflow.db'}"}
        done = subprocess.run(
            [sys.executable, "-c", JOBS, case, method, str(jobs), str(batches)],
            capture_output=True, text=True, cwd=tmp, env={**os.environ, **env},
        )  # fmt: skip
    if done.returncode != 0:
        sys.exit(f"job_memory: case {case} failed:\n{done.stderr[-3000:]}")
    return [float(line.split()[2]) for line in done.stdout.splitlines() if line.startswith("PEAK")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--method", default="svae_uni")
    parser.add_argument("--jobs", type=int, default=3)
    parser.add_argument("--batches", type=int, default=20)
    args = parser.parse_args()
    print(
        f"{cpu_name()}; {args.jobs} {args.method} jobs in one process, {args.batches} batches each"
    )
    print(
        f"{'case':10s}" + "".join(f"  after job {j + 1:<2d}" for j in range(args.jobs)) + "  (MiB)"
    )
    for case in ("before", "released"):
        row = peaks(case, args.method, args.jobs, args.batches)
        print(f"{case:10s}" + "".join(f"  {peak:11.0f}" for peak in row))


if __name__ == "__main__":
    main()
