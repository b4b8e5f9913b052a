"""The site's pictures, drawn from what the platform writes (PNGs under docs/images/).

    python scripts/docs_figures.py preview                 # the benchmark preview (--preview)
    python scripts/docs_figures.py table1 [--csv CSV]      # Table 1 as bars with the seed spread
    python scripts/docs_figures.py timeline                # a test run streamed through a Detector
    python scripts/docs_figures.py all

`table1` reads a report's `tables/table1.csv` (default `docs/results/table1.csv`, the CSV of the
stamped sweep on the results page; after `make reproduce`, `reports/paper/tables/table1.csv`).
`timeline` trains a short SVAE on the tiny benchmark in a scratch MLflow store, exports it, and
steps one of its test runs through `svae_lab.deploy.Detector`, as the robot would.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
IMAGES = ROOT / "docs" / "images"
DPI = 80  # small PNGs: they are committed


def preview(out: Path) -> Path:
    """`python -m svae_lab.simulate --out DIR --preview` on the default benchmark."""
    with tempfile.TemporaryDirectory(prefix="svae_lab-docs-") as scratch:
        data = Path(scratch) / "field"
        command = [sys.executable, "-m", "svae_lab.simulate", "--out", str(data), "--preview"]
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        out.write_bytes((data / "preview.png").read_bytes())
    return out


def read_table(path: Path) -> tuple[list[str], list[str], np.ndarray, np.ndarray]:
    """Rows, columns, means and stds of a report table's CSV (`<column> mean`, `<column> std`)."""
    with path.open(newline="") as handle:
        lines = list(csv.reader(handle))
    header, body = lines[0], lines[1:]
    columns = [name[: -len(" mean")] for name in header if name.endswith(" mean")]
    rows = [line[0] for line in body]

    def values(suffix: str) -> np.ndarray:
        where = [header.index(f"{column} {suffix}") for column in columns]
        return np.array([[float(line[i] or "nan") for i in where] for line in body])

    mean, std = values("mean"), values("std")
    return rows, columns, mean, std


def table1(out: Path, table: Path) -> Path:
    """Per-class accuracy and average (%) and kappa as grouped bars, ± the seeds' std."""
    rows, columns, mean, std = read_table(table)
    kappa = columns.index("kappa")
    accuracy = [j for j in range(len(columns)) if j != kappa]
    fig, (left, right) = plt.subplots(
        1, 2, figsize=(11, 3.6), gridspec_kw={"width_ratios": [len(accuracy), 1.4]}
    )
    width = 0.8 / len(rows)
    colours = plt.get_cmap("tab10").colors
    for i, row in enumerate(rows):
        x = np.arange(len(accuracy)) + (i - (len(rows) - 1) / 2) * width
        left.bar(x, mean[i, accuracy], width, yerr=std[i, accuracy], capsize=2,
                 color=colours[i % 10], label=row)  # fmt: skip
        right.bar(i, mean[i, kappa], 0.8, yerr=std[i, kappa], capsize=3, color=colours[i % 10])
    left.set_xticks(np.arange(len(accuracy)))
    left.set_xticklabels([columns[j].replace(" ", "\n") for j in accuracy])
    left.set_ylabel("accuracy of the actual class (%)")
    left.set_ylim(0, 100)
    left.legend(ncol=len(rows), loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    right.set_xticks(range(len(rows)))
    right.set_xticklabels(rows, rotation=45, ha="right")
    right.set_ylabel("Cohen's kappa")
    right.set_ylim(0, 1)
    for ax in (left, right):
        ax.grid(axis="y", alpha=0.3)
        ax.set_axisbelow(True)
    fig.suptitle("Table 1: mean ± std over the seeds", y=1.02)
    fig.tight_layout()
    fig.savefig(out, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return out


def timeline(out: Path, epochs: int = 80) -> Path:
    """Train, export and stream: the Detector's raw classes and held decisions on a test run."""
    from svae_lab.core.robot import load_robot
    from svae_lab.data.runlog import read_dataset
    from svae_lab.data.splits import split_runs
    from svae_lab.deploy import Detector
    from svae_lab.figures.timeline import plot_timeline

    with tempfile.TemporaryDirectory(prefix="svae_lab-docs-") as scratch:
        work = Path(scratch)
        env = dict(os.environ, MLFLOW_TRACKING_URI=f"sqlite:///{work / 'mlflow.db'}")
        run = lambda *args: subprocess.run(  # noqa: E731
            [sys.executable, "-m", *args], check=True, cwd=work, env=env, stdout=subprocess.DEVNULL
        )
        run("svae_lab.simulate", "simulator=tiny", "--out", "data")
        run("svae_lab.train", "-m", "data.path=data", "model=svae", "seed=0", "sweep_key=docs",
            f"trainer.max_epochs={epochs}", "tracking.log_figures=false",
            "trainer.enable_progress_bar=false")  # fmt: skip
        run("svae_lab.export", "--sweep", "docs", "--method", "svae", "--out", "bundle",
            "--no-log", "--debounce", "2", "3")  # fmt: skip
        robot = load_robot("terrasentia")
        dataset = read_dataset(work / "data", robot)
        test = set(split_runs(dataset.runs, robot.n_classes).test)
        runs = [r for r in dataset.runs if r.run_id in test]
        shown = max(runs, key=lambda r: (len(np.unique(r.label)), r.n_steps))
        detector = Detector(work / "bundle", robot=robot)
        steps = [
            detector.step(
                shown.ranges[k],
                shown.v_left[k],
                shown.v_right[k],
                t=shown.t[k],
                reset=bool(shown.reset[k]),
            )  # fmt: skip
            for k in range(shown.n_steps)
        ]
    probs = np.stack([s.probs for s in steps])
    decision = np.array([s.decision for s in steps])
    title = f"Detector on test run {shown.run_id} (tiny benchmark, svae, held decisions)"
    t = shown.t - shown.t[0]
    fig = plot_timeline(t, shown.label, decision, probs, robot.class_names, title)
    fig.savefig(out, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python scripts/docs_figures.py", description=__doc__)
    parser.add_argument("figure", choices=["preview", "table1", "timeline", "all"])
    parser.add_argument("--csv", type=Path, default=ROOT / "docs" / "results" / "table1.csv")
    parser.add_argument("--out", type=Path, default=IMAGES, help="folder of the PNGs")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    todo = ["preview", "table1", "timeline"] if args.figure == "all" else [args.figure]
    for name in todo:
        path = args.out / {"timeline": "detector_timeline.png"}.get(name, f"{name}.png")
        if name == "preview":
            preview(path)
        elif name == "table1":
            table1(path, args.csv)
        else:
            timeline(path)
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
