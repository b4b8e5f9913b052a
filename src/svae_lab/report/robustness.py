"""The report's robustness section: kappa and average accuracy of each method under faults.

`python -m svae_lab.evaluate --sweep KEY corruption=… severity=…` logs one child run of the
sweep's parent per (trained run, fault, severity), tagged `svae_lab.role=robustness`, with the
trained run's `method` and `seed` and the `test/…` metrics on the faulty test runs. Severity 0
is the trained runs' own clean test.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from svae_lab.evaluation.corruptions import SEVERITY_UNITS
from svae_lab.evaluation.seeds import mean_std
from svae_lab.figures.curves import plot_robustness
from svae_lab.report import figure_files as figures
from svae_lab.report.runs import EVALUATION_ROLE, Group, RunRecord
from svae_lab.report.tables import Table, to_markdown, write_table

ROLE = EVALUATION_ROLE
SCORES = {"kappa": ("test/kappa", 1.0, 3), "average accuracy (%)": ("test/avg_acc", 100.0, 1)}


def _collect(groups: list[Group], evaluations: list[RunRecord]):
    """score → method → fault → severity → [value per seed], clean test at severity 0."""
    counted = {run.run_id: group for group in groups for run in group.counted}
    values = {
        score: defaultdict(lambda: defaultdict(lambda: defaultdict(list))) for score in SCORES
    }
    faults = set()
    for run in evaluations:
        group = counted.get(run.tags.get("svae_lab.source_run", ""))
        if group is None or run.status != "FINISHED":
            continue  # its trained run does not count, or the evaluation did not finish
        fault, severity = run.tags["corruption"], float(run.tags["severity"])
        faults.add(fault)
        for score, (key, scale, _) in SCORES.items():
            if key in run.metrics:
                values[score][group.label][fault][severity].append(run.metrics[key] * scale)
    for group in groups:
        for fault in faults:
            for score, (key, scale, _) in SCORES.items():
                clean = [run.metrics[key] * scale for run in group.counted]
                if values[score][group.label][fault]:
                    values[score][group.label][fault][0.0] = clean
    return values, sorted(faults)


def add_robustness_section(doc, groups: list[Group], evaluations: list[RunRecord], ddof: int):
    doc.add(
        "## Robustness to sensor faults (beyond the paper)",
        "",
        "Trained runs scored again, without retraining, on test runs with a fault applied to the "
        "raw logs (`python -m svae_lab.evaluate`); severity 0 is the clean test. Units: "
        + "; ".join(f"`{name}` {unit}" for name, unit in SEVERITY_UNITS.items())
        + ". Mean ± std over seeds.",
    )
    values, faults = _collect(groups, evaluations)
    if not faults:
        doc.add(
            "No finished robustness evaluation of this sweep's counted runs "
            "(`python -m svae_lab.evaluate --sweep KEY corruption=NAME severity=…`)."
        )
        return
    methods = [group.label for group in groups]
    for score, (_, _, digits) in SCORES.items():
        rows, mean, std = [], [], []
        for fault in faults:
            severities = sorted({s for m in methods for s in values[score][m][fault]})
            for severity in severities:
                rows.append(f"{fault} {severity:g}")
                cells = [mean_std(np.array(values[score][m][fault].get(severity, [])), ddof)
                         for m in methods]  # fmt: skip
                mean.append([c[0] for c in cells])
                std.append([c[1] for c in cells])
        table = Table(
            title=f"{score.capitalize()} under sensor faults",
            corner="fault, severity",
            columns=methods,
            rows=rows,
            mean=np.array(mean, dtype=float),
            std=np.array(std, dtype=float),
            digits=[digits] * len(methods),
        )
        doc.add(f"### {score.capitalize()}", "", to_markdown(table))
        doc.files(write_table(table, doc.root / "tables", f"robustness_{figures.slug(score)}"))
    series = {}
    for score in SCORES:
        series[score] = {}
        for method in methods:
            series[score][method] = {}
            for fault in faults:
                by_severity = values[score][method][fault]
                if not by_severity:
                    continue
                severity = np.array(sorted(by_severity))
                stats = [mean_std(np.array(by_severity[s]), ddof) for s in severity]
                series[score][method][fault] = (
                    severity, np.array([m for m, _ in stats]), np.array([s for _, s in stats])
                )  # fmt: skip
    path = figures.save(
        plot_robustness(series, SEVERITY_UNITS), doc.root / "figures" / "robustness.png"
    )
    doc.image(path, "robustness to sensor faults")
