"""`write_report`: one sweep's runs → tables, figures and `report.md`, also logged to MLflow.

    from svae_lab.report import write_report
    report_dir = write_report(experiment="svae_lab")        # the latest sweep → reports/<name>/

Layout of `reports/<name>/`: `report.md`, `runs.csv` (every run and whether it counted),
`tables/` (Table 1, each row's confusion matrix and the simplified matrix, the event-level,
calibration and robustness tables, as .md, .csv, .tex) and `figures/` (PNG). The same files go
to the sweep's parent run under `report/`. The folder is written beside itself and swapped in
whole (`svae_lab.core.outputs.replace_folder`): after any failure the previous report is there,
every file of it. A folder that is not a report, holds other files, or is or holds the MLflow store
is refused (`OutputError`) before anything is written.
"""

from __future__ import annotations

import csv
import tempfile
from pathlib import Path

import numpy as np
from mlflow.tracking import MlflowClient

from svae_lab.core.outputs import FolderKind, check_folder_output, replace_folder, writing
from svae_lab.report import figure_files as figures
from svae_lab.report.appendix_a import add_appendix_a
from svae_lab.report.beyond_paper import add_event_sections
from svae_lab.report.findings import add_findings
from svae_lab.report.header import STD_NOTE, header_lines, report_name
from svae_lab.report.markdown import Markdown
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
from svae_lab.report.tables import (
    cost_table,
    results_table,
    to_markdown,
    worst_seed_table,
    write_table,
)
from svae_lab.tracking import store as tracking

REPORT = FolderKind(
    "a report", "report.md", frozenset({"report.md", "runs.csv", "tables", "figures"})
)
"""What a report folder holds; `report.md`, written last, marks a complete one."""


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


def _write(
    folder: Path,
    client: MlflowClient,
    sweep: Sweep,
    groups: list[Group],
    class_names: list[str],
    name: str,
    group_by: str,
    ddof: int,
) -> None:
    """Every file of the report into `folder`, `report.md` last."""
    doc = Markdown(folder)
    doc.add(*header_lines(sweep, groups, name, group_by, ddof))

    table = results_table(groups, class_names, ddof, corner=group_by)
    doc.add("## Table 1: classification results", "", to_markdown(table))
    doc.files(write_table(table, folder / "tables", "table1"))
    if group_by == "method" and (paper := beside_paper(table, class_names)) is not None:
        doc.add("### Beside the paper's Table 1 (field data)", "", to_markdown(paper))
        doc.files(write_table(paper, folder / "tables", "table1_beside_paper"))
    worst = worst_seed_table(groups, class_names, corner=group_by)
    doc.add(f"### {worst.title}", "", to_markdown(worst))
    doc.files(write_table(worst, folder / "tables", "table1_worst_seed"))
    if group_by == "method":
        add_findings(doc, client, groups, table, class_names)
    doc.add("Seeds per row:", "", *(f"- {group.status_line()}" for group in groups))
    cost = cost_table(groups, ddof, corner=group_by)
    doc.add("## Training time and reconstruction error", "", to_markdown(cost))
    doc.files(write_table(cost, folder / "tables", "cost"))
    average = table.mean[:, len(class_names)]
    best = groups[int(np.nanargmax(average))]

    with tempfile.TemporaryDirectory(prefix="svae_lab-report-") as scratch:
        artifacts = figures.Artifacts(client, Path(scratch))
        add_event_sections(doc, groups, artifacts, class_names, ddof, corner=group_by)
        add_robustness_section(doc, groups, sweep.evaluations, ddof)
        obstacles = sweep_obstacle_classes(sweep.runs)
        by_method = group_by == "method"
        add_appendix_a(
            doc, groups, best, artifacts, class_names, obstacles, ddof, by_method=by_method
        )
        _figures(doc, groups, artifacts, class_names)
    _write_runs_csv(groups, folder / "runs.csv")
    doc.add("Every run of the sweep and whether it counted: [runs.csv](runs.csv)")
    (folder / "report.md").write_text("\n".join(doc.parts))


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
        tracking_uri: None for `svae_lab.tracking.store.tracking_uri(None)`.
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
    store = tracking.store_paths(client.tracking_uri)
    if name is not None:  # and a folder it may not write, before the sweep is read
        check_folder_output(report_folder(out, name), REPORT, store)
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
    with replace_folder(report_dir, REPORT, store) as folder:  # checked before it writes
        _write(folder, client, sweep, groups, class_names, name, group_by, ddof)
    if log_to_mlflow:
        where = tracking.artifact_location(client, sweep.parent.run_id) / "report"
        with writing(where, "the report into the MLflow store", f"; {report_dir} is written"):
            tracking.retry(
                lambda: client.log_artifacts(sweep.parent.run_id, str(report_dir), "report")
            )
    return report_dir
