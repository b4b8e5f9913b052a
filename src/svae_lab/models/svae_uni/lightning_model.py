"""Training the uni-modal SVAE baseline (paper appendix C) on the SVAE loss of its whole input.

python -m svae_lab.train model=svae_uni seed=0
"""

from __future__ import annotations

from typing import Any

from torch import Tensor

from svae_lab.models.base import Batch, GenerativeFailureIdentifier
from svae_lab.models.components import reparameterise
from svae_lab.models.losses import svae_terms
from svae_lab.models.svae_uni.torch_model import SVAEUniNetwork


class SVAEUni(GenerativeFailureIdentifier):
    """SVAE on the single input x_h ⊕ repeated x_l, classifier on (mu, log_var).

    As in `SVAE`, the reconstruction uses a sampled z while training and z = mu in evaluation;
    the loss reconstructs the whole input, x_l channels included.

    Args:
        task: What the data decides (sizes, class names, dataset size, x_l's standardisation).
        optimizer: Optimiser factory (Hydra `_partial_: true`).
        loss: σ² and α (`LossConfig` or the `loss` config node).
        **sizes: `latent_dim`, `encoder_hidden`, `decoder_hidden`, `classifier_hidden` of the
            `SVAEUniNetwork` (paper: 128, [2048, 1024], [1024, 2048], [64]), and
            `fold_repeated_input`, `x_l_units`: how it computes its first layer and in which
            units it repeats x_l.
    """

    network: SVAEUniNetwork
    network_class = SVAEUniNetwork

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.task.x_l_mean is not None and self.task.x_l_std is not None:
            self.network.set_x_l_statistics(self.task.x_l_mean, self.task.x_l_std)

    def loss_terms(self, batch: Batch) -> tuple[dict[str, Tensor], Tensor]:
        network = self.network
        x = network.uni_modal_input(batch["x_h"], batch["x_l"])  # (B, H·(1+L)), reconstructed
        if network.fold_repeated_input:
            mu, log_var = network.encode(batch["x_h"], batch["x_l"])  # (B, d) each
        else:
            mu, log_var = network.encoder(x)
        z = reparameterise(mu, log_var) if self.training else mu
        logits = network.classify(mu, log_var)  # (B, C)
        x_hat = network.decoder(z)  # (B, H·(1+L))
        sigma2 = self.loss_config.sigma2
        return svae_terms(x, x_hat, mu, log_var, logits, batch["y"], sigma2, self.alpha), logits
