"""Training the MLP baseline (paper appendix C) on the cross-entropy alone.

python -m svae_lab.train model=mlp seed=0
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from torch import Tensor
from torch.nn import functional as F

from svae_lab.models.base import Batch, FailureIdentifier, OptimizerFactory
from svae_lab.models.mlp.torch_model import MLPNetwork
from svae_lab.models.task import TaskSpec


class MLP(FailureIdentifier):
    """Classifier trained on the cross-entropy alone.

    Args:
        task: What the data decides (sizes, class names, dataset size).
        optimizer: Optimiser factory (Hydra `_partial_: true`).
        hidden: Hidden sizes of the `MLPNetwork` (paper: [1024, 512, 512]).
    """

    network: MLPNetwork

    def __init__(
        self,
        task: TaskSpec | Mapping,
        optimizer: OptimizerFactory,
        hidden: Sequence[int] = (1024, 512, 512),
    ) -> None:
        super().__init__(task, optimizer)
        self.network = MLPNetwork(**self.task.network_sizes(), hidden=hidden)

    def loss_terms(self, batch: Batch) -> tuple[dict[str, Tensor], Tensor]:
        logits = self.network(batch["x_h"], batch["x_l"])  # (B, C)
        ce = F.cross_entropy(logits, batch["y"])
        return {"loss": ce, "ce": ce}, logits
