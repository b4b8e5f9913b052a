"""The uni-modal SVAE network (paper appendix C): x_l enters as extra scan-sized channels.

The encoder sees x = [x_h, x_l[0] repeated H times, …, x_l[L-1] repeated H times], (B, H·(1+L));
the decoder reconstructs all of x and the classifier sees (mu, log_var) only. The decoder mean is
a sigmoid for the x_h part, which lies in [0, 1], and linear for the x_l part: x_l is
standardised, so a sigmoid could not reach most of its values.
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


class SVAEUniNetwork(GenerativeNetwork):
    """q(z | x_h ⊕ repeated x_l), p(x_h ⊕ repeated x_l | z) and q(y | mu, log_var).

    Args:
        n_beams: H, the size of x_h.
        n_low_dim: L, the size of x_l.
        n_classes: C, the number of classes.
        latent_dim: d, the size of z (paper: 128).
        encoder_hidden: Hidden sizes of the encoder (paper: [2048, 1024]).
        decoder_hidden: Hidden sizes of the decoder (paper: [1024, 2048], mirroring the encoder).
        classifier_hidden: Hidden sizes of the classifier (paper: [64]).
    """

    kind = "svae_uni"

    def __init__(
        self,
        n_beams: int,
        n_low_dim: int,
        n_classes: int,
        latent_dim: int = 128,
        encoder_hidden: Sequence[int] = (2048, 1024),
        decoder_hidden: Sequence[int] = (1024, 2048),
        classifier_hidden: Sequence[int] = (64,),
    ) -> None:
        super().__init__()
        self.n_beams, self.n_low_dim, self.n_classes = n_beams, n_low_dim, n_classes
        self.latent_dim = positive_int(latent_dim, "model.latent_dim")
        self.encoder_hidden = hidden_sizes(encoder_hidden, "model.encoder_hidden")
        self.decoder_hidden = hidden_sizes(decoder_hidden, "model.decoder_hidden")
        self.classifier_hidden = hidden_sizes(classifier_hidden, "model.classifier_hidden")
        n_repeated = n_beams * n_low_dim
        self.encoder = GaussianEncoder(n_beams + n_repeated, self.encoder_hidden, self.latent_dim)
        self.decoder = GaussianDecoder(
            self.latent_dim, self.decoder_hidden, n_bounded=n_beams, n_unbounded=n_repeated
        )
        self.classifier = build_mlp(2 * self.latent_dim, self.classifier_hidden, n_classes)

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

    def uni_modal_input(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        """(B, H), (B, L) → (B, H·(1+L)): x_h, then each element of x_l repeated H times."""
        return torch.cat([x_h, x_l.repeat_interleave(self.n_beams, dim=1)], dim=1)

    def encode(self, x_h: Tensor, x_l: Tensor) -> tuple[Tensor, Tensor]:
        return self.encoder(self.uni_modal_input(x_h, x_l))

    def decode(self, z: Tensor) -> Tensor:
        return self.decoder(z)[:, : self.n_beams]

    def classify(self, mu: Tensor, log_var: Tensor, x_l: Tensor | None = None) -> Tensor:
        """(B, d), (B, d) → (B, C) logits of q(y | x); x_l is not used (the encoder saw it)."""
        return self.classifier(torch.cat([mu, log_var], dim=1))

    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        mu, log_var = self.encode(x_h, x_l)
        return self.classify(mu, log_var)
