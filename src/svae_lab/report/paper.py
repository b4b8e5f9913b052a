"""The paper's Table 1 and appendix A (field data) beside a sweep's, with the differences.

    table = beside_paper(results_table(groups, class_names, ddof=1), class_names)  # or None
    matrix = confusion_beside_paper(confusion_table(...), "svae", class_names)  # or None

Only for a sweep grouped by method on the paper's four classes: in Table 1 each method with a
figure in the paper gets three rows, ours (mean ± std over seeds), the paper's mean, and
ours − paper; in a method's confusion matrix (% of the actual class, columns actual, rows
predicted) each predicted class gets the same three rows.
"""

from __future__ import annotations

import numpy as np

from svae_lab.report.tables import Table

PAPER_CLASSES = ["normal", "row_collision", "untraversable_obstacle", "traversable_obstacle"]
# Paper Table 1 (means over 10 seeds): normal, row collision, untraversable, traversable,
# average (%), kappa. The paper's kappa has two decimals.
PAPER_TABLE1 = {
    "mlp": ("MLP", [98.96, 59.04, 4.22, 69.39, 57.90, 0.63]),
    "pca_mlr": ("PCA+MLR", [97.87, 78.08, 2.22, 96.84, 68.75, 0.73]),
    "vae_mlp": ("VAE+MLP", [98.47, 79.86, 49.89, 87.46, 78.92, 0.81]),
    "svae_uni": ("SVAE (uni)", [99.47, 80.41, 45.00, 84.91, 77.45, 0.82]),
    "svae": ("SVAE", [98.94, 82.19, 58.45, 88.42, 82.00, 0.84]),
}


# Paper appendix A, the confusion matrices over the test set (means over 10 seeds, % of the
# actual class): rows predicted, columns actual, both in PAPER_CLASSES order.
PAPER_APPENDIX_A = {
    "mlp": [
        [98.96, 26.03, 24.67, 27.54],
        [0.72, 59.04, 69.67, 3.07],
        [0.05, 0.00, 4.22, 0.00],
        [0.28, 14.93, 1.44, 69.39],
    ],
    "pca_mlr": [
        [97.87, 0.00, 1.11, 0.00],
        [1.50, 78.08, 81.11, 3.16],
        [0.25, 2.74, 2.22, 0.00],
        [0.37, 19.18, 15.56, 96.84],
    ],
    "vae_mlp": [
        [98.47, 0.00, 1.11, 0.00],
        [1.07, 79.86, 26.67, 11.84],
        [0.10, 11.78, 49.89, 0.70],
        [0.35, 8.36, 22.33, 87.46],
    ],
    "svae_uni": [
        [99.47, 0.00, 0.00, 0.09],
        [0.17, 80.41, 44.78, 14.13],
        [0.18, 6.30, 45.00, 0.88],
        [0.18, 13.29, 10.22, 84.91],
    ],
    "svae": [
        [98.94, 0.00, 1.11, 0.00],
        [0.62, 82.19, 19.56, 11.49],
        [0.08, 11.92, 58.45, 0.09],
        [0.36, 5.89, 20.89, 88.42],
    ],
}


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
    return Table(
        title="Table 1 beside the paper's (field data): ours, the paper's, ours − paper",
        corner=table.corner,
        columns=table.columns,
        rows=rows,
        mean=np.array(mean),
        std=np.array(std),
        digits=table.digits,
        n=n,
    )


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
    return Table(
        title=f"Confusion matrix of {method} beside {name}'s in the paper (field data, %)",
        corner=table.corner,
        columns=table.columns,
        rows=rows,
        mean=np.array(mean),
        std=np.array(std),
        digits=table.digits,
        spanner=table.spanner,
    )
