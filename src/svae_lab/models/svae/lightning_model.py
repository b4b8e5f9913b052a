"""Training the supervised VAE (paper §3) on the SVAE loss of paper eq. (4).

python -m svae_lab.train model=svae seed=0
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from torch import Tensor

from svae_lab.models.base import Batch, GenerativeFailureIdentifier, OptimizerFactory, TaskSpec
from svae_lab.models.components import reparameterise
from svae_lab.models.losses import LossConfig, svae_terms
from svae_lab.models.svae.torch_model import SVAENetwork


class SVAE(GenerativeFailureIdentifier):
    """Encoder and classifier trained jointly with the decoder on the SVAE loss (paper eq. 4).

    The reconstruction uses a reparameterised sample of z while training and z = mu in evaluation,
    so validation and test losses are deterministic; the classifier always sees (mu, log_var).

    Args:
        task: What the data decides (sizes, class names, dataset size).
        optimizer: Optimiser factory (Hydra `_partial_: true`).
        loss: σ² and α (`LossConfig` or the `loss` config node).
        latent_dim, encoder_hidden, decoder_hidden, classifier_hidden: the sizes of the
            `SVAENetwork` (paper: 2, [128], [128], [64]).
    """

    network: SVAENetwork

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
        self.alpha = self.loss_config.alpha(self.task)
        self.network = SVAENetwork(
            self.task.n_beams,
            self.task.n_low_dim,
            self.task.n_classes,
            latent_dim,
            encoder_hidden,
            decoder_hidden,
            classifier_hidden,
        )

    def loss_terms(self, batch: Batch) -> tuple[dict[str, Tensor], Tensor]:
        x_h, x_l = batch["x_h"], batch["x_l"]  # (B, H), (B, L)
        mu, log_var = self.network.encode(x_h, x_l)  # (B, d) each
        z = reparameterise(mu, log_var) if self.training else mu
        logits = self.network.classify(mu, log_var, x_l)  # (B, C)
        x_h_hat = self.network.decode(z)  # (B, H)
        sigma2 = self.loss_config.sigma2
        terms = svae_terms(x_h, x_h_hat, mu, log_var, logits, batch["y"], sigma2, self.alpha)
        return terms, logits
