"""Whether a probability of 0.9 means 90 %: ECE, Brier score, temperature (the reliability bins
are `svae_lab.evaluation.reliability`).

    ece = expected_calibration_error(probs, y)                  # 15 bins (torchmetrics)
    temperature = fit_temperature(val_logits, val_y)            # then softmax(logits / T)

Confidence is the top class probability; a bin's accuracy is the share of its steps whose top
class is the actual one. ECE (Guo et al. 2017, "On calibration of modern neural networks") is the
step-weighted mean of |accuracy − confidence| over 15 equal-width bins; the Brier score (Brier
1950) is the mean over steps of Σ_c (p_c − [y = c])², 0 for perfect, 2 at worst. Temperature
scaling divides the logits by one T > 0 fitted on the validation runs by minimum negative
log-likelihood; the argmax, hence every per-step and event score, is unchanged.
"""

from __future__ import annotations

import numpy as np
import torch
from torchmetrics.functional.classification import multiclass_calibration_error

from svae_lab.evaluation.reliability import N_BINS, checked_probs


def expected_calibration_error(probs, y_true, n_bins: int = N_BINS) -> float:
    """ECE of the top-class confidence over `n_bins` equal-width bins (torchmetrics, L1)."""
    probs, y_true = checked_probs(probs, y_true, "expected_calibration_error")
    return float(
        multiclass_calibration_error(
            torch.from_numpy(probs), torch.from_numpy(y_true), probs.shape[1], n_bins, "l1"
        )
    )


def brier_score(probs, y_true) -> float:
    """Mean over steps of Σ_c (p_c − [y = c])² (multi-class Brier score)."""
    probs, y_true = checked_probs(probs, y_true, "brier_score")
    one_hot = np.eye(probs.shape[1])[y_true]
    return float(((probs - one_hot) ** 2).sum(axis=1).mean())


def fit_temperature(logits, y_true, max_iter: int = 200) -> float:
    """T > 0 minimising the mean NLL of softmax(logits / T) on (validation) steps.

    Fitted over log T with L-BFGS, so T stays positive; T > 1 softens over-confident outputs.
    """
    logits = torch.as_tensor(np.asarray(logits), dtype=torch.float64)
    y_true = torch.as_tensor(np.asarray(y_true), dtype=torch.int64)
    if logits.ndim != 2 or y_true.shape != logits.shape[:1] or not len(y_true):
        raise ValueError(
            f"fit_temperature: expected non-empty logits (N, C) and y_true (N,), got "
            f"{tuple(logits.shape)} and {tuple(y_true.shape)}"
        )
    log_t = torch.zeros((), dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.LBFGS([log_t], lr=0.5, max_iter=max_iter, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = torch.nn.functional.cross_entropy(logits / log_t.exp(), y_true)
        loss.backward()
        return loss

    optimizer.step(closure)
    return float(log_t.detach().exp())
