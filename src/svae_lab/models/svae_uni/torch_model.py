"""The uni-modal SVAE network (paper §4.3, appendix C): x_l enters as extra scan-sized channels.

The encoder sees x = [x_h, x_l[0] repeated H times, …, x_l[L-1] repeated H times], (B, H·(1+L));
the decoder reconstructs all of x and the classifier sees (mu, log_var) only. The decoder mean is
a sigmoid for the x_h part, which lies in [0, 1], and linear for the x_l part (wheel speeds in
m/s are not bounded to [0, 1]).

x_l in the paper's units. The paper treats x_h and x_l "identically" in this baseline: its x_l
are the wheel speeds in m/s and the sector means of the normalised scan (§4.1), values of the
same size as x_h's. The platform hands every method x_l standardised with training statistics;
repeated H times, standardised values would make the x_l blocks 6 480 of the 7 560 inputs and
outputs with a variance per value about 40 times x_h's (default benchmark: 1 against 0.024),
so they would own 99.6 % of the variance the decoder is asked to reconstruct. With
`x_l_units="paper"` (the default) the network undoes the standardisation with the statistics it
holds (`x_l_mean`, `x_l_std`, buffers saved in its `state_dict`) before it builds its input;
`"standardised"` keeps the platform's x_l, as svae_lab did before.

With `fold_repeated_input=True` the first encoder layer is computed without the repeated blocks
(`RepeatedInputLinear`): the same layer in real arithmetic, faster, rounded differently; the
default builds the literal `nn.Linear` on the repeated input.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from svae_lab.models.components import (
    GaussianDecoder,
    GaussianEncoder,
    GenerativeNetwork,
    build_mlp,
)

X_L_UNITS = ("paper", "standardised")


class RepeatedInputLinear(nn.Module):
    """`nn.Linear` on the uni-modal input [x_h, x_l[0] × H, …, x_l[L-1] × H], computed from
    (x_h, x_l) without building the repeats.

    The H columns of the weight that meet one repeated element x_l[j] always multiply the same
    value, so the layer needs only their sum: out = x_h W_hᵀ + x_l (Σ_k W_j,k)ᵀ + b, a product
    with H + L inputs instead of H·(1 + L) (TerraSentia: 1 086 instead of 7 560). Training is the
    same too, in real arithmetic: every column of block j receives the same gradient
    (∂loss/∂out · x_l[j]), so Adam without weight decay (the paper's optimiser) gives them the
    same step; a block's columns move as one, and their sum is H times their mean P_j. The layer
    keeps P_j (`low_dim_weight`, (out, L)) and computes with H · P_j while handing P_j the
    gradient of one column, so the optimiser takes on P_j the very step it took on each column.
    An L2 weight decay would give the columns different steps and break the equivalence (SGD and
    decoupled decay, AdamW, keep it).

    The weight is drawn as `nn.Linear(H·(1 + L), out)` draws it, from the same random stream, then
    folded: a seeded network starts from the same function either way, and its later layers get
    the same initial weights. What differs is rounding (float32 sums in another order), of the
    size that a change of thread count also makes.

    Args:
        n_beams: H, the size of x_h and the repeat count.
        n_low_dim: L, the size of x_l.
        out_features: Output width.
    """

    def __init__(self, n_beams: int, n_low_dim: int, out_features: int) -> None:
        super().__init__()
        self.n_beams = n_beams
        unfolded = nn.Linear(n_beams * (1 + n_low_dim), out_features)
        weight = unfolded.weight.detach()
        blocks = weight[:, n_beams:].reshape(out_features, n_low_dim, n_beams)
        # Taken from the unfolded layer, not drawn again, so the random stream reaches the next
        # layers where it reaches them in the unfolded network.
        self.scan_weight = nn.Parameter(weight[:, :n_beams].clone())  # (out, H)
        self.low_dim_weight = nn.Parameter(blocks.mean(dim=2))  # (out, L): the block means P_j
        self.bias = nn.Parameter(unfolded.bias.detach().clone())  # (out,)

    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        """(B, H), (B, L) → (B, out): the unfolded layer's output on the repeated input."""
        mean = self.low_dim_weight
        block_sums = self.n_beams * mean.detach() + (mean - mean.detach())  # value H·P, ∂/∂P = 1
        return F.linear(x_h, self.scan_weight, self.bias) + x_l @ block_sums.T  # (B, out)

    def unfolded_weight(self) -> Tensor:
        """(out, H·(1 + L)): a weight of the unfolded layer with the same output (each column of
        a block equal to the block's mean)."""
        blocks = self.low_dim_weight.detach().repeat_interleave(self.n_beams, dim=1)
        return torch.cat([self.scan_weight.detach(), blocks], dim=1)


class FoldedGaussianEncoder(nn.Module):
    """`GaussianEncoder` on the uni-modal input whose first layer is a `RepeatedInputLinear`.

    Args:
        n_beams: H.
        n_low_dim: L.
        hidden: Widths of the hidden layers of the trunk (the first one is the folded layer's).
        latent_dim: d, the size of z.
    """

    def __init__(self, n_beams: int, n_low_dim: int, hidden: Sequence[int], latent_dim: int):
        super().__init__()
        self.input_layer = RepeatedInputLinear(n_beams, n_low_dim, hidden[0])
        rest: list[nn.Module] = [nn.ReLU()]
        if len(hidden) > 1:
            rest += [build_mlp(hidden[0], hidden[1:-1], hidden[-1]), nn.ReLU()]
        self.trunk = nn.Sequential(*rest)
        self.mu = nn.Linear(hidden[-1], latent_dim)
        self.log_var = nn.Linear(hidden[-1], latent_dim)

    def forward(self, x_h: Tensor, x_l: Tensor) -> tuple[Tensor, Tensor]:
        """(B, H), (B, L) → (mu, log_var), each (B, d)."""
        features = self.trunk(self.input_layer(x_h, x_l))  # (B, hidden[-1])
        return self.mu(features), self.log_var(features)


class SVAEUniNetwork(GenerativeNetwork):
    """q(z | x_h ⊕ repeated x_l), p(x_h ⊕ repeated x_l | z) and q(y | mu, log_var).

    Args:
        fold_repeated_input: Compute the first encoder layer without the repeated blocks (the same
            layer in real arithmetic, rounded differently; False: the literal `nn.Linear` on the
            repeated input).
        x_l_units: `paper` (x_l un-standardised with `x_l_mean`, `x_l_std` before it is
            repeated) or `standardised` (x_l as the platform gives it).
        n_beams, n_low_dim, n_classes, **sizes: as for `GenerativeNetwork`; the paper's sizes
            (`default_sizes`): latent 128, encoder [2048, 1024], decoder [1024, 2048] mirroring
            it, classifier [64].
    """

    kind = "svae_uni"
    size_keys = (*GenerativeNetwork.size_keys, "fold_repeated_input", "x_l_units")
    default_sizes = {
        "latent_dim": 128,
        "encoder_hidden": [2048, 1024],
        "decoder_hidden": [1024, 2048],
        "classifier_hidden": [64],
    }

    def __init__(
        self,
        n_beams: int,
        n_low_dim: int,
        n_classes: int,
        fold_repeated_input: bool = False,
        x_l_units: str = "paper",
        **sizes: Any,
    ) -> None:
        super().__init__(n_beams, n_low_dim, n_classes, **sizes)
        if not isinstance(fold_repeated_input, bool):
            raise ValueError(
                f"model.fold_repeated_input must be true or false, got {fold_repeated_input!r}"
            )
        if x_l_units not in X_L_UNITS:
            raise ValueError(f"model.x_l_units must be one of {X_L_UNITS}, got {x_l_units!r}")
        self.fold_repeated_input, self.x_l_units = fold_repeated_input, x_l_units
        # The training statistics of x_l (set by the training code; identity until then).
        self.register_buffer("x_l_mean", torch.zeros(n_low_dim))
        self.register_buffer("x_l_std", torch.ones(n_low_dim))
        n_repeated = n_beams * n_low_dim
        if fold_repeated_input:
            self.encoder = FoldedGaussianEncoder(
                n_beams, n_low_dim, self.encoder_hidden, self.latent_dim
            )
        else:
            self.encoder = GaussianEncoder(
                n_beams + n_repeated, self.encoder_hidden, self.latent_dim
            )
        self.decoder = GaussianDecoder(
            self.latent_dim, self.decoder_hidden, n_bounded=n_beams, n_unbounded=n_repeated
        )
        self.classifier = build_mlp(2 * self.latent_dim, self.classifier_hidden, self.n_classes)

    def set_x_l_statistics(self, mean: Sequence[float], std: Sequence[float]) -> None:
        """The standardisation of the x_l this network is given (training-set mean and std)."""
        if len(mean) != self.n_low_dim or len(std) != self.n_low_dim:
            raise ValueError(
                f"x_l statistics: expected {self.n_low_dim} means and stds, "
                f"got {len(mean)} and {len(std)}"
            )
        self.x_l_mean.copy_(torch.as_tensor(mean, dtype=self.x_l_mean.dtype))
        self.x_l_std.copy_(torch.as_tensor(std, dtype=self.x_l_std.dtype))

    def input_x_l(self, x_l: Tensor) -> Tensor:
        """(B, L) standardised x_l → (B, L) the x_l the uni-modal input repeats."""
        if self.x_l_units == "paper":
            return x_l * self.x_l_std + self.x_l_mean
        return x_l

    def uni_modal_input(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        """(B, H), (B, L) → (B, H·(1+L)): x_h, then each element of x_l repeated H times (what
        the decoder reconstructs)."""
        return torch.cat([x_h, self.input_x_l(x_l).repeat_interleave(self.n_beams, dim=1)], dim=1)

    def encode(self, x_h: Tensor, x_l: Tensor) -> tuple[Tensor, Tensor]:
        if self.fold_repeated_input:
            return self.encoder(x_h, self.input_x_l(x_l))
        return self.encoder(self.uni_modal_input(x_h, x_l))

    def decode(self, z: Tensor) -> Tensor:
        return self.decoder(z)[:, : self.n_beams]

    def classify(self, mu: Tensor, log_var: Tensor, x_l: Tensor | None = None) -> Tensor:
        """(B, d), (B, d) → (B, C) logits of q(y | x); x_l is not used (the encoder saw it)."""
        return self.classifier(torch.cat([mu, log_var], dim=1))

    def forward(self, x_h: Tensor, x_l: Tensor) -> Tensor:
        mu, log_var = self.encode(x_h, x_l)
        return self.classify(mu, log_var)
