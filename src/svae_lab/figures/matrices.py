"""Confusion matrices in the paper's layout (appendix A): columns actual, rows predicted."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from svae_lab.figures._style import display_name


def plot_confusion_matrix(
    matrix: np.ndarray,
    class_names: Sequence[str],
    title: str = "",
    std: np.ndarray | None = None,
) -> Figure:
    """A confusion matrix in percent, each cell annotated with its value (± std).

    Args:
        matrix: (C, C) percentages; column j is actual class j, row i predicted class i, so
            each column of a per-actual-class normalised matrix sums to 100.
        class_names: the C class names.
        title: figure title (e.g. the method and the number of seeds).
        std: (C, C) standard deviations over runs, in percent, or None.

    Returns:
        A figure with the matrix and its colour bar.
    """
    matrix = np.asarray(matrix, dtype=np.float64)
    n = len(class_names)
    if matrix.shape != (n, n):
        raise ValueError(
            f"plot_confusion_matrix: matrix has shape {matrix.shape}, expected ({n}, {n}) "
            f"for classes {list(class_names)}"
        )
    if std is not None:
        std = np.asarray(std, dtype=np.float64)
        if std.shape != matrix.shape:
            raise ValueError(
                f"plot_confusion_matrix: std has shape {std.shape}, expected {matrix.shape}"
            )

    size = 1.0 + 1.3 * n
    fig = Figure(figsize=(size + 1.6, size + 0.6), layout="constrained")
    ax = fig.add_subplot()
    image = ax.imshow(matrix, cmap="Blues", vmin=0.0, vmax=100.0)
    fontsize = 10 if n <= 5 else 8
    for i in range(n):
        for j in range(n):
            text = f"{matrix[i, j]:.2f}"
            if std is not None:
                text += f"\n±{std[i, j]:.2f}"
            color = "white" if matrix[i, j] > 60.0 else "black"
            ax.text(j, i, text, ha="center", va="center", color=color, fontsize=fontsize)

    names = [display_name(name) for name in class_names]
    ax.set_xticks(range(n), names, fontsize=9)
    ax.set_yticks(range(n), names, fontsize=9)
    ax.xaxis.set_ticks_position("top")
    ax.xaxis.set_label_position("top")
    ax.set_xlabel("Actual", fontweight="bold")
    ax.set_ylabel("Predicted", fontweight="bold")
    ax.tick_params(length=0)
    fig.colorbar(image, ax=ax, shrink=0.8, label="% of actual class")
    if title:
        fig.suptitle(title)
    return fig
