"""The exported computation: raw ranges and wheel speeds → class probabilities (and mu, log σ²).

    graph = DetectorGraph(Preprocessing.for_robot(robot, stats), network)
    probs, mu, log_var = graph(ranges, wheel_speeds)       # generative networks
    (probs,) = graph(ranges, wheel_speeds)                  # mlp, pca_mlr
    probs, mu, log_var = graph(ranges)                      # a LiDAR-only robot's: no speeds
    graph = DetectorGraph(preprocessing, network, temperature=1.7)   # softmax(logits / 1.7)

The network is a method's plain `svae_lab.models.components.Network`; the probabilities are the
softmax of its logits, as the platform's own `predict_proba`, or with a temperature T (fitted by
`model.calibrate=temperature`) the softmax of logits / T, as the platform's calibrated scores
(`evaluation.scoring.probabilities`). T keeps every argmax; T = 1 adds no operator.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from svae_lab.export.preprocessing import Preprocessing
from svae_lab.models.components import Network


class DetectorGraph(nn.Module):
    """Preprocessing then the network; what `model.onnx` computes."""

    def __init__(
        self, preprocessing: Preprocessing, network: Network, temperature: float = 1.0
    ) -> None:
        super().__init__()
        if not (math.isfinite(temperature) and temperature > 0):
            raise ValueError(f"temperature: must be a finite number > 0, got {temperature}")
        self.preprocessing = preprocessing
        self.network = network
        self.temperature = float(temperature)
        self.wheel_speeds = preprocessing.wheel_speeds  # False: the graph takes the ranges alone
        self.generative = network.is_generative
        self.latent_dim = getattr(network, "latent_dim", None) if self.generative else None

    @property
    def output_names(self) -> list[str]:
        return ["probs", "mu", "log_var"] if self.generative else ["probs"]

    @property
    def input_names(self) -> list[str]:
        return ["ranges", "wheel_speeds"] if self.wheel_speeds else ["ranges"]

    def forward(self, ranges: Tensor, wheel_speeds: Tensor | None = None) -> tuple[Tensor, ...]:
        """(B, H) metres[, (B, 2) m/s] → probs (B, C)[, mu (B, d), log_var (B, d)]."""
        x_h, x_l = self.preprocessing(ranges, wheel_speeds)  # (B, H), (B, L)
        if self.generative:
            mu, log_var = self.network.encode(x_h, x_l)  # (B, d) each
            logits = self.network.classify(mu, log_var, x_l)  # (B, C)
            return self.softmax(logits), mu, log_var
        return (self.softmax(self.network(x_h, x_l)),)

    def softmax(self, logits: Tensor) -> Tensor:
        """(B, C) logits → probabilities, with the temperature where there is one."""
        if self.temperature != 1.0:
            logits = logits / self.temperature
        return torch.softmax(logits, dim=1)
