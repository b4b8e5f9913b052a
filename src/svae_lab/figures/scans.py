"""LiDAR scans as point clouds: test reconstructions (paper Fig. 4) and the decoder grid (Fig. 5a).

    fig = plot_latent_grid(decode, robot.beam_angles_rad, robot.clip_m)
    fig.savefig("latent_grid.png")

Scans are drawn in metres with the robot (red triangle) at the origin heading +y. Beams with no
return within the clip distance (x_h ≥ 0.999) are drawn faint rather than omitted, so the free
directions stay visible without being mistaken for hits.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from svae_lab.figures._style import (
    CLIP_THRESHOLD,
    CLIPPED_ALPHA,
    check_labels,
    display_name,
    style_scan_axes,
)

ORIGINAL_COLOR = "tab:blue"
RECONSTRUCTION_COLOR = "tab:orange"


def scan_to_xy(x_h: np.ndarray, angles: np.ndarray, clip_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Normalised ranges to plot coordinates with the robot heading +y.

    Args:
        x_h: (..., H) ranges normalised by the clip distance, in [0, 1].
        angles: (H,) beam angles in rad, ROS LaserScan convention (0 ahead, CCW positive).
        clip_m: clip distance in metres that x_h was divided by.

    Returns:
        (x, y), each shaped like x_h, in metres: a beam at angle a and range r lies at
        (-r·sin a, r·cos a), so straight ahead is +y and a beam to the left has x < 0.
    """
    x_h = np.asarray(x_h, dtype=np.float64)
    angles = np.asarray(angles, dtype=np.float64)
    if angles.ndim != 1 or x_h.shape[-1:] != angles.shape:
        raise ValueError(
            f"scan_to_xy: x_h has shape {x_h.shape} but angles has shape {angles.shape}; "
            "expected the last axis of x_h to match the number of beam angles"
        )
    r = x_h * clip_m  # (..., H)
    return -r * np.sin(angles), r * np.cos(angles)


def _draw_scan(
    ax: Axes,
    x_h: np.ndarray,
    angles: np.ndarray,
    clip_m: float,
    color: str,
    label: str | None = None,
    size: float = 2.0,
) -> None:
    """One scan (H,) as points; clipped beams faint."""
    x, y = scan_to_xy(x_h, angles, clip_m)
    clipped = np.asarray(x_h) >= CLIP_THRESHOLD
    ax.scatter(x[~clipped], y[~clipped], s=size, color=color, linewidths=0, label=label)
    ax.scatter(x[clipped], y[clipped], s=size, color=color, alpha=CLIPPED_ALPHA, linewidths=0)


def _scan_panels(fig: Figure, rows: int, cols: int) -> np.ndarray:
    """(rows, cols) axes for scans, tick labels on the outer panels only.

    Every scan panel sets the same limits (`style_scan_axes`), so the axes are not shared:
    with 36 panels in one share group, matplotlib's bookkeeping of shared view limits was a
    quarter of the latent grid's drawing time. `label_outer` hides the inner panels' tick
    labels as sharing did, to the same pixels (tests/unit/figures/test_figures.py).
    """
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.ravel():
        ax.label_outer()
    return axes


def shown_scans(labels: np.ndarray, per_class: int = 3, seed: int = 0) -> dict[int, np.ndarray]:
    """The scans `plot_reconstructions` shows: class → its chosen indices, for each class
    present, so a caller can compute the reconstructions of those alone (and pass `indices`)."""
    rng = np.random.default_rng(seed)
    chosen = {}
    for k in np.unique(labels[labels >= 0]).tolist():
        members = np.flatnonzero(labels == k)
        chosen[k] = np.sort(rng.choice(members, size=min(per_class, members.size), replace=False))
    return chosen


def plot_reconstructions(
    x_h: np.ndarray,
    x_h_hat: np.ndarray,
    labels: np.ndarray,
    class_names: Sequence[str],
    angles: np.ndarray,
    clip_m: float,
    per_class: int = 3,
    seed: int = 0,
    indices: np.ndarray | None = None,
) -> Figure:
    """Test scans and their reconstructions overlaid, `per_class` of each class present.

    Args:
        x_h: (N, H) original normalised scans.
        x_h_hat: (N, H) reconstructions (decoder means) of the same scans.
        labels: (N,) actual class indices (-1 = unlabelled, never shown).
        class_names: the robot's class names, indexed by label.
        angles: (H,) beam angles in rad.
        clip_m: clip distance in metres.
        per_class: scans shown per class (fewer if the class has fewer).
        seed: seed of the reproducible choice of scans.
        indices: (N,) the scans' numbers for the titles (default 0 … N − 1): with the rows of
            `shown_scans` alone, the figure is the one of the whole set.

    Returns:
        A figure with one row per class present and `per_class` columns; each panel's title
        gives the test index and the mean absolute reconstruction error in metres.
    """
    x_h, x_h_hat = np.asarray(x_h), np.asarray(x_h_hat)
    if x_h.ndim != 2 or x_h.shape != x_h_hat.shape:
        raise ValueError(
            f"plot_reconstructions: x_h {x_h.shape} and x_h_hat {x_h_hat.shape} must both be (N, H)"
        )
    labels = check_labels(labels, len(class_names), "plot_reconstructions: labels")
    if labels.shape[0] != x_h.shape[0]:
        raise ValueError(f"plot_reconstructions: {labels.shape[0]} labels for {x_h.shape[0]} scans")
    if per_class < 1:
        raise ValueError(f"plot_reconstructions: per_class must be ≥ 1, got {per_class}")
    shown = shown_scans(labels, per_class, seed)
    if not shown:
        raise ValueError("plot_reconstructions: no labelled scans to show")

    fig = Figure(figsize=(2.4 * per_class, 2.5 * len(shown) + 0.6), layout="constrained")
    axes = _scan_panels(fig, len(shown), per_class)
    for row, (k, chosen) in enumerate(shown.items()):
        for col, ax in enumerate(axes[row]):
            style_scan_axes(ax, clip_m)
            if col >= chosen.size:
                ax.set_axis_off()
                continue
            i = chosen[col]
            # Smaller reconstruction points on top of larger originals keep both visible.
            _draw_scan(ax, x_h[i], angles, clip_m, ORIGINAL_COLOR, "original", size=5.0)
            _draw_scan(
                ax, x_h_hat[i], angles, clip_m, RECONSTRUCTION_COLOR, "reconstruction", size=1.5
            )
            mae_m = float(np.abs(x_h[i] - x_h_hat[i]).mean() * clip_m)
            ax.set_title(f"#{i if indices is None else indices[i]}  MAE {mae_m:.2f} m", fontsize=8)
        axes[row, 0].set_ylabel(display_name(class_names[k], width=24), fontsize=9)
    fig.legend(
        *axes[0, 0].get_legend_handles_labels(),
        loc="outside lower center",
        ncols=2,
        markerscale=4,
        fontsize=9,
    )
    fig.suptitle(
        f"Test scans and reconstructions (m; robot at origin heading +y; clip {clip_m:g} m)",
        fontsize=10,
    )
    return fig


def plot_latent_grid(
    decode: Callable[[np.ndarray], np.ndarray],
    angles: np.ndarray,
    clip_m: float,
    values: np.ndarray = np.linspace(-2, 2, 6),  # noqa: B008 (read-only default)
) -> Figure:
    """Scans decoded from a grid of 2-D latent points (paper Fig. 5a).

    Args:
        decode: maps a (N, 2) float32 array of z to (N, H) normalised scans in [0, 1].
        angles: (H,) beam angles in rad.
        clip_m: clip distance in metres.
        values: (V,) latent values; z1 runs along the columns, z2 decreases down the rows.

    Returns:
        A figure of V × V scan panels titled "z=(z1, z2)".
    """
    values = np.asarray(values, dtype=np.float32)
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"plot_latent_grid: values must be a non-empty 1-D array, got {values!r}")
    n = values.size
    z1, z2 = np.meshgrid(values, values[::-1])  # (V, V): row i has z2 = values[-1 - i]
    z = np.stack([z1.ravel(), z2.ravel()], axis=1).astype(np.float32)  # (V·V, 2)
    scans = np.asarray(decode(z))  # (V·V, H)
    if scans.shape != (z.shape[0], len(angles)):
        raise ValueError(
            f"plot_latent_grid: decode returned shape {scans.shape} for {z.shape[0]} latent "
            f"points; expected ({z.shape[0]}, {len(angles)}): one scan per point, one value "
            "per beam"
        )
    decimals = 1 if np.allclose(values, np.round(values, 1)) else 2

    fig = Figure(figsize=(1.6 * n + 0.4, 1.6 * n + 0.7), layout="constrained")
    axes = _scan_panels(fig, n, n)
    for i, ax in enumerate(axes.ravel()):
        style_scan_axes(ax, clip_m)
        _draw_scan(ax, scans[i], angles, clip_m, ORIGINAL_COLOR)
        ax.set_title(f"z=({z[i, 0]:.{decimals}f}, {z[i, 1]:.{decimals}f})", fontsize=8)
    fig.suptitle(
        "Scans decoded from a 2-D latent grid (z1 along columns, z2 down the rows)\n"
        f"metres; robot (red) at origin heading +y; ranges clipped at {clip_m:g} m",
        fontsize=10,
    )
    return fig
