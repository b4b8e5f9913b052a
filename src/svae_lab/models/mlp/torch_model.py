"""The MLP baseline's network (paper appendix C): a feed-forward classifier on [x_h, x_l]."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from svae_lab.models.components import Network, build_mlp, hidden_sizes


class MLPNetwork(Network):
    """q(y | x_h, x_l) as one MLP.

    Args:
        n_beams, n_low_dim, n_classes: as for `Network`.
        hidden: Hidden sizes (paper: [1024, 512, 512]).
    """

    kind = "mlp"
    size_keys = (*Network.size_keys, "hidden")

    def __init__(
        self, n_beams: int, n_low_dim: int, n_classes: int, hidden: Sequence[int] = (1024, 512, 512)
    ) -> None:
        super().__init__(n_beams, n_low_dim, n_classes)
        self.hidden = hidden_sizes(hidden, "model.hidden")
        self.classifier = build_mlp(n_beams + n_low_dim, self.hidden, n_classes)

    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        return self.classifier(torch.cat([x_h, x_l], dim=1))
