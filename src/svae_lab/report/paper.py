"""The paper's Table 1 (field data) beside a sweep's, method by method, with the difference.

    table = beside_paper(results_table(groups, class_names, ddof=1), class_names)  # or None

Only for a sweep grouped by method on the paper's four classes: each method with a figure in the
paper gets three rows, ours (mean ± std over seeds), the paper's mean, and ours − paper.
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
