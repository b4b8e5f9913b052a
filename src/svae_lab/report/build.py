"""`write_report`: one sweep's runs → tables, figures and `report.md`, also logged to MLflow.

    from svae_lab.report import write_report
    report_dir = write_report(experiment="svae_lab")        # the latest sweep → reports/<name>/

Layout of `reports/<name>/`: `report.md`, `runs.csv` (every run and whether it counted),
`tables/` (Table 1, each row's confusion matrix and the simplified matrix, the event-level,
calibration and robustness tables, as .md, .csv, .tex) and `figures/` (PNG). The same files go
to the sweep's parent run under `report/`.
"""

from __future__ import annotations

import csv
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from svae_lab import tracking
from svae_lab.report import figures
from svae_lab.report.evaluation import add_event_sections
from svae_lab.report.paper import beside_paper
from svae_lab.report.robustness import add_robustness_section
from svae_lab.report.runs import (
    Group,
    Sweep,
    group_runs,
    load_sweep,
    sweep_class_names,
    sweep_obstacle_classes,
)
from svae_lab.report.stats import merge_obstacles, percent_predicted_by_actual, simplified_classes
from svae_lab.report.tables import (
    confusion_table,
    cost_table,
    results_table,
    to_markdown,
    write_table,
)
from svae_lab.robot import OBSTACLE_EVENTS

STD_NOTE = {
    0: "the population standard deviation over seeds (ddof=0)",
    1: "the sample standard deviation over seeds (ddof=1; undefined, so left out, for one seed)",
}


@dataclass
class Markdown:
    """report.md, section by section, with links relative to the report folder."""

    root: Path
    parts: list[str] = field(default_factory=list)

    def add(self, *lines: str) -> None:
        self.parts.append("\n".join(lines).rstrip("\n") + "\n")

    def image(self, path: Path, caption: str) -> None:
        self.add(f"![{caption}]({path.relative_to(self.root).as_posix()})")

    def files(self, paths: dict[str, Path]) -> None:
        links = [
            f"[{suffix}]({path.relative_to(self.root).as_posix()})"
            for suffix, path in paths.items()
        ]
        self.add(f"Files: {', '.join(links)}")


def report_name(sweep: Sweep) -> str:
    """The sweep's experiment config name (`experiment=…`) where recorded, else its sweep id."""
    parent = sweep.parent
    overrides = re.search(r"(?:^|\s)\+?experiment=(\S+)", parent.tags.get("svae_lab.overrides", ""))
    child_names = {run.params.get("experiment_name") for run in sweep.runs} - {None, "", "None"}
    candidates = [
        parent.tags.get("svae_lab.experiment"),
        parent.params.get("experiment_name"),
        overrides.group(1) if overrides else None,
        child_names.pop() if len(child_names) == 1 else None,
    ]
    names = [figures.slug(c) for c in (*candidates, sweep.sweep_id) if c and c != "None"]
    return next((name for name in names if name), figures.slug(sweep.parent.run_id))


SECTOR_READINGS = {
    "mean": "mean distance per sector (the paper's text)",
    "authors_flags": "25 cm clearance flags per sector (the authors' code)",
}


def _sector_reading(runs: list) -> str:
    """Which reading of x_l's sector features the runs used (runs from before the option: mean)."""
    used = sorted({run.params.get("data.sector_features", "mean") for run in runs})
    return "x_l sector features: " + ", ".join(SECTOR_READINGS.get(u, u) for u in used)


def _header(sweep: Sweep, groups: list[Group], name: str, group_by: str, ddof: int) -> list[str]:
    runs = sweep.runs
    commits = {run.tags.get("git_commit") for run in [sweep.parent, *runs]} - {None}
    counted = sum(len(group.counted) for group in groups)
    statuses = {}
    for run in runs:
        statuses[run.status] = statuses.get(run.status, 0) + 1
    started = datetime.fromtimestamp(sweep.parent.start_time / 1000, UTC)
    lines = []
    profile = sweep.parent.tags.get("svae_lab.profile")
    lines += [f"Profile: {'; '.join(filter(None, [profile, _sector_reading(runs)]))}", ""]
    lines += [
        f"# svae_lab report: {name}",
        "",
        "| | |",
        "|---|---|",
        f"| sweep | `{sweep.sweep_id}` (parent run `{sweep.parent.run_id}`, "
        f"experiment `{sweep.experiment}`) |",
        f"| date | report {datetime.now(UTC):%Y-%m-%d %H:%M} UTC; "
        f"sweep started {started:%Y-%m-%d %H:%M} UTC |",
        f"| git commit | {', '.join(sorted(commits)) or 'unknown'} |",
        f"| robot | {', '.join(sorted({r.tags.get('robot', '?') for r in runs}))} |",
        f"| dataset fingerprint | "
        f"{', '.join(sorted({r.tags.get('dataset_fingerprint', '?') for r in runs}))} |",
        f"| runs | {len(runs)} ({', '.join(f'{n} {s}' for s, n in sorted(statuses.items()))}); "
        f"{counted} counted |",
        f"| rows | grouped by `{group_by}` |",
        "",
        f"Values are mean ± std over seeds, where std is {STD_NOTE[ddof]}. "
        "Accuracy per class is the recall of the actual class, in %; average is their mean. "
        "Only FINISHED runs with every test metric count; n is the number of seeds in a row.",
    ]
    return lines


def _confusions(
    group: Group, artifacts: figures.Artifacts, class_names: list[str]
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(S, C, C) percent (columns actual), (S, C, C) counts (rows actual), runs without one."""
    matrices, lacking = [], []
    for run in group.counted:
        if "confusion.json" in artifacts.names(run):
            matrices.append(artifacts.confusion(run, class_names))
        else:
            lacking.append(f"seed {run.seed} ({run.name}) has no confusion.json")
    shape = (len(matrices), len(class_names), len(class_names))
    percent = np.array([m["percent_predicted_by_actual"] for m in matrices], dtype=float)
    counts = np.array([m["counts_actual_by_predicted"] for m in matrices], dtype=float)
    return percent.reshape(shape), counts.reshape(shape), lacking


def _appendix_a(
    doc: Markdown,
    groups: list[Group],
    best: Group,
    artifacts: figures.Artifacts,
    class_names: list[str],
    obstacles: list[str],
    ddof: int,
) -> None:
    doc.add(
        "## Appendix A: confusion matrices",
        "",
        "In % of the actual class: columns actual, rows predicted.",
    )
    confusions = {group.label: _confusions(group, artifacts, class_names) for group in groups}
    for group in groups:
        percent, _, lacking = confusions[group.label]
        doc.add(f"### {group.label} (n = {len(percent)})")
        if lacking:
            doc.add("Not included: " + "; ".join(lacking) + ".")
        if not len(percent):
            doc.add("No finished run with a confusion matrix.")
            continue
        stem = f"confusion_{figures.slug(group.label)}"
        table = confusion_table(
            f"Confusion matrix of {group.label} (%)", percent, class_names, ddof
        )
        doc.add(to_markdown(table))
        doc.files(write_table(table, doc.root / "tables", stem))
        png = doc.root / "figures" / f"{stem}.png"
        title = f"{group.label}, mean ± std over {len(percent)} seeds"
        doc.image(figures.confusion_figure(table.mean, table.std, class_names, title, png), title)

    doc.add(f"### Simplified matrix (obstacles merged): {best.label}")
    merged_names = simplified_classes(class_names, obstacles)
    if merged_names is None:
        doc.add(
            f"Skipped: the robot labels its obstacle situations ({', '.join(OBSTACLE_EVENTS)}) "
            f"as {obstacles or 'no recorded class'} of the classes {class_names} "
            "(`robot.event_classes`), so there is nothing to merge."
        )
        return
    doc.add(
        "The best row by mean average accuracy. Each seed's counts are merged, then "
        "normalised per actual class, then averaged."
    )
    counts = confusions[best.label][1]
    if not len(counts):
        doc.add(f"No confusion matrix of {best.label} to merge.")
        return
    percent = np.array(
        [percent_predicted_by_actual(merge_obstacles(c, class_names, obstacles)) for c in counts]
    )
    title = f"Simplified confusion matrix of {best.label} (%)"
    table = confusion_table(title, percent, merged_names, ddof)
    stem = f"confusion_simplified_{figures.slug(best.label)}"
    doc.add(to_markdown(table))
    doc.files(write_table(table, doc.root / "tables", stem))
    png = figures.confusion_figure(
        table.mean, table.std, merged_names, title, doc.root / "figures" / f"{stem}.png"
    )
    doc.image(png, title)


def _figures(
    doc: Markdown, groups: list[Group], artifacts: figures.Artifacts, class_names: list[str]
) -> None:
    doc.add("## Figures")
    latent = figures.copy_latent_figures(groups, artifacts, doc.root / "figures")
    if latent is None:
        doc.add("No row has a 2-D latent decoder (`latent_grid.png`): no Fig. 4 / 5a.")
    else:
        group, run, copied = latent
        doc.add(
            f"### Reconstructions and decoder latent grid: {group.label} "
            f"(paper Fig. 4, 5a; seed {run.seed}, the median kappa)"
        )
        for name, path in copied.items():
            doc.image(path, f"{name.replace('_', ' ')} of {group.label}")
    sensitivity = figures.sensitivity_figure(
        groups, artifacts, class_names, doc.root / "figures" / "sensitivity.png"
    )
    if sensitivity is None:
        doc.add("No run has a `timeline.npz`: no sensitivity figure.")
        return
    seeds = ", ".join(f"{group.label} seed {run.seed}" for group, run in sensitivity.shown)
    doc.add(
        f"### Sensitivity on test run {sensitivity.test_run} (paper Fig. 5b)",
        "",
        f"Each row's median-kappa seed: {seeds}.",
    )
    doc.image(sensitivity.path, "sensitivity")
    if sensitivity.skipped:
        doc.add("Not shown: " + "; ".join(sensitivity.skipped) + ".")


def _write_runs_csv(groups: list[Group], path: Path) -> None:
    metrics = ("test/avg_acc", "test/kappa", "time/train_s")
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["row", "seed", "status", "counted", "run_id", "run_name", *metrics])
        for group in groups:
            for seed in group.expected_seeds:
                run = group.by_seed.get(seed)
                counted = run is not None and run in group.counted
                status = "FINISHED" if counted else group.seed_status(seed)
                if run is None:
                    writer.writerow(
                        [group.label, seed, status, False, "", "", *[""] * len(metrics)]
                    )
                    continue
                values = [run.metrics.get(key, "") for key in metrics]
                writer.writerow([group.label, seed, status, counted, run.run_id, run.name, *values])


def report_folder(out: str | Path, name: str) -> Path:
    """`out/name`, where `name` must be a plain folder name (it is never a path)."""
    if not name or figures.slug(name) != name:
        raise ValueError(
            f"report name {name!r} is not a plain folder name (letters, digits, '.', '_', '-'; "
            f"not starting with '.'), e.g. {figures.slug(name) or 'paper'!r}"
        )
    return Path(out) / name


def _clear(report_dir: Path) -> None:
    """Remove what an earlier report wrote here, so no stale table or figure survives."""
    for name in ("tables", "figures"):
        shutil.rmtree(report_dir / name, ignore_errors=True)
    for name in ("report.md", "runs.csv"):
        (report_dir / name).unlink(missing_ok=True)
    report_dir.mkdir(parents=True, exist_ok=True)


def write_report(
    sweep_id: str | None = None,
    *,
    experiment: str = "svae_lab",
    name: str | None = None,
    group_by: str = "method",
    tracking_uri: str | None = None,
    out: str | Path = "reports",
    ddof: int = 1,
    log_to_mlflow: bool = True,
) -> Path:
    """Write the report of one sweep under `out/<name>/` and log it to the sweep's parent run.

    Args:
        sweep_id: the parent run's `svae_lab.sweep_id` tag; None for the experiment's latest sweep.
        experiment: the MLflow experiment name.
        name: the report folder's name; None for the sweep's experiment config name, else its id.
        group_by: "method", or a param key (e.g. `model.loss.alpha_factor`) for α / size sweeps.
        tracking_uri: None for `svae_lab.tracking.tracking_uri(None)`.
        out: the folder that holds the reports.
        ddof: 1 for the sample standard deviation over seeds, 0 for the population one.
        log_to_mlflow: also log the files as artefacts of the parent run, under `report/`.

    Returns:
        The report folder (with `report.md` in it).

    Raises:
        SweepNotFoundError: no such experiment or sweep (the message names them).
        ValueError: the sweep has no finished run, or no run has the `group_by` param.
    """
    if ddof not in STD_NOTE:
        raise ValueError(f"write_report: ddof must be 0 or 1, got {ddof}")
    if name is not None:
        report_folder(out, name)  # a bad name fails before anything is read
    client = tracking.open_client(tracking_uri)
    sweep = load_sweep(client, experiment, sweep_id)
    if not sweep.runs:
        raise ValueError(f"sweep {sweep.sweep_id!r} in experiment {experiment!r} has no runs")
    class_names = sweep_class_names(sweep.runs)
    groups = group_runs(sweep.runs, group_by, class_names, sweep.planned_methods)
    if not any(group.counted for group in groups):
        lines = "; ".join(group.status_line() for group in groups)
        raise ValueError(f"sweep {sweep.sweep_id!r} has no finished run to report: {lines}")

    name = name or report_name(sweep)
    report_dir = report_folder(out, name)
    _clear(report_dir)
    doc = Markdown(report_dir)
    doc.add(*_header(sweep, groups, name, group_by, ddof))

    table = results_table(groups, class_names, ddof, corner=group_by)
    doc.add("## Table 1: classification results", "", to_markdown(table))
    doc.files(write_table(table, report_dir / "tables", "table1"))
    if group_by == "method" and (paper := beside_paper(table, class_names)) is not None:
        doc.add("### Beside the paper's Table 1 (field data)", "", to_markdown(paper))
        doc.files(write_table(paper, report_dir / "tables", "table1_beside_paper"))
    doc.add("Seeds per row:", "", *(f"- {group.status_line()}" for group in groups))
    cost = cost_table(groups, ddof, corner=group_by)
    doc.add("## Training time and reconstruction error", "", to_markdown(cost))
    doc.files(write_table(cost, report_dir / "tables", "cost"))
    average = table.mean[:, len(class_names)]
    best = groups[int(np.nanargmax(average))]

    with tempfile.TemporaryDirectory(prefix="svae_lab-report-") as scratch:
        artifacts = figures.Artifacts(client, Path(scratch))
        add_event_sections(doc, groups, artifacts, class_names, ddof, corner=group_by)
        add_robustness_section(doc, groups, sweep.evaluations, ddof)
        obstacles = sweep_obstacle_classes(sweep.runs)
        _appendix_a(doc, groups, best, artifacts, class_names, obstacles, ddof)
        _figures(doc, groups, artifacts, class_names)
    _write_runs_csv(groups, report_dir / "runs.csv")
    doc.add("Every run of the sweep and whether it counted: [runs.csv](runs.csv)")
    (report_dir / "report.md").write_text("\n".join(doc.parts))

    if log_to_mlflow:
        tracking.retry(lambda: client.log_artifacts(sweep.parent.run_id, str(report_dir), "report"))
    return report_dir
