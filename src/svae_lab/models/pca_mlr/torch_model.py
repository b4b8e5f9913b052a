"""The PCA+MLR baseline's network (paper appendix C): a linear module.

PCA of x_h, concatenated with x_l, then multinomial logistic regression: the fitted PCA mean and
components and the regression's coefficients are buffers, so inference is torch and the
`state_dict` carries the fitted model.
"""

from __future__ import annotations

import torch
from torch import Tensor

from svae_lab.models.components import Network, positive_int


class PCAMLRNetwork(Network):
    """logits = [(x_h − mean) Wᵀ, x_l] coefᵀ + intercept.

    Args:
        n_beams, n_low_dim, n_classes: as for `Network`.
        n_components: K, the number of principal components of x_h (paper: 30).
    """

    kind = "pca_mlr"
    size_keys = (*Network.size_keys, "n_components")

    def __init__(self, n_beams: int, n_low_dim: int, n_classes: int, n_components: int = 30):
        super().__init__(n_beams, n_low_dim, n_classes)
        self.n_components = positive_int(n_components, "model.n_components")
        if self.n_components > n_beams:
            raise ValueError(
                f"model.n_components must be at most n_beams = {n_beams}, got {n_components}"
            )
        n_features = self.n_components + n_low_dim
        self.register_buffer("pca_mean", torch.zeros(n_beams))  # (H,)
        self.register_buffer("pca_components", torch.zeros(self.n_components, n_beams))  # (K, H)
        self.register_buffer("coef", torch.zeros(n_classes, n_features))  # (C, K + L)
        self.register_buffer("intercept", torch.zeros(n_classes))  # (C,)

    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        z = (x_h - self.pca_mean) @ self.pca_components.T  # (B, K)
        return torch.cat([z, x_l], dim=1) @ self.coef.T + self.intercept
