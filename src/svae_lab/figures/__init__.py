"""Figures for MLflow artefacts and the report; each function returns a `Figure` to save.

    from svae_lab.figures import plot_confusion_matrix
    fig = plot_confusion_matrix(matrix, robot.class_names, title="svae")
    fig.savefig("confusion.png")

Figures are built with `matplotlib.figure.Figure`, never pyplot, so no global state is left.
"""

from svae_lab.figures.latent import plot_latent_space
from svae_lab.figures.matrices import plot_confusion_matrix
from svae_lab.figures.scans import (
    plot_latent_grid,
    plot_reconstructions,
    scan_to_xy,
    shown_scans,
)
from svae_lab.figures.timeline import hold_over_resets, plot_sensitivity, plot_timeline

__all__ = [
    "hold_over_resets",
    "plot_confusion_matrix",
    "plot_latent_grid",
    "plot_latent_space",
    "plot_reconstructions",
    "plot_sensitivity",
    "plot_timeline",
    "scan_to_xy",
    "shown_scans",
]
