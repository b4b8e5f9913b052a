"""Fitting the PCA+MLR baseline (paper appendix C): PCA of x_h, then multinomial logistic
regression.

    python -m svae_lab.train model=pca_mlr

It runs under the same Trainer as the other methods, for one epoch and without an optimiser:
the training batches are collected and scikit-learn fits once all of them are seen (before the
epoch's validation, which Lightning runs before `on_train_epoch_end`). The fitted PCA and
regression weights are copied into the buffers of the `PCAMLRNetwork`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from sklearn.decomposition import PCA
from sklearn.linear_model import LogisticRegression
from torch import Tensor
from torch.nn import functional as F

from svae_lab.models.base import Batch, FailureIdentifier
from svae_lab.models.components import positive_int
from svae_lab.models.pca_mlr.torch_model import PCAMLRNetwork
from svae_lab.models.task import TaskSpec


class PCAMLR(FailureIdentifier):
    """PCA (`n_components`) of x_h concatenated with x_l → multinomial logistic regression.

    Args:
        task: What the data decides (sizes, class names, dataset size).
        n_components: Number of principal components of x_h (paper: 30).
        max_iter: Iteration limit of the lbfgs solver.
    """

    network: PCAMLRNetwork

    def __init__(
        self, task: TaskSpec | Mapping, n_components: int = 30, max_iter: int = 2000
    ) -> None:
        super().__init__(task, optimizer=None)
        self.network = PCAMLRNetwork(**self.task.network_sizes(), n_components=n_components)
        self.max_iter = positive_int(max_iter, "model.max_iter")
        self.train_batches: list[Batch] = []

    def planned_epochs(self, max_epochs: int) -> int:
        """One pass collects the whole training set; more epochs would only refit."""
        return 1

    def configure_optimizers(self) -> None:
        return None

    def loss_terms(self, batch: Batch) -> tuple[dict[str, Tensor], Tensor]:
        logits = self.network(batch["x_h"], batch["x_l"])  # (B, C)
        ce = F.cross_entropy(logits, batch["y"])
        return {"loss": ce, "ce": ce}, logits

    def training_step(self, batch: Batch, batch_idx: int) -> None:
        self.train_batches.append({key: value.detach().cpu() for key, value in batch.items()})

    def on_validation_epoch_start(self) -> None:
        if not self.trainer.sanity_checking:
            self.fit_collected()

    def on_train_epoch_end(self) -> None:
        self.fit_collected()
        super().on_train_epoch_end()

    def fit_collected(self) -> None:
        """Fit on the batches collected this epoch, if any, and log the training scores."""
        if not self.train_batches:
            return
        x_h, x_l, y = (
            torch.cat([batch[key] for batch in self.train_batches]).numpy()
            for key in ("x_h", "x_l", "y")
        )
        self.train_batches = []
        variance_retained = self.fit_pca_regression(
            x_h.astype(np.float64), x_l.astype(np.float64), y
        )
        network = self.network
        logits = network(*(torch.from_numpy(x).to(network.pca_mean) for x in (x_h, x_l)))  # (N, C)
        ce = F.cross_entropy(logits, torch.from_numpy(y).to(self.device))
        metrics = {"pca_variance_retained": variance_retained, "loss": ce, "ce": ce}
        self.log_dict(
            {f"train/{k}": float(v) for k, v in metrics.items()}, on_step=False, on_epoch=True
        )

    def fit_pca_regression(self, x_h: np.ndarray, x_l: np.ndarray, y: np.ndarray) -> float:
        """Fit PCA and the regression on (N, H), (N, L), (N,) and store them; returns the
        fraction of the variance of x_h that the components retain."""
        missing = sorted(set(range(self.task.n_classes)) - set(np.unique(y).tolist()))
        if missing:
            names = [self.task.class_names[c] for c in missing]
            raise ValueError(f"pca_mlr: the training batches contain no example of {names}")
        # Exact and deterministic like the full SVD, faster for N ≫ H: the eigenvectors of
        # the (H, H) covariance.
        pca = PCA(n_components=self.network.n_components, svd_solver="covariance_eigh").fit(x_h)
        features = np.concatenate([pca.transform(x_h), x_l], axis=1)  # (N, K + L)
        regression = LogisticRegression(solver="lbfgs", max_iter=self.max_iter).fit(features, y)
        coef, intercept = regression.coef_, regression.intercept_
        if self.task.n_classes == 2:
            # Binary regression keeps one row, the logit of class 1 against class 0.
            coef = np.concatenate([np.zeros_like(coef), coef])
            intercept = np.concatenate([np.zeros_like(intercept), intercept])
        for name, value in [
            ("pca_mean", pca.mean_),
            ("pca_components", pca.components_),
            ("coef", coef),
            ("intercept", intercept),
        ]:
            getattr(self.network, name).copy_(torch.from_numpy(value))
        return float(pca.explained_variance_ratio_.sum())
