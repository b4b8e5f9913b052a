"""One test run over time (paper Fig. 5b and appendix B): labels, outputs, class probabilities.

    pred, probs = hold_over_resets(pred, probs, reset)
    fig = plot_timeline(t, y_true, pred, probs, robot.class_names, title="svae, seed 0")

The paper holds each detector's output over the operator's resets (the robot was picked up
and repositioned), so callers pass outputs through `hold_over_resets` before plotting them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from svae_lab.figures._style import check_labels, class_cmap, class_color, class_handles


def hold_over_resets(
    pred: np.ndarray, probs: np.ndarray, reset: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Keep the previous step's output wherever the operator reset the robot (appendix B).

    Consecutive resets all keep the output from before the first of them; a reset at step 0
    has no previous output and keeps its own.

    Args:
        pred: (T,) predicted class per step.
        probs: (T, C) class probabilities per step.
        reset: (T,) True where the step follows a discontinuity.

    Returns:
        New (pred, probs) arrays; the inputs are not modified.
    """
    pred, probs, reset = np.asarray(pred), np.asarray(probs), np.asarray(reset, dtype=bool)
    if pred.ndim != 1 or reset.shape != pred.shape or probs.shape[:1] != pred.shape:
        raise ValueError(
            f"hold_over_resets: expected pred (T,), probs (T, C), reset (T,); got "
            f"{pred.shape}, {probs.shape}, {reset.shape}"
        )
    steps = np.arange(pred.shape[0])
    own = ~reset
    own[:1] = True
    source = np.maximum.accumulate(np.where(own, steps, 0))  # (T,) last non-reset step
    return pred[source], probs[source]


def _edges(t: np.ndarray) -> np.ndarray:
    """(T + 1,) cell edges halfway between the time stamps, so each step owns its interval."""
    if t.size == 1:
        return np.array([t[0] - 0.5, t[0] + 0.5])
    middle = 0.5 * (t[1:] + t[:-1])
    return np.concatenate([[2 * t[0] - middle[0]], middle, [2 * t[-1] - middle[-1]]])


def _label_band(
    ax: Axes,
    edges: np.ndarray,
    labels: np.ndarray,
    n_classes: int,
    span: tuple[float, float],
    alpha: float = 1.0,
    vertical: bool = False,
) -> None:
    """Colour each step by its class over `span` of the other axis; -1 (unlabelled) stays blank."""
    values = np.ma.masked_less(labels.astype(float), 0)[None, :]  # (1, T)
    across = np.asarray(span)
    mesh = (across, edges, values.T) if vertical else (edges, across, values)
    ax.pcolormesh(*mesh, cmap=class_cmap(n_classes), vmin=-0.5, vmax=n_classes - 0.5, alpha=alpha)


def _check_time(t: np.ndarray, what: str) -> np.ndarray:
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"{what}: t must be a non-empty 1-D array of times, got shape {t.shape}")
    if (np.diff(t) <= 0).any():
        i = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise ValueError(f"{what}: t[{i}] = {t[i]} does not increase from t[{i - 1}] = {t[i - 1]}")
    return t


def plot_timeline(
    t: np.ndarray,
    y_true: np.ndarray,
    y_pred: np.ndarray,
    probs: np.ndarray,
    class_names: Sequence[str],
    title: str = "",
) -> Figure:
    """One method on one run: shading = actual class, top bar = output, lines = probabilities.

    Args:
        t: (T,) increasing time stamps in s.
        y_true: (T,) actual class per step (-1 = unlabelled, unshaded).
        y_pred: (T,) predicted class per step.
        probs: (T, C) class probabilities per step.
        class_names: the C class names.
        title: figure title (e.g. the method).

    Returns:
        A figure of two axes sharing time: the output bar above the probability plot.
    """
    n = len(class_names)
    t = _check_time(t, "plot_timeline")
    y_true = check_labels(y_true, n, "plot_timeline: y_true")
    y_pred = check_labels(y_pred, n, "plot_timeline: y_pred")
    probs = np.asarray(probs, dtype=np.float64)
    if y_true.shape != t.shape or y_pred.shape != t.shape or probs.shape != (t.size, n):
        raise ValueError(
            f"plot_timeline: expected y_true ({t.size},), y_pred ({t.size},), "
            f"probs ({t.size}, {n}); got {y_true.shape}, {y_pred.shape}, {probs.shape}"
        )

    fig = Figure(figsize=(10.0, 3.6), layout="constrained")
    bar, ax = fig.subplots(2, 1, sharex=True, height_ratios=[1, 7])
    edges = _edges(t)
    _label_band(bar, edges, y_pred, n, (0.0, 1.0))
    bar.set_yticks([0.5], ["output"], fontsize=9)
    bar.tick_params(bottom=False, left=False)

    _label_band(ax, edges, y_true, n, (0.0, 1.05), alpha=0.25)
    for k in range(n):
        ax.plot(t, probs[:, k], color=class_color(k), linewidth=1.2)
    ax.set_xlim(edges[0], edges[-1])
    ax.set_ylim(0.0, 1.05)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("class probability")
    fig.legend(
        handles=class_handles(class_names),
        title="shading: actual",
        loc="outside right center",
        fontsize=8,
        title_fontsize=8,
    )
    if title:
        fig.suptitle(title)
    return fig


def plot_sensitivity(
    t: np.ndarray,
    y_true: np.ndarray,
    predictions: Mapping[str, np.ndarray],
    class_names: Sequence[str],
) -> Figure:
    """Paper Fig. 5b: one colour column per method over time, ground truth first.

    Args:
        t: (T,) increasing time stamps in s; time runs down the columns.
        y_true: (T,) actual class per step (-1 = unlabelled, blank).
        predictions: method name → (T,) predicted classes (already held over resets).
        class_names: the C class names.

    Returns:
        A one-axes figure with a class legend.
    """
    n = len(class_names)
    t = _check_time(t, "plot_sensitivity")
    columns = {"ground truth": check_labels(y_true, n, "plot_sensitivity: y_true")}
    for name, pred in predictions.items():
        columns[name] = check_labels(pred, n, f"plot_sensitivity: predictions[{name!r}]")
    for name, labels in columns.items():
        if labels.shape != t.shape:
            raise ValueError(
                f"plot_sensitivity: {name!r} has {labels.shape[0]} steps, expected {t.size}"
            )

    fig = Figure(figsize=(1.1 * len(columns) + 2.4, 6.0), layout="constrained")
    ax = fig.add_subplot()
    edges = _edges(t)
    for j, labels in enumerate(columns.values()):
        _label_band(ax, edges, labels, n, (j + 0.08, j + 0.92), vertical=True)
    ax.set_xlim(0.0, len(columns))
    ax.set_ylim(edges[-1], edges[0])  # time runs downward, as in the paper
    ax.set_xticks(
        np.arange(len(columns)) + 0.5,
        list(columns),
        rotation=45,
        ha="right",
        fontsize=9,
    )
    ax.tick_params(axis="x", length=0)
    ax.set_ylabel("time (s)")
    for side in ("top", "right", "bottom"):
        ax.spines[side].set_visible(False)
    fig.legend(handles=class_handles(class_names), loc="outside right upper", fontsize=8)
    return fig
