"""The SVAE objective of paper eq. (4), per sample and averaged over the batch, and its settings
(`LossConfig`, the `loss:` node of the generative model configs; docs/concepts.md#the-svae-3).

    loss = ‖x − x̂‖² / (2σ²) + KL(q(z|x) ‖ N(0, I)) + α · CE(y, q(y|x))

The reconstruction term is the Gaussian negative log-likelihood without its constant
(H/2 · log 2πσ² does not depend on the weights); σ² = 0.5 makes it the plain sum of squares.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

from torch import Tensor
from torch.nn import functional as F

from svae_lab.models.task import TaskSpec

ALPHA_BASES = ("none", "n_train", "n_batches")


@dataclass
class LossConfig:
    """σ² and α of the SVAE loss (docs/concepts.md#the-svae-3); α = alpha_factor × basis.

    | source                       | alpha_factor | alpha_basis | α               |
    |------------------------------|--------------|-------------|-----------------|
    | authors' published code      | 0.01         | n_batches   | 0.01 × batches  |
    | paper §3.2                   | 0.1          | n_train     | 0.1 · N         |
    | a fixed weight               | any          | none        | alpha_factor    |

    The default is the authors' code, which produced their published weights.

    Attributes:
        sigma2: σ² of the Gaussian likelihood; 0.5 gives the plain sum of squared errors.
        alpha_factor: Multiplier of the basis.
        alpha_basis: `none` (1), `n_train` (N datapoints) or `n_batches` (training batches).
    """

    sigma2: float = 0.5
    alpha_factor: float = 0.01
    alpha_basis: str = "n_batches"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma2) and self.sigma2 > 0):
            raise ValueError(f"loss.sigma2 must be a finite number > 0, got {self.sigma2!r}")
        if not (math.isfinite(self.alpha_factor) and self.alpha_factor >= 0):
            raise ValueError(
                f"loss.alpha_factor must be a finite number >= 0, got {self.alpha_factor!r}"
            )
        if self.alpha_basis not in ALPHA_BASES:
            raise ValueError(
                f"loss.alpha_basis must be one of {', '.join(ALPHA_BASES)}, "
                f"got {self.alpha_basis!r}"
            )

    @classmethod
    def from_mapping(cls, loss: LossConfig | Mapping | None) -> LossConfig:
        """Accept a `LossConfig`, a mapping such as Hydra's `loss` node, or None (defaults)."""
        if loss is None:
            return cls()
        if isinstance(loss, LossConfig):
            return loss
        known = {field.name for field in fields(cls)}
        unknown = sorted(set(loss) - known)
        if unknown:
            raise ValueError(f"loss.{unknown[0]} is not a loss setting; known: {sorted(known)}")
        return cls(**dict(loss))

    def alpha(self, task: TaskSpec) -> float:
        """α for this task."""
        basis = {"none": 1, "n_train": task.n_train, "n_batches": task.n_train_batches}
        return self.alpha_factor * basis[self.alpha_basis]


def gaussian_reconstruction(x: Tensor, x_hat: Tensor, sigma2: float) -> Tensor:
    """(B, D) input and mean of p(x|z) → (B,) ‖x − x̂‖² / (2σ²)."""
    return (x - x_hat).pow(2).sum(dim=1) / (2.0 * sigma2)


def kl_to_standard_normal(mu: Tensor, log_var: Tensor) -> Tensor:
    """(B, d) parameters of q(z|x) → (B,) KL(N(mu, diag(exp(log_var))) ‖ N(0, I))."""
    return 0.5 * (mu.pow(2) + log_var.exp() - 1.0 - log_var).sum(dim=1)


def elbo_terms(
    x: Tensor, x_hat: Tensor, mu: Tensor, log_var: Tensor, sigma2: float
) -> dict[str, Tensor]:
    """Batch means of the negative ELBO: `recon`, `kl` and `loss` = recon + kl (scalars)."""
    recon = gaussian_reconstruction(x, x_hat, sigma2).mean()
    kl = kl_to_standard_normal(mu, log_var).mean()
    return {"loss": recon + kl, "recon": recon, "kl": kl}


def svae_terms(
    x: Tensor,
    x_hat: Tensor,
    mu: Tensor,
    log_var: Tensor,
    logits: Tensor,
    y: Tensor,
    sigma2: float,
    alpha: float,
) -> dict[str, Tensor]:
    """Batch means of the SVAE loss and of its terms (scalars).

    Args:
        x: (B, D) what the decoder reconstructs.
        x_hat: (B, D) mean of p(x|z).
        mu: (B, d) mean of q(z|x).
        log_var: (B, d) log-variance of q(z|x).
        logits: (B, C) unnormalised log q(y|x).
        y: (B,) class indices.
        sigma2: σ² of the Gaussian likelihood.
        alpha: α, the weight of the classification term.

    Returns:
        `loss` (what is minimised), `recon`, `kl` and the unweighted `ce`.
    """
    terms = elbo_terms(x, x_hat, mu, log_var, sigma2)
    ce = F.cross_entropy(logits, y)
    return {**terms, "loss": terms["loss"] + alpha * ce, "ce": ce}
