"""The test set in latent space: encoder means coloured by actual class."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from svae_lab.figures._style import check_labels, class_color


def plot_latent_space(mu: np.ndarray, labels: np.ndarray, class_names: Sequence[str]) -> Figure:
    """Scatter of latent means by class; more than two dimensions are projected with PCA.

    Args:
        mu: (N, d) encoder means of the test set, d ≥ 2.
        labels: (N,) actual class indices (-1 = unlabelled, drawn grey).
        class_names: the robot's class names, indexed by label.

    Returns:
        A one-axes figure; the axis labels say whether they are z1, z2 or principal components.
    """
    mu = np.asarray(mu, dtype=np.float64)
    if mu.ndim != 2 or mu.shape[1] < 2:
        raise ValueError(f"plot_latent_space: mu must be (N, d) with d ≥ 2, got {mu.shape}")
    labels = check_labels(labels, len(class_names), "plot_latent_space: labels")
    if labels.shape[0] != mu.shape[0]:
        raise ValueError(f"plot_latent_space: {labels.shape[0]} labels for {mu.shape[0]} means")

    if mu.shape[1] == 2:
        points = mu
        xlabel, ylabel = "z1 (mean μ)", "z2 (mean μ)"
    else:
        # Only here: a 2-D latent (the SVAE's) needs no scikit-learn, nor does the report.
        from sklearn.decomposition import PCA

        pca = PCA(n_components=2).fit(mu)
        points = pca.transform(mu)  # (N, 2)
        share = 100 * pca.explained_variance_ratio_
        xlabel = f"PC 1 of μ ({share[0]:.0f}% of variance; PCA of {mu.shape[1]}-D latent)"
        ylabel = f"PC 2 of μ ({share[1]:.0f}% of variance)"

    fig = Figure(figsize=(6.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    handles = {}
    unlabelled = labels == -1
    if unlabelled.any():
        handles[-1] = ax.scatter(*points[unlabelled].T, s=4, color="lightgray", label="unlabelled")
    # Largest class first so the rare anomaly classes stay visible on top.
    present = [k for k in range(len(class_names)) if (labels == k).any()]
    for k in sorted(present, key=lambda k: -(labels == k).sum()):
        handles[k] = ax.scatter(
            *points[labels == k].T,
            s=6,
            alpha=0.6,
            linewidths=0,
            color=class_color(k),
            label=f"{class_names[k].replace('_', ' ')} ({(labels == k).sum()})",
        )
    in_class_order = [handles[k] for k in sorted(handles, key=lambda k: (k == -1, k))]
    ax.legend(handles=in_class_order, markerscale=3, fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(f"Test set in latent space ({mu.shape[0]} scans)")
    ax.grid(True, alpha=0.3)
    return fig
