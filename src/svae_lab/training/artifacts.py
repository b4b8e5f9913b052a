"""The artefacts of a finished run (docs/architecture.md#tracking), written to a folder that MLflow
then logs.

- `confusion.json|csv|png`: test confusion matrix, counts and percent per actual class
  (paper layout: columns actual, rows predicted);
- `timeline.npz|png`: one test run, true vs predicted labels and class probabilities, with the
  output held over operator resets (paper appendix B); the same run for every method;
- generative methods: `reconstructions.png` (test scans per class, original vs reconstruction),
  `latent_space.png` (test-set latent means), `latent_grid.png` (2-D latents only, paper Fig. 5a);
- `model/`: the selected network as `network.json` (its sizes) and `network.pt` (its `state_dict`,
  plain tensors: `svae_lab.models.networks.read_network` rebuilds it without unpickling), the x_l
  standardisation statistics and the robot config.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import torch
from matplotlib.figure import Figure
from omegaconf import OmegaConf

from svae_lab.core.robot import RobotConfig
from svae_lab.data.datamodule import FieldDataModule
from svae_lab.evaluation.confusion import percent_predicted_by_actual
from svae_lab.figures import (
    hold_over_resets,
    plot_confusion_matrix,
    plot_latent_grid,
    plot_latent_space,
    plot_reconstructions,
    plot_timeline,
    shown_scans,
)
from svae_lab.models.base import FailureIdentifier
from svae_lab.models.networks import save_network


def _save(figure: Figure, path: Path) -> None:
    figure.savefig(path, dpi=110, bbox_inches="tight")


def write_confusion(
    counts: np.ndarray, class_names: list[str], out: Path, figure: bool = True
) -> None:
    percent = percent_predicted_by_actual(counts)
    (out / "confusion.json").write_text(
        json.dumps(
            {
                "class_names": class_names,
                "counts_actual_by_predicted": counts.astype(int).tolist(),
                "percent_predicted_by_actual": percent.round(4).tolist(),
            },
            indent=2,
        )
    )
    with (out / "confusion.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["predicted \\ actual (%)", *class_names])
        for name, row in zip(class_names, percent):
            writer.writerow([name, *(f"{value:.2f}" for value in row)])
    if not figure:
        return
    _save(plot_confusion_matrix(percent, class_names, title="test confusion (% of actual)"),
          out / "confusion.png")  # fmt: skip


@torch.no_grad()
def _in_chunks(function, *arrays: np.ndarray, chunk: int = 2048) -> np.ndarray:
    outputs = []
    for start in range(0, len(arrays[0]), chunk):
        tensors = [torch.from_numpy(np.ascontiguousarray(a[start : start + chunk])) for a in arrays]
        outputs.append(function(*tensors).cpu().numpy())
    return np.concatenate(outputs)


def write_artifacts(
    model: FailureIdentifier,
    datamodule: FieldDataModule,
    robot: RobotConfig,
    out: Path,
    figures: bool = True,
) -> None:
    """Write every artefact of a trained (selected) model into `out`; without the PNG figures
    (`tracking.log_figures=false`) the data and the model only."""
    out.mkdir(parents=True, exist_ok=True)
    model = model.cpu().eval()
    class_names = list(robot.class_names)
    if model.test_confusion is not None:
        write_confusion(model.test_confusion, class_names, out, figures)

    run = datamodule.test_run()
    probs = _in_chunks(model.predict_proba, run["x_h"], run["x_l"].astype(np.float32))
    pred, probs = hold_over_resets(probs.argmax(axis=1), probs, run["reset"])
    np.savez_compressed(
        out / "timeline.npz", run_id=run["run_id"], t=run["t"], y_true=run["y"],
        y_pred=pred, probs=probs, reset=run["reset"], class_names=np.array(class_names),
    )  # fmt: skip
    if figures:
        title = f"test run {run['run_id']} (output held over operator resets)"
        _save(plot_timeline(run["t"], run["y"], pred, probs, class_names, title=title),
              out / "timeline.png")  # fmt: skip

    if model.is_generative and figures:
        test = datamodule.test_split
        x_l = datamodule.stats.apply(test.x_l)
        # Only the scans the figure shows: a season's test split need not fit in memory twice.
        rows = np.concatenate(list(shown_scans(test.y).values()))
        x_h = np.asarray(test.x_h[rows])
        reconstruction = _in_chunks(model.reconstruct, x_h, x_l[rows])
        angles = robot.beam_angles_rad
        figure = plot_reconstructions(
            x_h, reconstruction, test.y[rows], class_names, angles, robot.clip_m, indices=rows
        )
        _save(figure, out / "reconstructions.png")
        mu = _in_chunks(lambda a, b: model.encode(a, b)[0], test.x_h, x_l)
        _save(plot_latent_space(mu, test.y, class_names), out / "latent_space.png")
        if model.latent_dim == 2:

            def decode(z: np.ndarray) -> np.ndarray:
                with torch.no_grad():
                    return model.decode(torch.from_numpy(z.astype(np.float32))).numpy()

            _save(plot_latent_grid(decode, angles, robot.clip_m), out / "latent_grid.png")

    model_dir = out / "model"
    save_network(model.network, model_dir)
    datamodule.stats.save(model_dir / "feature_stats.json")
    OmegaConf.save(OmegaConf.structured(robot), model_dir / "robot.yaml")
