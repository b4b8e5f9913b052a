"""The MLP baseline (paper appendix C): a feed-forward classifier on [x_h, x_l].

python -m svae_lab.train model=mlp seed=0
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import Tensor
from torch.nn import functional as F

from svae_lab.models.base import Batch, FailureIdentifier, OptimizerFactory, TaskSpec
from svae_lab.models.components import build_mlp, hidden_sizes


class MLP(FailureIdentifier):
    """Classifier trained on the cross-entropy alone.

    Args:
        task: What the data decides (sizes, class names, dataset size).
        optimizer: Optimiser factory (Hydra `_partial_: true`).
        hidden: Hidden sizes (paper: [1024, 512, 512]).
    """

    def __init__(
        self,
        task: TaskSpec | Mapping,
        optimizer: OptimizerFactory,
        hidden: Sequence[int] = (1024, 512, 512),
    ) -> None:
        super().__init__(task, optimizer)
        self.classifier = build_mlp(
            self.task.n_beams + self.task.n_low_dim,
            hidden_sizes(hidden, "model.hidden"),
            self.task.n_classes,
        )

    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        """(B, H), (B, L) → (B, C) logits."""
        return self.classifier(torch.cat([x_h, x_l], dim=1))

    def loss_terms(self, batch: Batch) -> tuple[dict[str, Tensor], Tensor]:
        logits = self(batch["x_h"], batch["x_l"])  # (B, C)
        ce = F.cross_entropy(logits, batch["y"])
        return {"loss": ce, "ce": ce}, logits
