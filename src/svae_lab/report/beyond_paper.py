"""The report's sections beyond the paper: event-level scores, anomaly PR curves, calibration.

Each table is one row per group (method), mean ± std over the counted seeds of metrics every
run logged at its test (`test/event/…`, `test/anomaly/ap`, `test/calibration/…`); the figures
use each run's `pr_curve.npz` and `reliability.json` artefacts. Robustness to sensor faults is
in `svae_lab.report.robustness`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from svae_lab.evaluation.reliability import ReliabilityBins
from svae_lab.evaluation.seeds import mean_std
from svae_lab.figures.curves import plot_pr_curves, plot_reliability
from svae_lab.report import figure_files as figures
from svae_lab.report.runs import Group
from svae_lab.report.tables import Table, to_markdown, write_table


@dataclass(frozen=True)
class Column:
    key: str  # the MLflow metric
    label: str
    scale: float = 1.0
    digits: int = 2
    higher_is_better: bool | None = True  # None: not ranked (no bold)


def metric_table(
    groups: Sequence[Group], columns: Sequence[Column], title: str, ddof: int, corner: str
) -> Table:
    """Mean ± std per group of `columns`; a run without a metric (undefined there) is left out of
    that cell, and the best mean per ranked column is bold."""
    mean = np.full((len(groups), len(columns)), np.nan)
    std = np.full_like(mean, np.nan)
    for i, group in enumerate(groups):
        for j, column in enumerate(columns):
            values = [run.metrics[column.key] for run in group.counted if column.key in run.metrics]
            m, s = mean_std(np.array(values, dtype=float) * column.scale, ddof)
            mean[i, j], std[i, j] = m, s
    bold = np.zeros(mean.shape, bool)
    for j, column in enumerate(columns):
        if column.higher_is_better is None or np.isnan(mean[:, j]).all():
            continue
        signed = mean[:, j] if column.higher_is_better else -mean[:, j]
        top = np.nanmax(signed)
        bold[:, j] = np.isclose(signed, top, rtol=0.0, atol=1e-12)
    return Table(
        title=title,
        corner=corner,
        columns=[column.label for column in columns],
        rows=[group.label for group in groups],
        mean=mean,
        std=std,
        digits=[column.digits for column in columns],
        bold=bold,
        n=[len(group.counted) for group in groups],
    )


def event_columns(decision: str) -> list[Column]:
    prefix = f"test/event/{decision}"
    return [
        Column(f"{prefix}/episode_recall/all", "episode recall (%)", 100.0, 1),
        Column(f"{prefix}/any_anomaly/episode_recall/all", "recall as any anomaly (%)", 100.0, 1),
        Column(f"{prefix}/delay_median_s/all", "delay median (s)", 1.0, 2, False),
        Column(f"{prefix}/delay_p90_s/all", "delay p90 (s)", 1.0, 2, False),
        Column(f"{prefix}/false_alarms_per_h", "false alarms / h", 1.0, 1, False),
        Column(f"{prefix}/alarm_share_normal", "normal time in alarm (%)", 100.0, 2, False),
    ]


def per_class_columns(class_names: Sequence[str], decision: str) -> list[Column]:
    columns = []
    for name in class_names[1:]:
        shown = name.replace("_", " ")
        columns.append(Column(f"test/event/{decision}/episode_recall/{name}",
                              f"{shown}: recall (%)", 100.0, 1))  # fmt: skip
        columns.append(Column(f"test/event/{decision}/delay_median_s/{name}",
                              f"{shown}: delay (s)", 1.0, 2, False))  # fmt: skip
    return columns


CALIBRATION_COLUMNS = [
    Column("test/anomaly/ap", "anomaly AP", 1.0, 3),
    Column("test/calibration/ece", "ECE", 1.0, 3, False),
    Column("test/calibration/brier", "Brier", 1.0, 3, False),
    Column("test/calibrated/temperature", "temperature T", 1.0, 2, None),
    Column("test/calibrated/ece", "ECE after T", 1.0, 3, False),
    Column("test/calibrated/brier", "Brier after T", 1.0, 3, False),
]


def _episode_counts(groups: Sequence[Group], class_names: Sequence[str]) -> str:
    """How many test episodes there are per class (the same test runs for every run)."""
    for group in groups:
        for run in group.counted:
            counts = [
                f"{int(run.metrics[key])} {name.replace('_', ' ')}"
                for name in class_names[1:]
                if (key := f"test/event/raw/episodes/{name}") in run.metrics
            ]
            if counts:
                return ", ".join(counts)
    return ""


def add_event_sections(doc, groups, artifacts, class_names, ddof: int, corner: str) -> None:
    """Event tables (raw, held, per class), PR figure, calibration table and diagrams."""
    doc.add(
        "## Event-level scores (beyond the paper)",
        "",
        "An episode is a maximal span of one anomaly class in a test run; it is recalled when a "
        "step from its onset to the later of its end and onset + the tolerance is predicted as "
        "its class (or, for *as any anomaly*, as any anomaly). Delay: onset to first correct "
        "step, over recalled episodes. A false alarm is a maximal run of anomaly decisions "
        "starting on a normal step outside every episode's window, per hour of normal driving. "
        "*Raw*: the argmax of each step; *held*: after the reset hold and debounce of "
        "`evaluation.decision`. A cell is the mean ± std over the seeds where its value is "
        "defined (no delay without a recalled episode). Definitions and sources: "
        "docs/how-to/evaluation.md.",
    )
    if counts := _episode_counts(groups, class_names):
        doc.add(f"Test episodes: {counts}.")
    has_events = any(
        key.startswith("test/event/") for g in groups for r in g.counted for key in r.metrics
    )
    if not has_events:
        doc.add("No run of this sweep logged event-level scores (`test/event/…`).")
        return
    for decision, stem in (("raw", "events_raw"), ("held", "events_held")):
        table = metric_table(
            groups, event_columns(decision), f"Event-level scores, {decision} decisions", ddof,
            corner,
        )  # fmt: skip
        doc.add(f"### {decision.capitalize()} decisions", "", to_markdown(table))
        doc.files(write_table(table, doc.root / "tables", stem))
    table = metric_table(
        groups, per_class_columns(class_names, "held"),
        "Episode recall and median delay per class, held decisions", ddof, corner,
    )  # fmt: skip
    doc.add("### Per class, held decisions", "", to_markdown(table))
    doc.files(write_table(table, doc.root / "tables", "events_per_class"))

    doc.add(
        "## Anomaly vs normal and calibration (beyond the paper)",
        "",
        "AP: average precision of *any anomaly* scored by 1 − p(normal). ECE: expected "
        "calibration error of the top-class confidence over 15 equal bins; Brier: mean over "
        "steps of Σ_c (p_c − [y = c])². *After T*: with the temperature fitted on the "
        "validation runs (`model.calibrate=temperature`), where a run fitted one.",
    )
    logged = {key for group in groups for run in group.counted for key in run.metrics}
    # The columns after temperature scaling only where some run fitted a temperature.
    columns = [
        c
        for c in CALIBRATION_COLUMNS
        if not c.key.startswith("test/calibrated/") or c.key in logged
    ]
    table = metric_table(groups, columns, "Anomaly AP and calibration", ddof, corner)
    doc.add(to_markdown(table))
    doc.files(write_table(table, doc.root / "tables", "calibration"))
    _pr_figure(doc, groups, artifacts)
    _reliability_figure(doc, groups, artifacts)


def _pr_figure(doc, groups, artifacts) -> None:
    curves, prevalence = {}, None
    for group in groups:
        run = group.median_kappa_run()
        if run is None or "pr_curve.npz" not in artifacts.names(run):
            continue
        with np.load(artifacts.fetch(run, "pr_curve.npz")) as npz:
            aps = [r.metrics["test/anomaly/ap"] for r in group.counted
                   if "test/anomaly/ap" in r.metrics]  # fmt: skip
            m, s = mean_std(np.array(aps), 1)
            text = f"AP {m:.3f}" + ("" if np.isnan(s) else f" ± {s:.3f}")
            curves[group.label] = (npz["precision"], npz["recall"], text)
            prevalence = float(npz["prevalence"])
    if not curves:
        doc.add("No run has a `pr_curve.npz`: no precision–recall figure.")
        return
    path = figures.save(plot_pr_curves(curves, prevalence), doc.root / "figures" / "pr_curves.png")
    doc.add("### Precision–recall of any anomaly (each row's median-kappa seed; AP over seeds)")
    doc.image(path, "precision-recall of any anomaly")


def _reliability_figure(doc, groups, artifacts) -> None:
    diagrams = {}
    for group in groups:
        pooled = None
        for run in group.counted:
            if "reliability.json" not in artifacts.names(run):
                continue
            bins = ReliabilityBins.from_dict(artifacts.json(run, "reliability.json"))
            pooled = bins if pooled is None else pooled + bins
        if pooled is not None:
            diagrams[group.label] = (pooled.confidence, pooled.accuracy, pooled.count)
    if not diagrams:
        doc.add("No run has a `reliability.json`: no reliability diagrams.")
        return
    path = figures.save(plot_reliability(diagrams), doc.root / "figures" / "reliability.png")
    doc.add("### Reliability diagrams (test steps of all seeds pooled, before temperature)")
    doc.image(path, "reliability diagrams")
