"""The SVAE loss terms against hand-computed values, α for each basis, and LossConfig checks."""

import math

import pytest
import torch

from svae_lab.models.components import reparameterise
from svae_lab.models.losses import (
    LossConfig,
    gaussian_reconstruction,
    kl_to_standard_normal,
    svae_terms,
)
from svae_lab.models.task import TaskSpec

TASK = TaskSpec(
    n_beams=2,
    n_low_dim=1,
    class_names=["a", "b", "c"],
    clip_m=1.8,
    n_train=1000,
    n_train_batches=16,
)


def fixed_input() -> dict[str, torch.Tensor]:
    """Two samples whose terms are easy to work out by hand."""
    return {
        "x": torch.tensor([[0.0, 1.0], [1.0, 1.0]]),
        "x_hat": torch.tensor([[0.5, 0.5], [1.0, 0.0]]),
        "mu": torch.tensor([[1.0, 0.0], [0.0, 0.0]]),
        "log_var": torch.tensor([[0.0, math.log(2.0)], [0.0, 0.0]]),
        "logits": torch.tensor([[0.0, 0.0, 0.0], [math.log(2.0), 0.0, 0.0]]),
        "y": torch.tensor([0, 0]),
    }


def test_reconstruction_is_sum_of_squares_over_two_sigma2() -> None:
    t = fixed_input()
    # Sample 1: 0.25 + 0.25; sample 2: 0 + 1.
    recon = gaussian_reconstruction(t["x"], t["x_hat"], 0.5)
    assert torch.allclose(recon, torch.tensor([0.5, 1.0]))
    recon = gaussian_reconstruction(t["x"], t["x_hat"], 0.25)
    assert torch.allclose(recon, torch.tensor([1.0, 2.0]))


def test_kl_to_standard_normal() -> None:
    t = fixed_input()
    # Per dimension 0.5 (mu² + σ² − 1 − log σ²): sample 1 → 0.5 + 0.5 (1 − log 2); sample 2 → 0.
    expected = torch.tensor([0.5 + 0.5 * (1.0 - math.log(2.0)), 0.0])
    assert torch.allclose(kl_to_standard_normal(t["mu"], t["log_var"]), expected)


def test_svae_terms_are_batch_means_and_ce_is_unweighted() -> None:
    t = fixed_input()
    terms = svae_terms(**t, sigma2=0.5, alpha=10.0)
    recon = (0.5 + 1.0) / 2
    kl = (0.5 + 0.5 * (1.0 - math.log(2.0))) / 2
    ce = (math.log(3.0) + math.log(4.0 / 2.0)) / 2  # −log(1/3), −log(2/4)
    assert terms["recon"].item() == pytest.approx(recon)
    assert terms["kl"].item() == pytest.approx(kl)
    assert terms["ce"].item() == pytest.approx(ce)
    assert terms["loss"].item() == pytest.approx(recon + kl + 10.0 * ce)


@pytest.mark.parametrize(
    ("factor", "basis", "alpha"),
    [(0.5, "none", 0.5), (0.1, "n_train", 100.0), (0.01, "n_batches", 0.16)],
)
def test_alpha_for_each_basis(factor: float, basis: str, alpha: float) -> None:
    config = LossConfig(alpha_factor=factor, alpha_basis=basis)
    assert config.alpha(TASK) == pytest.approx(alpha)


def test_default_alpha_is_the_authors_code() -> None:
    assert LossConfig().alpha(TASK) == pytest.approx(0.01 * TASK.n_train_batches)


@pytest.mark.parametrize(
    ("settings", "key"),
    [
        ({"sigma2": 0.0}, "loss.sigma2"),
        ({"alpha_factor": -1.0}, "loss.alpha_factor"),
        ({"alpha_basis": "n_epochs"}, "loss.alpha_basis"),
        ({"alpha": 1.0}, "loss.alpha"),
    ],
)
def test_bad_loss_settings_name_the_key(settings: dict, key: str) -> None:
    with pytest.raises(ValueError, match=key):
        LossConfig.from_mapping(settings)


def test_reparameterised_samples_have_the_posterior_moments() -> None:
    torch.manual_seed(0)
    mu = torch.full((20000, 1), 2.0, requires_grad=True)
    log_var = torch.full((20000, 1), math.log(4.0), requires_grad=True)
    z = reparameterise(mu, log_var)
    assert z.mean().item() == pytest.approx(2.0, abs=0.05)
    assert z.std().item() == pytest.approx(2.0, abs=0.05)
    z.sum().backward()
    assert torch.allclose(mu.grad, torch.ones_like(mu))
