"""The supervised VAE (paper §3): encoder and decoder of x_h, classifier on [mu, log_var, x_l].

python -m svae_lab.train model=svae seed=0
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import Tensor

from svae_lab.models.base import (
    Batch,
    GenerativeFailureIdentifier,
    LossConfig,
    OptimizerFactory,
    TaskSpec,
)
from svae_lab.models.components import (
    GaussianDecoder,
    GaussianEncoder,
    build_mlp,
    hidden_sizes,
    positive_int,
    reparameterise,
)
from svae_lab.models.losses import svae_terms


class SVAE(GenerativeFailureIdentifier):
    """Encoder and classifier trained jointly with the decoder on the SVAE loss (paper eq. 4).

    The reconstruction uses a reparameterised sample of z while training and z = mu in evaluation,
    so validation and test losses are deterministic; the classifier always sees (mu, log_var).

    Args:
        task: What the data decides (sizes, class names, dataset size).
        optimizer: Optimiser factory (Hydra `_partial_: true`).
        loss: σ² and α (`LossConfig` or the `loss` config node).
        latent_dim: d, the size of z (paper: 2).
        encoder_hidden: Hidden sizes of the encoder (paper: [128]).
        decoder_hidden: Hidden sizes of the decoder (paper: [128], mirroring the encoder).
        classifier_hidden: Hidden sizes of the classifier (paper: [64]).
    """

    def __init__(
        self,
        task: TaskSpec | Mapping,
        optimizer: OptimizerFactory,
        loss: LossConfig | Mapping | None = None,
        latent_dim: int = 2,
        encoder_hidden: Sequence[int] = (128,),
        decoder_hidden: Sequence[int] = (128,),
        classifier_hidden: Sequence[int] = (64,),
    ) -> None:
        super().__init__(task, optimizer)
        self.loss_config = LossConfig.from_mapping(loss)
        self.alpha = self.loss_config.alpha(task)
        self.latent_dim = positive_int(latent_dim, "model.latent_dim")
        self.encoder = GaussianEncoder(
            self.task.n_beams, hidden_sizes(encoder_hidden, "model.encoder_hidden"), self.latent_dim
        )
        self.decoder = GaussianDecoder(
            self.latent_dim, hidden_sizes(decoder_hidden, "model.decoder_hidden"), self.task.n_beams
        )
        self.classifier = build_mlp(
            2 * self.latent_dim + self.task.n_low_dim,
            hidden_sizes(classifier_hidden, "model.classifier_hidden"),
            self.task.n_classes,
        )

    def encode(self, x_h: Tensor, x_l: Tensor) -> tuple[Tensor, Tensor]:
        return self.encoder(x_h)

    def decode(self, z: Tensor) -> Tensor:
        return self.decoder(z)

    def classify(self, mu: Tensor, log_var: Tensor, x_l: Tensor) -> Tensor:
        """(B, d), (B, d), (B, L) → (B, C) logits of q(y | x)."""
        return self.classifier(torch.cat([mu, log_var, x_l], dim=1))

    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        """(B, H), (B, L) → (B, C) logits."""
        mu, log_var = self.encode(x_h, x_l)
        return self.classify(mu, log_var, x_l)

    def loss_terms(self, batch: Batch) -> tuple[dict[str, Tensor], Tensor]:
        x_h, x_l = batch["x_h"], batch["x_l"]  # (B, H), (B, L)
        mu, log_var = self.encode(x_h, x_l)  # (B, d) each
        z = reparameterise(mu, log_var) if self.training else mu
        logits = self.classify(mu, log_var, x_l)  # (B, C)
        x_h_hat = self.decode(z)  # (B, H)
        sigma2 = self.loss_config.sigma2
        terms = svae_terms(x_h, x_h_hat, mu, log_var, logits, batch["y"], sigma2, self.alpha)
        return terms, logits
