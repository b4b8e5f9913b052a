"""Training the supervised VAE (paper §3) on the SVAE loss of paper eq. (4).

python -m svae_lab.train model=svae seed=0
"""

from __future__ import annotations

from torch import Tensor

from svae_lab.models.base import Batch, GenerativeFailureIdentifier
from svae_lab.models.components import reparameterise
from svae_lab.models.losses import svae_terms
from svae_lab.models.svae.torch_model import SVAENetwork


class SVAE(GenerativeFailureIdentifier):
    """Encoder and classifier trained jointly with the decoder on the SVAE loss (paper eq. 4).

    The reconstruction uses a reparameterised sample of z while training and z = mu in evaluation,
    so validation and test losses are deterministic; the classifier always sees (mu, log_var).

    Args:
        task: What the data decides (sizes, class names, dataset size).
        optimizer: Optimiser factory (Hydra `_partial_: true`).
        loss: σ² and α (`LossConfig` or the `loss` config node).
        **sizes: `latent_dim`, `encoder_hidden`, `decoder_hidden`, `classifier_hidden` of the
            `SVAENetwork` (paper: 2, [128], [128], [64]).
    """

    network: SVAENetwork
    network_class = SVAENetwork

    def loss_terms(self, batch: Batch) -> tuple[dict[str, Tensor], Tensor]:
        x_h, x_l = batch["x_h"], batch["x_l"]  # (B, H), (B, L)
        mu, log_var = self.network.encode(x_h, x_l)  # (B, d) each
        z = reparameterise(mu, log_var) if self.training else mu
        logits = self.network.classify(mu, log_var, x_l)  # (B, C)
        x_h_hat = self.network.decode(z)  # (B, H)
        sigma2 = self.loss_config.sigma2
        terms = svae_terms(x_h, x_h_hat, mu, log_var, logits, batch["y"], sigma2, self.alpha)
        return terms, logits
