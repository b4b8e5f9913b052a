"""What every method's LightningModule shares: the task it is built for, metrics and logging.

A method's LightningModule subclasses `FailureIdentifier` (or `GenerativeFailureIdentifier` when
its network has a decoder), sets `self.network` (its plain `Network`, `<method>/torch_model.py`)
and provides `loss_terms`; the base class logs the loss terms and the paper's scores
(docs/architecture.md#tracking), which `svae_lab.core.scores.scores` computes from each
stage's torchmetrics `MulticlassConfusionMatrix`, and keeps the test confusion matrix for the
training code's artefacts.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Mapping
from typing import Any, ClassVar

import numpy as np
import torch
from lightning import LightningModule
from torch import Tensor, nn
from torchmetrics.classification import MulticlassConfusionMatrix

from svae_lab.core.scores import scores
from svae_lab.models.components import GenerativeNetwork, Network
from svae_lab.models.losses import LossConfig
from svae_lab.models.task import TaskSpec

Batch = Mapping[str, Tensor]
OptimizerFactory = Callable[[Iterable[nn.Parameter]], torch.optim.Optimizer]


class FailureIdentifier(LightningModule, ABC):
    """Base of the five methods: logging, val/test scores and the inference API.

    Subclasses set `self.network` in `__init__` and implement
    `loss_terms(batch) -> (terms, logits)`, where `terms` holds `loss` and, where the method has
    them, `recon`, `kl`, `ce`. Nothing else is state: the network's `state_dict` is the model.

    Args:
        task: What the data decides (sizes, class names, dataset size), or a mapping of it.
        optimizer: Optimiser factory completed with the parameters (Hydra `_partial_: true`);
            None for a method without gradient training.
    """

    is_generative: bool = False
    network: Network

    def __init__(self, task: TaskSpec | Mapping, optimizer: OptimizerFactory | None) -> None:
        super().__init__()
        self.task = TaskSpec.from_mapping(task)
        self.optimizer_factory = optimizer
        self.confusion = nn.ModuleDict(
            {stage: MulticlassConfusionMatrix(self.task.n_classes) for stage in ("val", "test")}
        )
        self.test_confusion: np.ndarray | None = None
        # One optimiser step per batch, taken in `training_step`: Lightning's automatic
        # optimisation wraps each step in a closure and hooks, a noticeable share of a small
        # network's step. Lightning then refuses `gradient_clip_val` and
        # `accumulate_grad_batches`, which none of the paper's methods uses.
        self.automatic_optimization = False
        self._epoch_sums: dict[str, dict[str, tuple[Tensor, int]]] = {}  # stage → term → sum, n

    @abstractmethod
    def loss_terms(self, batch: Batch) -> tuple[dict[str, Tensor], Tensor]:
        """Loss terms (scalars) and logits (B, C) of one batch."""

    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        """(B, H), (B, L) → (B, C) logits."""
        return self.network(x_h, x_l)

    def predict_proba(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        """(B, H), (B, L) → (B, C) class probabilities q(y | x)."""
        with torch.no_grad():
            return torch.softmax(self(x_h, x_l), dim=1)

    def planned_epochs(self, max_epochs: int) -> int:
        """Epochs the Trainer must run for a training budget of `max_epochs`."""
        return max_epochs

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return self.optimizer_factory(self.parameters())

    def log_terms(self, stage: str, terms: Mapping[str, Tensor], batch_size: int) -> None:
        """Add `<stage>/<term>` to the epoch means weighted by batch size (logged at epoch end).

        Summed here rather than passed to `self.log` every step: Lightning's per-call bookkeeping
        costs about as much as a whole training step of the small methods.
        """
        sums = self._epoch_sums.setdefault(stage, {})
        for name, value in terms.items():
            total, count = sums.get(name, (0.0, 0))
            sums[name] = (total + value.detach() * batch_size, count + batch_size)

    def _log_epoch_means(self, stage: str) -> None:
        sums = self._epoch_sums.pop(stage, {})
        means = {f"{stage}/{name}": total / count for name, (total, count) in sums.items()}
        if means:
            self.log_dict(means, on_step=False, on_epoch=True)

    def on_train_epoch_end(self) -> None:
        self._log_epoch_means("train")

    def training_step(self, batch: Batch, batch_idx: int) -> Tensor:
        terms, _ = self.loss_terms(batch)
        self.log_terms("train", terms, len(batch["y"]))
        optimizer = self.optimizers()  # Lightning's wrapper: precision plugins still apply
        optimizer.zero_grad()
        self.manual_backward(terms["loss"])
        optimizer.step()
        return terms["loss"]

    def validation_step(self, batch: Batch, batch_idx: int) -> None:
        self._evaluate("val", batch)

    def test_step(self, batch: Batch, batch_idx: int) -> None:
        self._evaluate("test", batch)

    def _evaluate(self, stage: str, batch: Batch) -> None:
        terms, logits = self.loss_terms(batch)
        self.log_terms(stage, terms, len(batch["y"]))
        self.confusion[stage].update(logits.argmax(dim=1), batch["y"])

    def _take_confusion(self, stage: str) -> np.ndarray:
        """The stage's (C, C) counts of the epoch, rows = actual class; the state is reset."""
        confusion = self.confusion[stage].compute().cpu().numpy()
        self.confusion[stage].reset()
        return confusion

    def _log_scores(self, metrics: Mapping[str, float]) -> None:
        # In float32, as the loss terms are; the scores themselves are computed in float64.
        as_tensors = {
            key: torch.tensor(value, dtype=torch.float32, device=self.device)
            for key, value in metrics.items()
        }
        self.log_dict(as_tensors, on_step=False, on_epoch=True)

    def on_validation_epoch_end(self) -> None:
        self._log_epoch_means("val")
        result = scores(self._take_confusion("val"))
        self._log_scores({"val/kappa": result["kappa"], "val/avg_acc": result["avg_acc"]})

    def on_test_epoch_end(self) -> None:
        self._log_epoch_means("test")
        self.test_confusion = self._take_confusion("test")
        result = scores(self.test_confusion)
        metrics = {"test/kappa": result["kappa"], "test/avg_acc": result["avg_acc"]}
        for name, recall in zip(self.task.class_names, result["recall"], strict=True):
            metrics[f"test/acc/{name}"] = recall
        self._log_scores(metrics)


class GenerativeFailureIdentifier(FailureIdentifier):
    """A method whose network (`network_class`) has an encoder q(z | x) and a decoder of x_h;
    adds `test/recon_mae_m`.

    Args:
        task: What the data decides (sizes, class names, dataset size).
        optimizer: Optimiser factory (Hydra `_partial_: true`).
        loss: The loss settings (`LossConfig` or the model config's `loss` node).
        **sizes: The network's `latent_dim`, `encoder_hidden`, `decoder_hidden`,
            `classifier_hidden`.
    """

    is_generative = True
    network: GenerativeNetwork
    network_class: ClassVar[type[GenerativeNetwork]]

    def __init__(
        self,
        task: TaskSpec | Mapping,
        optimizer: OptimizerFactory,
        loss: LossConfig | Mapping | None = None,
        **sizes: Any,
    ) -> None:
        super().__init__(task, optimizer)
        self.loss_config = LossConfig.from_mapping(loss)
        self.network = self.network_class(**self.task.network_sizes(), **sizes)

    @property
    def alpha(self) -> float:
        """α, the weight of the classification term of the SVAE loss, for this task."""
        return self.loss_config.alpha(self.task)

    @property
    def latent_dim(self) -> int:
        return self.network.latent_dim

    def encode(self, x_h: Tensor, x_l: Tensor) -> tuple[Tensor, Tensor]:
        """(B, H), (B, L) → (mu, log_var) of q(z | x), each (B, d)."""
        return self.network.encode(x_h, x_l)

    def decode(self, z: Tensor) -> Tensor:
        """(B, d) → (B, H) mean of the reconstructed x_h."""
        return self.network.decode(z)

    def reconstruct(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        """(B, H), (B, L) → (B, H) x̂_h decoded from mu (no sampling)."""
        with torch.no_grad():
            mu, _ = self.encode(x_h, x_l)
            return self.decode(mu)

    def test_step(self, batch: Batch, batch_idx: int) -> None:
        super().test_step(batch, batch_idx)
        x_h_hat = self.reconstruct(batch["x_h"], batch["x_l"])  # (B, H)
        # Each batch holds B·H points, so the batch-size-weighted epoch mean is the mean per point.
        mae_m = (x_h_hat - batch["x_h"]).abs().mean() * self.task.clip_m
        self.log_terms("test", {"recon_mae_m": mae_m}, len(batch["y"]))
