"""The two-stage VAE+MLP baseline (paper appendix C), both stages inside one `Trainer.fit`.

    python -m svae_lab.train model=vae_mlp seed=0

Epochs [0, vae_epochs) train the VAE on the negative ELBO; epochs
[vae_epochs, vae_epochs + classifier_epochs) freeze it and train the classifier on the encoder's
(mu, log_var) and x_l with the cross-entropy. `train/loss` is the objective of the current stage;
`train/recon`, `train/kl`, `train/ce` and `train/stage` (1 or 2) are logged in every epoch, so
both stages show in the curves.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from lightning.pytorch.utilities import rank_zero_warn
from torch import Tensor
from torch.nn import functional as F

from svae_lab.models.base import Batch, GenerativeFailureIdentifier, OptimizerFactory
from svae_lab.models.components import positive_int, reparameterise
from svae_lab.models.losses import LossConfig, elbo_terms
from svae_lab.models.svae.torch_model import SVAENetwork
from svae_lab.models.task import TaskSpec


class VAEMLP(GenerativeFailureIdentifier):
    """A VAE of x_h, then a classifier on its frozen encoder: the SVAE's network (encoder,
    decoder, classifier on [mu, log_var, x_l]) trained in two stages instead of one.

    Args:
        task: What the data decides (sizes, class names, dataset size).
        optimizer: Optimiser factory (Hydra `_partial_: true`); one optimiser over all weights,
            of which each stage leaves the other stage's weights without gradients.
        loss: The loss node; only σ² is used (there is no α in the two-stage method).
        vae_epochs: Length of stage 1; None takes the Trainer budget `max_epochs`.
        classifier_epochs: Length of stage 2; None takes the Trainer budget `max_epochs`.
        **sizes: `latent_dim`, `encoder_hidden`, `decoder_hidden`, `classifier_hidden` of the
            `SVAENetwork` (paper: 2, [128], [128], [64]).
    """

    network: SVAENetwork
    network_class = SVAENetwork

    def __init__(
        self,
        task: TaskSpec | Mapping,
        optimizer: OptimizerFactory,
        loss: LossConfig | Mapping | None = None,
        vae_epochs: int | None = None,
        classifier_epochs: int | None = None,
        **sizes: Any,
    ) -> None:
        super().__init__(task, optimizer, loss, **sizes)
        self.configured_stage_epochs = (
            None if vae_epochs is None else positive_int(vae_epochs, "model.vae_epochs"),
            None
            if classifier_epochs is None
            else positive_int(classifier_epochs, "model.classifier_epochs"),
        )
        self.vae_epochs: int | None = None
        self.classifier_epochs: int | None = None

    def planned_epochs(self, max_epochs: int) -> int:
        """Fix the stage lengths (None → `max_epochs`) and return their sum."""
        vae_epochs, classifier_epochs = self.configured_stage_epochs
        self.vae_epochs = max_epochs if vae_epochs is None else vae_epochs
        self.classifier_epochs = max_epochs if classifier_epochs is None else classifier_epochs
        return self.vae_epochs + self.classifier_epochs

    @property
    def in_classifier_stage(self) -> bool:
        return self.vae_epochs is not None and self.current_epoch >= self.vae_epochs

    def on_fit_start(self) -> None:
        if self.vae_epochs is None:
            self.planned_epochs(self.trainer.max_epochs)
        planned = self.vae_epochs + self.classifier_epochs
        if self.trainer.max_epochs < planned and not self.trainer.fast_dev_run:
            rank_zero_warn(
                f"vae_mlp plans {planned} epochs but the Trainer stops after "
                f"{self.trainer.max_epochs}; set its max_epochs from model.planned_epochs()"
            )

    def on_train_epoch_start(self) -> None:
        stage_2 = self.in_classifier_stage
        self.network.encoder.requires_grad_(not stage_2)
        self.network.decoder.requires_grad_(not stage_2)
        self.network.classifier.requires_grad_(stage_2)
        self.log("train/stage", 2.0 if stage_2 else 1.0, on_step=False, on_epoch=True)

    def loss_terms(self, batch: Batch) -> tuple[dict[str, Tensor], Tensor]:
        x_h, x_l = batch["x_h"], batch["x_l"]  # (B, H), (B, L)
        stage_2 = self.in_classifier_stage
        with torch.set_grad_enabled(torch.is_grad_enabled() and not stage_2):
            mu, log_var = self.network.encode(x_h, x_l)  # (B, d) each
            z = reparameterise(mu, log_var) if self.training and not stage_2 else mu
            terms = elbo_terms(x_h, self.network.decode(z), mu, log_var, self.loss_config.sigma2)
        # The classifier never sends gradients into the encoder: its features are fixed inputs.
        logits = self.network.classify(mu.detach(), log_var.detach(), x_l)  # (B, C)
        ce = F.cross_entropy(logits, batch["y"])
        return {**terms, "loss": ce if stage_2 else terms["loss"], "ce": ce}, logits
