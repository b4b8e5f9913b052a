"""Shared look of the figures: one colour per class index, class display names, scan axes."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap, to_rgba
from matplotlib.patches import Patch

# Paper Fig. 5: blue normal, yellow row collision, green untraversable, red traversable.
# Further classes (another robot's class list) take the tab10 colours not used yet.
CLASS_COLORS = (
    "tab:blue",
    "#e8b400",
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:gray",
    "tab:olive",
    "tab:cyan",
    "tab:orange",
)

CLIP_THRESHOLD = 0.999
"""x_h at or above this is taken as "no return within the clip distance"."""

CLIPPED_ALPHA = 0.15
"""Clipped beams are drawn this faint: they show free directions without looking like hits."""

ROBOT_COLOR = "red"


def class_color(index: int) -> str:
    """The fixed colour of class `index` (paper numbering for the first four)."""
    return CLASS_COLORS[index % len(CLASS_COLORS)]


def class_cmap(n_classes: int) -> ListedColormap:
    """A colormap whose integer value k is class k's colour (values outside are masked)."""
    colors = [class_color(k) for k in range(n_classes)]
    return ListedColormap(colors).with_extremes(bad=to_rgba("white", 0.0))


def display_name(name: str, width: int = 14) -> str:
    """`untraversable_obstacle` → `untraversable\\nobstacle` for tick labels and legends."""
    return textwrap.fill(name.replace("_", " "), width=width)


def class_handles(class_names: Sequence[str]) -> list[Patch]:
    """Legend entries: one coloured patch per class."""
    return [
        Patch(color=class_color(k), label=name.replace("_", " "))
        for k, name in enumerate(class_names)
    ]


def style_scan_axes(ax: Axes, clip_m: float) -> None:
    """Square metric axes of ±clip with the robot drawn at the origin heading +y."""
    ax.set_xlim(-clip_m, clip_m)
    ax.set_ylim(-clip_m, clip_m)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3, linewidth=0.5)
    ax.tick_params(labelsize=7)
    ax.plot([0.0], [0.0], marker="^", color=ROBOT_COLOR, markersize=6, linestyle="none", zorder=5)


def check_labels(labels: np.ndarray, n_classes: int, what: str) -> np.ndarray:
    """Integer labels in [0, n_classes) (or -1 = unlabelled), else a precise ValueError."""
    labels = np.asarray(labels)
    if labels.ndim != 1:
        raise ValueError(f"{what}: expected a 1-D array of class indices, got shape {labels.shape}")
    bad = (labels < -1) | (labels >= n_classes)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{what}[{i}] = {labels[i]}: expected a class index in [0, {n_classes}) or -1"
        )
    return labels.astype(np.int64)
