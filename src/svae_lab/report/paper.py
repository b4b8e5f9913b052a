"""The paper's Table 1 and appendix A (field data) beside a sweep's, with the differences.

    table = beside_paper(results_table(groups, class_names, ddof=1), class_names)  # or None
    matrix = confusion_beside_paper(confusion_table(...), "svae", class_names)  # or None

Only for a sweep grouped by method on the paper's four classes: in Table 1 each method with a
figure in the paper gets three rows, ours (mean ± std over seeds), the paper's mean, and
ours − paper; in a method's confusion matrix (% of the actual class, columns actual, rows
predicted) each predicted class gets the same three rows.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

from svae_lab.report.tables import Table

_PUBLISHED = yaml.safe_load((Path(__file__).parent / "paper_results.yaml").read_text())
PAPER_CLASSES: list[str] = _PUBLISHED["classes"]
# Paper Table 1: method → (its name in the paper, [normal, row collision, untraversable,
# traversable, average (%), kappa]).
PAPER_TABLE1: dict[str, tuple[str, list[float]]] = {
    method: (row["name"], row["values"]) for method, row in _PUBLISHED["table1"].items()
}
# Paper appendix A: method → its confusion matrix, rows predicted, columns actual.
PAPER_APPENDIX_A: dict[str, list[list[float]]] = _PUBLISHED["appendix_a"]


def beside_paper(table: Table, class_names: list[str]) -> Table | None:
    """Table 1 with the paper's figures and the differences, for the methods the paper has."""
    if class_names != PAPER_CLASSES:
        return None
    rows, mean, std, n = [], [], [], []
    for i, method in enumerate(table.rows):
        if method not in PAPER_TABLE1:
            continue
        name, paper = PAPER_TABLE1[method]
        paper = np.array(paper)
        nan = np.full_like(paper, np.nan)
        rows += [method, f"{name}, paper", f"{method} − paper"]
        mean += [table.mean[i], paper, table.mean[i] - paper]
        std += [table.std[i], nan, nan]
        seeds = table.n[i] if table.n is not None else 0
        n += [seeds, 10, seeds]  # the difference is over our seeds
    if not rows:
        return None
    title = "Table 1 beside the paper's (field data): ours, the paper's, ours − paper"
    return replace(table, title=title, rows=rows, mean=np.array(mean), std=np.array(std), n=n,
                   bold=None, spanner="")  # fmt: skip


def confusion_beside_paper(table: Table, method: str, class_names: list[str]) -> Table | None:
    """A method's confusion matrix with the paper's and the differences, predicted class by
    predicted class; None where the paper has no matrix for it or the classes differ."""
    if class_names != PAPER_CLASSES or method not in PAPER_APPENDIX_A:
        return None
    name = PAPER_TABLE1[method][0]
    paper = np.array(PAPER_APPENDIX_A[method])
    nan = np.full(len(class_names), np.nan)
    rows, mean, std = [], [], []
    for i, predicted in enumerate(table.rows):
        rows += [predicted, f"{predicted}, paper", f"{predicted}: ours − paper"]
        mean += [table.mean[i], paper[i], table.mean[i] - paper[i]]
        std += [table.std[i], nan, nan]
    title = f"Confusion matrix of {method} beside {name}'s in the paper (field data, %)"
    return replace(table, title=title, rows=rows, mean=np.array(mean), std=np.array(std),
                   bold=None, n=None)  # fmt: skip
