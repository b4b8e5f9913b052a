"""The commands that read a trained run's test runs again, at season scale: how long they take
and how much memory they hold.

    python benchmarks/scale_evaluation.py [--scale 10] [--work DIR] [--source DIR]

The scaled dataset is `scale_data.py`'s (`--scale` × the default benchmark's runs, simulated
once into the benchmark cache and reused). One svae run is trained on it for one short epoch
(`--train-batches` batches: what is measured does not depend on how well it learned) with
`data.storage=mmap` (`--storage`), as a season's dataset gets it, into a scratch MLflow store
under `--work`; then each command runs in a subprocess of its own:

- `python -m svae_lab.evaluate --sweep scale corruption=blocked_sector severity=0.1` (one job);
- `python -m svae_lab.export --sweep scale --method svae --out … --verify`;
- `python -m svae_lab.predict BUNDLE DATA --out …` with that bundle, over every run.

For each it prints the wall time, the peak resident memory of the process (its `ru_maxrss`)
and a figure the command printed (the faulty kappa; the parity; predict's kappa). `--work DIR`
keeps the store and the trained run, so a second invocation measures the commands only;
`--source DIR` runs the commands from another checkout's `src/` (an older version, side by
side) on the same data, store and run.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from scale_data import cpu_name, datasets  # benchmarks/

SWEEP = "scale"


def run_measured(command: list[str], env: dict[str, str]) -> tuple[float, float, str]:
    """Run `command`; (wall seconds, peak RSS of its process in MiB, its stdout and stderr)."""
    start = time.perf_counter()
    with tempfile.TemporaryFile("w+") as output:
        process = subprocess.Popen(command, env=env, stdout=output, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(process.pid, 0)
        process.returncode = os.waitstatus_to_exitcode(status)
        elapsed = time.perf_counter() - start
        output.seek(0)
        text = output.read()
    if process.returncode:
        raise RuntimeError(
            f"{' '.join(command[:4])} … failed ({process.returncode}):\n{text[-3000:]}"
        )
    return elapsed, usage.ru_maxrss / 1024, text


def trained(
    work: Path, root: Path, batches: int, storage: str, env: dict[str, str]
) -> float | None:
    """Train the sweep's one svae run into `work` unless it is there; seconds, or None."""
    marker, made = work / "trained", f"{root.name} data.storage={storage} batches={batches}"
    if marker.is_file():
        kept = marker.read_text().strip()
        if kept != made:
            raise SystemExit(f"--work {work}: holds a run trained on {kept}, not {made}")
        return None
    command = [
        sys.executable, "-m", "svae_lab.train", "-m", "model=svae", "seed=0",
        f"data.path={root}", f"data.storage={storage}", "trainer.max_epochs=1",
        f"trainer.limit_train_batches={batches}",
        "trainer.enable_progress_bar=false", f"sweep_key={SWEEP}",
        f"tracking.artifact_location={(work / 'artifacts').as_uri()}",
        f"hydra.sweep.dir={work / 'multirun'}", "hydra.launcher.n_jobs=1",
    ]  # fmt: skip
    seconds, _, _ = run_measured(command, env)
    marker.write_text(made + "\n")
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=int, default=10, help="runs × the default (default 10)")
    parser.add_argument("--work", type=Path, help="keep the store and trained run here")
    parser.add_argument("--source", type=Path, help="run the commands from this checkout's src/")
    parser.add_argument("--train-batches", type=int, default=20, help="default 20")
    parser.add_argument(
        "--storage", default="mmap", help="the run's data.storage (default mmap; auto maps "
        "from 1 GiB of float32 scans, so not the 10 × benchmark's 0.99)"
    )  # fmt: skip
    args = parser.parse_args()

    (_, _, _), (label, root, _) = datasets(args.scale)
    work = args.work or Path(tempfile.mkdtemp(prefix="svae_lab-scale-evaluation-"))
    work.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, MLFLOW_TRACKING_URI=f"sqlite:///{work.resolve() / 'mlflow.db'}")
    env["MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR"] = "false"
    try:
        seconds = trained(work, root, args.train_batches, args.storage, env)
        if args.source is not None:
            env["PYTHONPATH"] = str((args.source / "src").resolve())
        code = f"{args.source}/src" if args.source else "this checkout"
        print(f"CPU: {cpu_name()}; data: {label} ({root.name}); commands from {code}")
        if seconds is not None:
            batches = f"1 epoch, {args.train_batches} batches, data.storage={args.storage}"
            print(f"trained one svae run ({batches}): {seconds:.0f} s")
        evaluate = [
            sys.executable, "-m", "svae_lab.evaluate", "--sweep", SWEEP,
            "corruption=blocked_sector", "severity=0.1", "skip_finished=false",
            "hydra.launcher.n_jobs=1", f"hydra.sweep.dir={work / 'evaluate'}",
        ]  # fmt: skip
        shutil.rmtree(work / "bundle", ignore_errors=True)
        export = [
            sys.executable, "-m", "svae_lab.export", "--sweep", SWEEP, "--method", "svae",
            "--out", str(work / "bundle"), "--verify", "--no-log",
        ]  # fmt: skip
        predict = [
            sys.executable, "-m", "svae_lab.predict", str(work / "bundle"), str(root),
            "--out", str(work / "preds.parquet"), "--no-progress",
        ]  # fmt: skip
        print(f"{'command':<28}{'wall s':>10}{'peak RSS MiB':>15}  printed")
        for name, command, pattern in (
            ("evaluate, 1 fault", evaluate, r"kappa [0-9.]+ \(clean [0-9.]+\)"),
            ("export --verify", export, r"parity on .*"),
            ("predict, every run", predict, r"raw: kappa [0-9.]+"),
        ):
            seconds, peak, text = run_measured(command, env)
            found = re.search(pattern, text)
            print(f"{name:<28}{seconds:>10.1f}{peak:>15,.0f}  {found.group(0) if found else ''}")
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
