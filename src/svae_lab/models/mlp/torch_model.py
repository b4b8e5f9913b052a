"""The MLP baseline's network (paper appendix C): a feed-forward classifier on [x_h, x_l]."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor

from svae_lab.models.components import Network, build_mlp, hidden_sizes


class MLPNetwork(Network):
    """q(y | x_h, x_l) as one MLP.

    Args:
        n_beams: H, the size of x_h.
        n_low_dim: L, the size of x_l.
        n_classes: C, the number of classes.
        hidden: Hidden sizes (paper: [1024, 512, 512]).
    """

    kind = "mlp"

    def __init__(
        self, n_beams: int, n_low_dim: int, n_classes: int, hidden: Sequence[int] = (1024, 512, 512)
    ) -> None:
        super().__init__()
        self.n_beams, self.n_low_dim, self.n_classes = n_beams, n_low_dim, n_classes
        self.hidden = hidden_sizes(hidden, "model.hidden")
        self.classifier = build_mlp(n_beams + n_low_dim, self.hidden, n_classes)

    def sizes(self) -> dict[str, Any]:
        return {
            "n_beams": self.n_beams,
            "n_low_dim": self.n_low_dim,
            "n_classes": self.n_classes,
            "hidden": self.hidden,
        }

    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        return self.classifier(torch.cat([x_h, x_l], dim=1))
