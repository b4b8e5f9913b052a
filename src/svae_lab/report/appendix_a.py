"""Appendix A of the report: each row's confusion matrix over its seeds, and the simplified matrix
(the robot's obstacle classes merged) of the best row, as tables and figures.

    add_appendix_a(doc, groups, best, artifacts, class_names, obstacles, ddof=1)
"""

from __future__ import annotations

import numpy as np

from svae_lab.core.robot import OBSTACLE_EVENTS
from svae_lab.evaluation.confusion import percent_predicted_by_actual
from svae_lab.report import figure_files as figures
from svae_lab.report.markdown import Markdown
from svae_lab.report.paper import confusion_beside_paper
from svae_lab.report.runs import Group
from svae_lab.report.stats import merge_obstacles, simplified_classes
from svae_lab.report.tables import confusion_table, to_markdown, write_table


def seed_confusions(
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


def add_appendix_a(
    doc: Markdown,
    groups: list[Group],
    best: Group,
    artifacts: figures.Artifacts,
    class_names: list[str],
    obstacles: list[str],
    ddof: int,
    by_method: bool = False,
) -> None:
    """The confusion matrices of every group and the simplified matrix of `best`; with
    `by_method` (groups are methods), each method's matrix also beside the paper's."""
    doc.add(
        "## Appendix A: confusion matrices",
        "",
        "In % of the actual class: columns actual, rows predicted.",
    )
    confusions = {group.label: seed_confusions(group, artifacts, class_names) for group in groups}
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
        paper = confusion_beside_paper(table, group.label, class_names) if by_method else None
        if paper is not None:
            doc.add(f"Beside the paper's (field data): {paper.title}.", "", to_markdown(paper))
            doc.files(write_table(paper, doc.root / "tables", f"{stem}_beside_paper"))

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
