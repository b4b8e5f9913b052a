"""The SVAE network (paper §3): encoder and decoder of x_h, classifier on [mu, log_var, x_l].

    network = SVAENetwork(n_beams=1080, n_low_dim=6, n_classes=4)
    logits = network(x_h, x_l)  # (B, H), (B, L) → (B, C)

Plain torch; `svae_lab.models.svae.lightning_model.SVAE` trains it, and the VAE+MLP baseline
trains the same network in two stages.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor

from svae_lab.models.components import (
    GaussianDecoder,
    GaussianEncoder,
    GenerativeNetwork,
    build_mlp,
    hidden_sizes,
    positive_int,
)


class SVAENetwork(GenerativeNetwork):
    """q(z | x_h), p(x_h | z) and q(y | mu, log_var, x_l).

    Args:
        n_beams: H, the size of x_h.
        n_low_dim: L, the size of x_l.
        n_classes: C, the number of classes.
        latent_dim: d, the size of z (paper: 2).
        encoder_hidden: Hidden sizes of the encoder (paper: [128]).
        decoder_hidden: Hidden sizes of the decoder (paper: [128], mirroring the encoder).
        classifier_hidden: Hidden sizes of the classifier (paper: [64]).
    """

    kind = "svae"

    def __init__(
        self,
        n_beams: int,
        n_low_dim: int,
        n_classes: int,
        latent_dim: int = 2,
        encoder_hidden: Sequence[int] = (128,),
        decoder_hidden: Sequence[int] = (128,),
        classifier_hidden: Sequence[int] = (64,),
    ) -> None:
        super().__init__()
        self.n_beams, self.n_low_dim, self.n_classes = n_beams, n_low_dim, n_classes
        self.latent_dim = positive_int(latent_dim, "model.latent_dim")
        self.encoder_hidden = hidden_sizes(encoder_hidden, "model.encoder_hidden")
        self.decoder_hidden = hidden_sizes(decoder_hidden, "model.decoder_hidden")
        self.classifier_hidden = hidden_sizes(classifier_hidden, "model.classifier_hidden")
        self.encoder = GaussianEncoder(n_beams, self.encoder_hidden, self.latent_dim)
        self.decoder = GaussianDecoder(self.latent_dim, self.decoder_hidden, n_beams)
        self.classifier = build_mlp(
            2 * self.latent_dim + n_low_dim, self.classifier_hidden, n_classes
        )

    def sizes(self) -> dict[str, Any]:
        return {
            "n_beams": self.n_beams,
            "n_low_dim": self.n_low_dim,
            "n_classes": self.n_classes,
            "latent_dim": self.latent_dim,
            "encoder_hidden": self.encoder_hidden,
            "decoder_hidden": self.decoder_hidden,
            "classifier_hidden": self.classifier_hidden,
        }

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
