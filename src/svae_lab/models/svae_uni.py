"""The uni-modal SVAE baseline (paper appendix C): x_l enters as extra scan-sized channels.

    python -m svae_lab.train model=svae_uni seed=0

The encoder sees x = [x_h, x_l[0] repeated H times, …, x_l[L-1] repeated H times], (B, H·(1+L));
the decoder reconstructs all of x and the classifier sees (mu, log_var) only. The decoder mean is
a sigmoid for the x_h part, which lies in [0, 1], and linear for the x_l part: x_l is
standardised, so a sigmoid could not reach most of its values.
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


class SVAEUni(GenerativeFailureIdentifier):
    """SVAE on the single input x_h ⊕ repeated x_l, classifier on (mu, log_var).

    As in `SVAE`, the reconstruction uses a sampled z while training and z = mu in evaluation.

    Args:
        task: What the data decides (sizes, class names, dataset size).
        optimizer: Optimiser factory (Hydra `_partial_: true`).
        loss: σ² and α (`LossConfig` or the `loss` config node).
        latent_dim: d, the size of z (paper: 128).
        encoder_hidden: Hidden sizes of the encoder (paper: [2048, 1024]).
        decoder_hidden: Hidden sizes of the decoder (paper: [1024, 2048], mirroring the encoder).
        classifier_hidden: Hidden sizes of the classifier (paper: [64]).
    """

    def __init__(
        self,
        task: TaskSpec | Mapping,
        optimizer: OptimizerFactory,
        loss: LossConfig | Mapping | None = None,
        latent_dim: int = 128,
        encoder_hidden: Sequence[int] = (2048, 1024),
        decoder_hidden: Sequence[int] = (1024, 2048),
        classifier_hidden: Sequence[int] = (64,),
    ) -> None:
        super().__init__(task, optimizer)
        self.loss_config = LossConfig.from_mapping(loss)
        self.alpha = self.loss_config.alpha(task)
        self.latent_dim = positive_int(latent_dim, "model.latent_dim")
        n_repeated = self.task.n_beams * self.task.n_low_dim
        self.encoder = GaussianEncoder(
            self.task.n_beams + n_repeated,
            hidden_sizes(encoder_hidden, "model.encoder_hidden"),
            self.latent_dim,
        )
        self.decoder = GaussianDecoder(
            self.latent_dim,
            hidden_sizes(decoder_hidden, "model.decoder_hidden"),
            n_bounded=self.task.n_beams,
            n_unbounded=n_repeated,
        )
        self.classifier = build_mlp(
            2 * self.latent_dim,
            hidden_sizes(classifier_hidden, "model.classifier_hidden"),
            self.task.n_classes,
        )

    def uni_modal_input(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        """(B, H), (B, L) → (B, H·(1+L)): x_h, then each element of x_l repeated H times."""
        return torch.cat([x_h, x_l.repeat_interleave(self.task.n_beams, dim=1)], dim=1)

    def encode(self, x_h: Tensor, x_l: Tensor) -> tuple[Tensor, Tensor]:
        return self.encoder(self.uni_modal_input(x_h, x_l))

    def decode(self, z: Tensor) -> Tensor:
        return self.decoder(z)[:, : self.task.n_beams]

    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        """(B, H), (B, L) → (B, C) logits."""
        mu, log_var = self.encode(x_h, x_l)
        return self.classifier(torch.cat([mu, log_var], dim=1))

    def loss_terms(self, batch: Batch) -> tuple[dict[str, Tensor], Tensor]:
        x = self.uni_modal_input(batch["x_h"], batch["x_l"])  # (B, H·(1+L))
        mu, log_var = self.encoder(x)  # (B, d) each
        z = reparameterise(mu, log_var) if self.training else mu
        logits = self.classifier(torch.cat([mu, log_var], dim=1))  # (B, C)
        x_hat = self.decoder(z)  # (B, H·(1+L))
        sigma2 = self.loss_config.sigma2
        return svae_terms(x, x_hat, mu, log_var, logits, batch["y"], sigma2, self.alpha), logits
