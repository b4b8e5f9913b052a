"""The SVAE network (paper §3): encoder and decoder of x_h, classifier on [mu, log_var, x_l].

    network = SVAENetwork(n_beams=1080, n_low_dim=6, n_classes=4)   # the paper's sizes
    logits = network(x_h, x_l)  # (B, H), (B, L) → (B, C)

Plain torch; `svae_lab.models.svae.lightning_model.SVAE` trains it, and the VAE+MLP baseline
trains the same network in two stages.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from svae_lab.models.components import (
    GaussianDecoder,
    GaussianEncoder,
    GenerativeNetwork,
    build_mlp,
)


class SVAENetwork(GenerativeNetwork):
    """q(z | x_h), p(x_h | z) and q(y | mu, log_var, x_l).

    Args:
        n_beams, n_low_dim, n_classes, **sizes: as for `GenerativeNetwork`; the paper's sizes
            (`default_sizes`): latent 2, encoder [128], decoder [128] mirroring it, classifier [64].
    """

    kind = "svae"
    default_sizes = {
        "latent_dim": 2,
        "encoder_hidden": [128],
        "decoder_hidden": [128],
        "classifier_hidden": [64],
    }

    def __init__(self, n_beams: int, n_low_dim: int, n_classes: int, **sizes: Any) -> None:
        super().__init__(n_beams, n_low_dim, n_classes, **sizes)
        self.encoder = GaussianEncoder(n_beams, self.encoder_hidden, self.latent_dim)
        self.decoder = GaussianDecoder(self.latent_dim, self.decoder_hidden, n_beams)
        self.classifier = build_mlp(
            2 * self.latent_dim + n_low_dim, self.classifier_hidden, n_classes
        )

    def encode(self, x_h: Tensor, x_l: Tensor) -> tuple[Tensor, Tensor]:
        return self.encoder(x_h)

    def decode(self, z: Tensor) -> Tensor:
        return self.decoder(z)

    def classify(self, mu: Tensor, log_var: Tensor, x_l: Tensor) -> Tensor:
        """(B, d), (B, d), (B, L) → (B, C) logits of q(y | x)."""
        return self.classifier(torch.cat([mu, log_var, x_l], dim=1))

    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        mu, log_var = self.encode(x_h, x_l)
        return self.classify(mu, log_var, x_l)
