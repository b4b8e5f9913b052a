"""Model selection (docs/concepts.md#splits-seeds-and-model-selection-43): keep the weights of the
epoch with the best validation metric.

    best = BestWeights("val/avg_acc")
    trainer = L.Trainer(callbacks=[best], ...); trainer.fit(model, datamodule=dm)
    best.restore(model)   # the selected weights, then tested once

The weights are copied in memory after each validation that improves on the best so far (the
first one always), so nothing is written to disk and nothing is unpickled to test them; a method
without gradient steps (pca_mlr) is selected the same way as the others.
"""

from __future__ import annotations

import math

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback


class BestWeights(Callback):
    """Copies of the module's `state_dict` at its best `monitor` value (larger is better).

    Args:
        monitor: A metric the module logs in validation, e.g. `val/avg_acc`.
    """

    def __init__(self, monitor: str) -> None:
        self.monitor = monitor
        self.best_score: float | None = None
        self.best_epoch: int | None = None
        self.state_dict: dict[str, torch.Tensor] | None = None

    def on_validation_end(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        if trainer.sanity_checking:
            return
        if self.monitor not in trainer.callback_metrics:
            raise ValueError(
                f"select_metric: {self.monitor!r} is not logged in validation; logged: "
                f"{sorted(k for k in trainer.callback_metrics if k.startswith('val/'))}"
            )
        score = float(trainer.callback_metrics[self.monitor])
        score = -math.inf if math.isnan(score) else score
        if self.best_score is None or score > self.best_score:
            self.best_score, self.best_epoch = score, trainer.current_epoch
            self.state_dict = {k: v.detach().clone() for k, v in module.state_dict().items()}

    def restore(self, module: L.LightningModule) -> float:
        """Load the selected weights into `module`; returns their `monitor` value."""
        if self.state_dict is None:
            raise RuntimeError(f"no validation ran, so nothing was selected by {self.monitor}")
        module.load_state_dict(self.state_dict)
        return self.best_score
