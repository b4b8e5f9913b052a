"""The SVAE objective of paper eq. (4), per sample and averaged over the batch (DESIGN.md §2).

    loss = ‖x − x̂‖² / (2σ²) + KL(q(z|x) ‖ N(0, I)) + α · CE(y, q(y|x))

The reconstruction term is the Gaussian negative log-likelihood without its constant
(H/2 · log 2πσ² does not depend on the weights); σ² = 0.5 makes it the plain sum of squares.
"""

from __future__ import annotations

from torch import Tensor
from torch.nn import functional as F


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
