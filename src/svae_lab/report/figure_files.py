"""The report's figures, from the runs' artefacts (docs/architecture.md#tracking).

- confusion matrices with ± std (appendix A), drawn by `svae_lab.figures.plot_confusion_matrix`;
- reconstructions per class and the decoder latent grid (paper Fig. 4, 5a): copied from the
  median-kappa seed of the best group whose runs have a 2-D latent (`latent_grid.png`);
- the sensitivity timeline (Fig. 5b): every group's median-kappa seed on the same test run.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from mlflow.tracking import MlflowClient

from svae_lab.figures.matrices import plot_confusion_matrix
from svae_lab.figures.timeline import plot_sensitivity
from svae_lab.report.runs import Group, RunRecord


class Artifacts:
    """Downloads run artefacts once each into a scratch folder."""

    def __init__(self, client: MlflowClient, scratch: Path) -> None:
        self.client = client
        self.scratch = scratch
        self._names: dict[str, set[str]] = {}

    def names(self, run: RunRecord) -> set[str]:
        """The top-level artefact names of a run."""
        if run.run_id not in self._names:
            entries = self.client.list_artifacts(run.run_id)
            self._names[run.run_id] = {entry.path for entry in entries}
        return self._names[run.run_id]

    def fetch(self, run: RunRecord, name: str) -> Path:
        if name not in self.names(run):
            raise FileNotFoundError(f"run {run.name} ({run.run_id}) has no artefact {name!r}")
        # a run id from a shared store is no path: the folder is named by its digest
        target = self.scratch / hashlib.sha256(run.run_id.encode()).hexdigest()[:16]
        target.mkdir(parents=True, exist_ok=True)
        return Path(self.client.download_artifacts(run.run_id, name, str(target)))

    def json(self, run: RunRecord, name: str) -> dict:
        """A JSON artefact of the run, parsed."""
        return json.loads(self.fetch(run, name).read_text())

    def confusion(self, run: RunRecord, class_names: list[str]) -> dict:
        """The run's `confusion.json`, checked against the sweep's class list."""
        path = self.fetch(run, "confusion.json")
        confusion = json.loads(path.read_text())
        if confusion.get("class_names") != class_names:
            raise ValueError(
                f"{path.name} of run {run.name} ({run.run_id}): class_names "
                f"{confusion.get('class_names')}, expected {class_names}"
            )
        return confusion


def save(figure: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110, bbox_inches="tight")
    return path


def confusion_figure(
    mean: np.ndarray, std: np.ndarray, class_names: list[str], title: str, path: Path
) -> Path:
    std = None if np.isnan(std).all() else np.nan_to_num(std)
    return save(plot_confusion_matrix(mean, class_names, title=title, std=std), path)


def copy_latent_figures(
    groups: list[Group], artifacts: Artifacts, out_dir: Path
) -> tuple[Group, RunRecord, dict[str, Path]] | None:
    """Fig. 4 and 5a of the best group (by mean average accuracy) that has a 2-D latent.

    Returns:
        (group, its median-kappa run, {"reconstructions": path, "latent_grid": path}), or None
        when no group's median run has a `latent_grid.png`.
    """
    ranked = sorted(
        (group for group in groups if group.counted),
        key=lambda g: -np.mean([run.metrics["test/avg_acc"] for run in g.counted]),
    )
    for group in ranked:
        run = group.median_kappa_run()
        if "latent_grid.png" not in artifacts.names(run):
            continue
        copied = {}
        for name in ("reconstructions", "latent_grid"):
            if f"{name}.png" in artifacts.names(run):
                target = out_dir / f"{name}_{slug(group.label)}.png"
                out_dir.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(artifacts.fetch(run, f"{name}.png"), target)
                copied[name] = target
        return group, run, copied
    return None


@dataclass
class Sensitivity:
    path: Path
    test_run: str
    shown: list[tuple[Group, RunRecord]]
    skipped: list[str]  # why a group is not in the figure


def sensitivity_figure(
    groups: list[Group], artifacts: Artifacts, class_names: list[str], path: Path
) -> Sensitivity | None:
    """Fig. 5b from each group's median-kappa `timeline.npz`; all must share one test run."""
    reference, predictions, shown, skipped = None, {}, [], []
    for group in groups:
        run = group.median_kappa_run()
        if run is None:
            skipped.append(f"{group.label}: no finished run")
            continue
        if "timeline.npz" not in artifacts.names(run):
            skipped.append(f"{group.label}: run {run.name} has no timeline.npz")
            continue
        with np.load(artifacts.fetch(run, "timeline.npz")) as npz:
            timeline = {key: npz[key] for key in ("run_id", "t", "y_true", "y_pred")}
        if reference is None:
            reference = timeline
        elif str(timeline["run_id"]) != str(reference["run_id"]) or not np.array_equal(
            timeline["t"], reference["t"]
        ):
            skipped.append(
                f"{group.label}: its timeline is of test run {timeline['run_id']}, "
                f"not {reference['run_id']}"
            )
            continue
        predictions[group.label] = timeline["y_pred"]
        shown.append((group, run))
    if reference is None:
        return None
    figure = plot_sensitivity(reference["t"], reference["y_true"], predictions, class_names)
    figure.suptitle(f"test run {reference['run_id']}", x=0.02, ha="left")
    return Sensitivity(save(figure, path), str(reference["run_id"]), shown, skipped)


def slug(label: str) -> str:
    """A label as a file-name part: `loss.alpha_factor=0.1` → `loss.alpha_factor-0.1`.

    Only ASCII letters, digits, `.`, `_` and `-` are kept, and never a leading dot, so no label
    (a sweep id from a shared store, say `..`) can name a hidden file or a folder above. The
    result may be empty; callers that need a name fall back to something else.
    """
    kept = "".join(
        char if char.isascii() and (char.isalnum() or char in "._") else "-" for char in label
    )
    return "-".join(part for part in kept.split("-") if part).lstrip(".")
