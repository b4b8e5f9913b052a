"""Parity of the platform's protocols with the authors' published code, and the ablation between.

    python benchmarks/parity.py                                   # reference beside paper, 5 seeds
    python benchmarks/parity.py --seeds 10 --protocols paper
    python benchmarks/parity.py --ablation --markdown docs/results/parity.md

Trains the SVAE of each protocol on the default benchmark (the same data and test runs for all:
`data.split_seed` is fixed) with the builders `python -m svae_lab.train` uses, without MLflow, and
prints per-class recall, average recall and Cohen's kappa on the test runs, with each seed's value
and a 95 % bootstrap interval that resamples the test *episodes* (maximal spans of one class in
one run, stratified by class), so that a difference inside the noise is not read as a finding.

The protocols are override lists of the train config: `reference` is `experiment=reference`
(the authors' code point by point), `paper` is `experiment=paper` (what `make reproduce` runs).
`--ablation` adds, from the reference, one difference towards the platform's former default at a
time (the `ABLATION` table): which ones cost average recall, kappa or untraversable recall.
The authors' own code on this data (their scripts run unchanged on the benchmark written in their
CSV layout, 3 seeds: `AUTHORS_CODE`, the row of docs/results/parity.md) is printed beside it.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from svae_lab.core.scores import scores

PROTOCOLS = {
    "reference": ["experiment=reference"],
    "paper": ["experiment=paper"],
}
# One difference at a time, from the reference towards the former default of the platform.
ABLATION = {
    "+ validation runs held out": ["data.val_fraction=0.1"],
    "+ best-validation epoch": ["data.val_fraction=0.1", "select_metric=val/avg_acc"],
    "+ x_l standardised": ["data.standardize_x_l=true"],
    "+ sector means (paper eq. 6)": ["data.sector_features=mean", "data.standardize_x_l=true"],
    "+ fresh copies each epoch": ["data.augmentation=fresh"],
    "+ random under-sampling": ["data.undersampling=random"],
    "+ clip at 1.8 m": ["robot.clip_m=1.8"],
    "former default": [
        "data.val_fraction=0.1",
        "select_metric=val/avg_acc",
        "data.standardize_x_l=true",
        "data.sector_features=mean",
        "data.augmentation=fresh",
        "data.undersampling=random",
        "robot.clip_m=1.8",
    ],  # fmt: skip
}
# The authors' train.py/custom_dataset.py, unchanged, on this benchmark in their CSV layout with
# this project's run split (their training set: train + validation runs), seeds 0, 1, 2.
AUTHORS_CODE = {
    "normal": 97.8, "row_collision": 85.0, "untraversable_obstacle": 41.5,
    "traversable_obstacle": 93.0, "avg": 79.3, "kappa": 0.769,
}  # fmt: skip
N_BOOTSTRAP = 2000


def run_one(overrides: list[str], seed: int) -> dict:
    """Train one SVAE as `train` would and return its test confusion per episode."""
    import lightning as L
    import torch
    from hydra.utils import instantiate

    from svae_lab.core.robot import load_robot
    from svae_lab.train import compose_config
    from svae_lab.training.builders import (
        build_datamodule,
        build_model,
        build_task,
        limit_threads,
        trainer_args,
    )

    cfg = compose_config(["model=svae", f"seed={seed}", "trainer.enable_progress_bar=false",
                          *overrides])  # fmt: skip
    limit_threads(1)
    robot = load_robot(cfg.robot)
    L.seed_everything(cfg.seed, workers=False, verbose=False)
    datamodule = build_datamodule(cfg, robot)
    datamodule.setup()
    model = build_model(cfg, build_task(robot, datamodule))
    best = instantiate(cfg.callbacks.best_weights)  # the selection `train` makes, if any
    with tempfile.TemporaryDirectory() as tmp:
        args = trainer_args(cfg, model, root_dir=tmp)
        trainer = instantiate(cfg.trainer, callbacks=[best], logger=False, **args)
        trainer.fit(model, datamodule=datamodule)  # the selected weights restored at its end
    test = datamodule.test_split
    model.eval()
    with torch.no_grad():
        x_h = torch.from_numpy(np.asarray(test.x_h))
        x_l = torch.from_numpy(datamodule.stats.apply(test.x_l))
        predicted = model.network(x_h, x_l).argmax(dim=1).numpy()
    return {
        "episodes": episode_confusions(test.run_index, test.y, predicted, robot.n_classes),
        "epoch": best.best_epoch,  # None without selection
        "class_names": list(robot.class_names),
    }


def episode_confusions(run_index, y, predicted, n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """(E,) class of each episode and (E, C, C) its confusion counts (rows actual)."""
    starts = np.flatnonzero(
        np.r_[True, (np.diff(run_index) != 0) | (np.diff(y) != 0)]
    )  # a new episode where the run or the class changes
    bounds = np.r_[starts, len(y)]
    classes = y[starts]
    counts = np.zeros((len(starts), n_classes, n_classes), np.int64)
    for e, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
        np.add.at(counts[e], (y[lo:hi], predicted[lo:hi]), 1)
    return classes, counts


def table_row(confusion: np.ndarray) -> np.ndarray:
    """(C, C) counts → (C + 2,): recall of each class (%), their mean (%), kappa, by the
    platform's own scores (`svae_lab.core.scores.scores`)."""
    result = scores(confusion)
    return np.r_[100 * result["recall"], 100 * result["avg_acc"], result["kappa"]]


def bootstrap(runs: list[dict], rng: np.random.Generator) -> np.ndarray:
    """(N_BOOTSTRAP, C + 2) seed-mean scores of episode resamples, stratified by class; the same
    resampled episodes for every seed (the test runs are shared)."""
    classes, _ = runs[0]["episodes"]
    picks = []
    for c in np.unique(classes):
        members = np.flatnonzero(classes == c)
        picks.append(members[rng.integers(0, len(members), (N_BOOTSTRAP, len(members)))])
    picks = np.concatenate(picks, axis=1)  # (N_BOOTSTRAP, E)
    per_seed = [
        [table_row(matrix) for matrix in run["episodes"][1][picks].sum(axis=1)] for run in runs
    ]
    return np.mean(per_seed, axis=0)


def summarise(name: str, runs: list[dict], rng: np.random.Generator) -> dict:
    per_seed = np.array([table_row(run["episodes"][1].sum(axis=0)) for run in runs])  # (S, C+2)
    low, high = np.percentile(bootstrap(runs, rng), [2.5, 97.5], axis=0)
    return {"name": name, "per_seed": per_seed, "low": low, "high": high,
            "epochs": [run["epoch"] for run in runs]}  # fmt: skip


def table(rows: list[dict], class_names: list[str], seeds: list[int]) -> str:
    """A Markdown table: mean [95 % interval] per column, then the per-seed values."""
    heads = [*class_names, "avg", "kappa"]
    lines = [
        f"| protocol ({len(seeds)} seeds) | " + " | ".join(heads) + " | selected epochs |",
        "|---" * (len(heads) + 2) + "|",
        "| authors' code (3 seeds) | "
        + " | ".join(f"{AUTHORS_CODE.get(h, float('nan')):g}" for h in heads)
        + " | last |",
    ]
    for row in rows:
        mean = row["per_seed"].mean(axis=0)
        cells = []
        for j, head in enumerate(heads):
            fmt = "{:.3f}" if head == "kappa" else "{:.1f}"
            cells.append(
                f"{fmt.format(mean[j])} [{fmt.format(row['low'][j])}, {fmt.format(row['high'][j])}]"
            )
        epochs = "last" if row["epochs"][0] is None else ",".join(map(str, row["epochs"]))
        lines.append(f"| {row['name']} | " + " | ".join(cells) + f" | {epochs} |")
    lines += ["", "Per seed (" + ", ".join(map(str, seeds)) + "):", ""]
    lines += ["| protocol | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for row in rows:
        cells = []
        for j, head in enumerate(heads):
            fmt = "{:.3f}" if head == "kappa" else "{:.0f}"
            cells.append("/".join(fmt.format(v) for v in row["per_seed"][:, j]))
        lines.append(f"| {row['name']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        return next(line.split(":", 1)[1].strip() for line in out.splitlines()
                    if line.startswith("Model name"))  # fmt: skip
    except (OSError, subprocess.CalledProcessError, StopIteration):
        return platform.processor() or "unknown CPU"


def git_commit() -> str:
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--protocols", default="reference,paper", help="of " + ", ".join(PROTOCOLS))
    parser.add_argument("--ablation", action="store_true", help="add the one-difference rows")
    parser.add_argument("--jobs", type=int, default=2, help="parallel training processes")
    parser.add_argument("--markdown", type=Path, help="also write the tables into this page")
    parser.add_argument(
        "--section", default="main", help="the page's marked section to replace (parity:SECTION)"
    )
    args = parser.parse_args(argv)
    protocols = {name: PROTOCOLS[name] for name in args.protocols.split(",") if name}
    if args.ablation:
        protocols |= {name: ["experiment=reference", *o] for name, o in ABLATION.items()}
    seeds = list(range(args.seeds))
    started = time.perf_counter()
    jobs = [(name, seed) for name in protocols for seed in seeds]
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = {job: pool.submit(run_one, protocols[job[0]], job[1]) for job in jobs}
        results = {}
        for job, future in futures.items():
            results[job] = future.result()
            print(f"[parity] {job[0]} seed={job[1]} done", file=sys.stderr, flush=True)
    rng = np.random.default_rng(0)
    rows = [summarise(name, [results[(name, s)] for s in seeds], rng) for name in protocols]
    class_names = results[jobs[0]]["class_names"]
    minutes = (time.perf_counter() - started) / 60
    stamp = (
        f"SVAE on the default benchmark, test runs of data.split_seed=0; {cpu_name()}, "
        f"commit {git_commit()}, {time.strftime('%Y-%m-%d')}, {minutes:.0f} min with "
        f"{args.jobs} jobs (`python benchmarks/parity.py {' '.join(argv or sys.argv[1:])}`). "
        "Intervals: 95 % bootstrap over test episodes."
    )
    text = stamp + "\n\n" + table(rows, class_names, seeds) + "\n"
    print(text)
    if args.markdown:
        write_between_markers(args.markdown, args.section, text)


def write_between_markers(path: Path, section: str, text: str) -> None:
    """Put `text` between `<!-- parity:SECTION begin -->` and `… end -->` in `path` (the page's
    prose stays as written); a page without those markers gets them appended."""
    begin, end = f"<!-- parity:{section} begin -->", f"<!-- parity:{section} end -->"
    page = path.read_text() if path.exists() else ""
    block = f"{begin}\n{text}{end}"
    if begin in page and end in page:
        page = page[: page.index(begin)] + block + page[page.index(end) + len(end) :]
    else:
        page = page + ("\n" if page else "") + block + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page)


if __name__ == "__main__":
    main()
