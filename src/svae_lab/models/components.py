"""Plain `nn.Module` blocks shared by every method (paper §3, appendix C), and `Network`, the base
of each method's network.

The networks (`models/<method>/torch_model.py`) only wire these blocks together; none of them
defines its own layers. Hidden layers use ReLU, as in the paper's appendix C.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar

import torch
from torch import Tensor, nn


def positive_int(value: object, key: str) -> int:
    """Return `value` if it is a positive integer, else raise a `ValueError` naming `key`."""
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise ValueError(f"{key} must be a positive integer, got {value!r}")
    return value


def hidden_sizes(value: object, key: str) -> list[int]:
    """Return `value` as a non-empty list of positive layer sizes, else raise naming `key`."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence) or len(value) == 0:
        raise ValueError(f"{key} must be a non-empty list of positive integers, got {value!r}")
    return [positive_int(size, f"{key}[{i}]") for i, size in enumerate(value)]


def dense_weights(module: nn.Module) -> int:
    """Number of weights (not biases) of the module's layers: what a step's matmuls scale with."""
    return sum(p.numel() for name, p in module.named_parameters() if name.endswith("weight"))


def build_mlp(in_features: int, hidden: Sequence[int], out_features: int) -> nn.Sequential:
    """Linear layers with ReLU between them and no activation on the output.

    Args:
        in_features: Input width.
        hidden: Widths of the hidden layers (may be empty: a single linear layer).
        out_features: Output width.
    """
    widths = [in_features, *hidden]
    layers: list[nn.Module] = []
    for width_in, width_out in zip(widths[:-1], widths[1:], strict=True):
        layers += [nn.Linear(width_in, width_out), nn.ReLU()]
    layers.append(nn.Linear(widths[-1], out_features))
    return nn.Sequential(*layers)


class GaussianEncoder(nn.Module):
    """q(z | x) = N(mu(x), diag(exp(log_var(x)))): an MLP trunk with two linear heads.

    Args:
        in_features: Input width.
        hidden: Widths of the hidden layers of the trunk.
        latent_dim: d, the size of z.
    """

    def __init__(self, in_features: int, hidden: Sequence[int], latent_dim: int) -> None:
        super().__init__()
        self.trunk = nn.Sequential(build_mlp(in_features, hidden[:-1], hidden[-1]), nn.ReLU())
        self.mu = nn.Linear(hidden[-1], latent_dim)
        self.log_var = nn.Linear(hidden[-1], latent_dim)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """(B, in_features) → (mu, log_var), each (B, d)."""
        features = self.trunk(x)  # (B, hidden[-1])
        return self.mu(features), self.log_var(features)


class GaussianDecoder(nn.Module):
    """Mean of p(x | z) = N(MLP(z), sigma² I).

    The first `n_bounded` outputs pass through a sigmoid (inputs normalised to [0, 1], such as
    x_h); the remaining `n_unbounded` outputs are left linear (standardised inputs, such as x_l).

    Args:
        latent_dim: d, the size of z.
        hidden: Widths of the hidden layers.
        n_bounded: Number of outputs in [0, 1].
        n_unbounded: Number of unbounded outputs after them.
    """

    def __init__(
        self, latent_dim: int, hidden: Sequence[int], n_bounded: int, n_unbounded: int = 0
    ) -> None:
        super().__init__()
        self.n_bounded = n_bounded
        self.net = build_mlp(latent_dim, hidden, n_bounded + n_unbounded)

    def forward(self, z: Tensor) -> Tensor:
        """(B, d) → (B, n_bounded + n_unbounded) mean of the reconstruction."""
        out = self.net(z)
        bounded, unbounded = out[:, : self.n_bounded], out[:, self.n_bounded :]
        return torch.cat([torch.sigmoid(bounded), unbounded], dim=1)


def reparameterise(mu: Tensor, log_var: Tensor) -> Tensor:
    """Sample z = mu + sigma · eps, eps ~ N(0, I), differentiably in mu and log_var; (B, d)."""
    return mu + torch.exp(0.5 * log_var) * torch.randn_like(mu)


class Network(nn.Module, ABC):
    """A method's network: plain torch, what is exported and runs on the robot.

    `sizes()` returns the constructor's arguments as JSON values, so that
    `type(network)(**network.sizes())` rebuilds it and its `state_dict` fills it
    (`svae_lab.models.networks.load_network`).

    Args:
        n_beams: H, the size of x_h.
        n_low_dim: L, the size of x_l.
        n_classes: C, the number of classes.
    """

    kind: ClassVar[str]  # its key in `svae_lab.models.networks.NETWORKS`
    is_generative: ClassVar[bool] = False
    size_keys: ClassVar[tuple[str, ...]] = ("n_beams", "n_low_dim", "n_classes")
    """The constructor's arguments, each kept as an attribute of the same name."""

    def __init__(self, n_beams: int, n_low_dim: int, n_classes: int) -> None:
        super().__init__()
        self.n_beams = positive_int(n_beams, "n_beams")
        self.n_low_dim = positive_int(n_low_dim, "n_low_dim")
        self.n_classes = positive_int(n_classes, "n_classes")

    def sizes(self) -> dict[str, Any]:
        """The constructor's arguments (ints and lists of ints)."""
        return {key: getattr(self, key) for key in self.size_keys}

    @abstractmethod
    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        """(B, H), (B, L) → (B, C) logits of q(y | x)."""


class GenerativeNetwork(Network):
    """A network with an encoder q(z | x), a decoder of x_h and a classifier on the latent
    statistics; subclasses build the three from these sizes.

    Args:
        n_beams, n_low_dim, n_classes: as for `Network`.
        **sizes: `latent_dim` (d, the size of z), `encoder_hidden`, `decoder_hidden` and
            `classifier_hidden` (hidden sizes); each one not given takes the subclass'
            `default_sizes`, the paper's.
    """

    is_generative = True
    size_keys = (*Network.size_keys, "latent_dim", "encoder_hidden", "decoder_hidden",
                 "classifier_hidden")  # fmt: skip
    default_sizes: ClassVar[dict[str, Any]]

    def __init__(self, n_beams: int, n_low_dim: int, n_classes: int, **sizes: Any) -> None:
        super().__init__(n_beams, n_low_dim, n_classes)
        unknown = sorted(set(sizes) - set(self.default_sizes))
        if unknown:
            raise TypeError(f"{type(self).__name__} has no size {unknown[0]!r}")
        sizes = {**self.default_sizes, **sizes}
        self.latent_dim = positive_int(sizes["latent_dim"], "model.latent_dim")
        self.encoder_hidden = hidden_sizes(sizes["encoder_hidden"], "model.encoder_hidden")
        self.decoder_hidden = hidden_sizes(sizes["decoder_hidden"], "model.decoder_hidden")
        self.classifier_hidden = hidden_sizes(sizes["classifier_hidden"], "model.classifier_hidden")

    @abstractmethod
    def encode(self, x_h: Tensor, x_l: Tensor) -> tuple[Tensor, Tensor]:
        """(B, H), (B, L) → (mu, log_var) of q(z | x), each (B, d)."""

    @abstractmethod
    def decode(self, z: Tensor) -> Tensor:
        """(B, d) → (B, H) mean of the reconstructed x_h."""

    @abstractmethod
    def classify(self, mu: Tensor, log_var: Tensor, x_l: Tensor) -> Tensor:
        """(B, d), (B, d), (B, L) → (B, C) logits from the latent statistics (and x_l where the
        classifier sees it), so that an exported graph returns logits and (mu, log_var) from one
        pass of the encoder."""
