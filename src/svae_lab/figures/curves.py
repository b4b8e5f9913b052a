"""Figures of the evaluation beyond the paper: anomaly PR curves, reliability, robustness.

fig = plot_pr_curves({"svae": (precision, recall, "AP 0.91 ± 0.01")}, prevalence=0.06)
fig = plot_reliability({"svae": (confidence, accuracy, count)})
fig = plot_robustness({"svae": {"blocked_sector": (severity, kappa, kappa_std)}}, units)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

Curve = tuple[np.ndarray, np.ndarray, str]  # precision, recall, legend text


def plot_pr_curves(curves: Mapping[str, Curve], prevalence: float | None = None) -> Figure:
    """Precision against recall of "any anomaly", one line per method.

    Args:
        curves: method → (precision (K,), recall (K,), legend text such as its AP).
        prevalence: the share of anomalous steps, drawn as the precision of guessing.
    """
    figure = Figure(figsize=(5.2, 4.2))
    ax = figure.add_subplot()
    for method, (precision, recall, text) in curves.items():
        ax.step(recall, precision, where="post", label=f"{method} ({text})")
    if prevalence is not None:
        ax.axhline(prevalence, color="gray", lw=0.8, ls=":", label=f"guessing ({prevalence:.3f})")
    ax.set(xlabel="recall of anomalous steps", ylabel="precision", xlim=(0, 1), ylim=(0, 1.02))
    ax.set_title("anomaly vs normal, score 1 − p(normal)")
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(alpha=0.3)
    return figure


Reliability = tuple[np.ndarray, np.ndarray, np.ndarray]  # confidence, accuracy, count per bin


def plot_reliability(
    diagrams: Mapping[str, Reliability], edges: Sequence[float] | None = None
) -> Figure:
    """One reliability diagram per method: accuracy per confidence bin against the diagonal.

    Args:
        diagrams: method → (mean confidence (B,), accuracy (B,), steps (B,)) per bin; empty
            bins are NaN and not drawn.
        edges: (B + 1,) bin edges (default 15 equal bins on [0, 1]).
    """
    n = len(diagrams)
    columns = min(n, 3)
    rows = int(np.ceil(n / columns))
    figure = Figure(figsize=(3.2 * columns, 3.2 * rows), layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=False).ravel()
    for ax, (method, (confidence, accuracy, count)) in zip(axes, diagrams.items()):
        n_bins = len(count)
        bin_edges = np.linspace(0, 1, n_bins + 1) if edges is None else np.asarray(edges)
        full = np.asarray(count) > 0
        centres = 0.5 * (bin_edges[1:] + bin_edges[:-1])
        widths = np.diff(bin_edges)
        ax.bar(centres[full], np.asarray(accuracy)[full], width=widths[full], edgecolor="k",
               lw=0.4, color="tab:blue", label="accuracy")  # fmt: skip
        ax.plot(np.asarray(confidence)[full], np.asarray(accuracy)[full], "o", ms=3, color="k")
        ax.plot([0, 1], [0, 1], color="tab:red", lw=0.8, ls="--", label="calibrated")
        total = float(np.sum(count))
        ece = float(
            np.sum(np.abs(np.asarray(accuracy)[full] - np.asarray(confidence)[full]) *
                   np.asarray(count)[full]) / total
        ) if total else float("nan")  # fmt: skip
        ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="confidence (top class)", ylabel="accuracy")
        ax.set_title(f"{method}  ECE {ece:.3f}", fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    return figure


Series = tuple[np.ndarray, np.ndarray, np.ndarray]  # severity, mean, std over seeds


def plot_robustness(
    results: Mapping[str, Mapping[str, Mapping[str, Series]]],
    units: Mapping[str, str],
) -> Figure:
    """Score against severity, one column per fault, one row per score, one line per method.

    Args:
        results: score name ("kappa", "average accuracy") → method → fault → (severity (K,),
            mean (K,), std (K,)); severity 0 is the clean test set.
        units: fault → unit of its severity, for the x labels.
    """
    scores = list(results)
    faults = sorted({fault for by_method in results.values() for f in by_method.values()
                     for fault in f})  # fmt: skip
    figure = Figure(figsize=(2.8 * len(faults), 2.6 * len(scores)), layout="constrained")
    axes = figure.subplots(len(scores), len(faults), squeeze=False, sharey="row")
    for i, score in enumerate(scores):
        for j, fault in enumerate(faults):
            ax = axes[i, j]
            for method, by_fault in results[score].items():
                if fault not in by_fault:
                    continue
                severity, mean, std = (np.asarray(a, dtype=float) for a in by_fault[fault])
                line = ax.plot(severity, mean, "o-", ms=3, label=method)[0]
                if np.isfinite(std).any():
                    ax.fill_between(severity, mean - std, mean + std, alpha=0.15,
                                    color=line.get_color(), lw=0)  # fmt: skip
            ax.set_xlabel(f"{fault}\n({units.get(fault, 'severity')})", fontsize=8)
            if j == 0:
                ax.set_ylabel(score)
            ax.grid(alpha=0.3)
    axes[0, -1].legend(fontsize=7)
    return figure
