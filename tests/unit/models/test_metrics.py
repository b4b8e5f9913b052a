"""The paper's scores from one confusion matrix (`svae_lab.core.scores`): against
scikit-learn and torchmetrics, on the matrix torchmetrics counts in training, and as the base
class logs them."""

import numpy as np
import pytest
import torch
from lightning import Trainer
from sklearn.metrics import cohen_kappa_score, confusion_matrix, recall_score
from torch.nn import functional as F
from torch.utils.data import DataLoader
from torchmetrics.classification import MulticlassConfusionMatrix
from torchmetrics.functional.classification import multiclass_cohen_kappa

from svae_lab.core.scores import scores
from svae_lab.models.base import FailureIdentifier
from svae_lab.models.task import TaskSpec

CLASS_NAMES = ["normal", "row_collision", "untraversable_obstacle", "traversable_obstacle"]
# Class 2 is never predicted; class 3 is predicted for actual 0 and 3.
Y_TRUE = np.array([0, 0, 0, 0, 0, 1, 1, 1, 2, 2, 3, 3, 3, 0, 1, 2])
Y_PRED = np.array([0, 0, 3, 0, 1, 1, 1, 0, 0, 1, 3, 3, 0, 0, 1, 3])


def confusion() -> np.ndarray:
    """The counts of Y_PRED against Y_TRUE as training gets them from torchmetrics."""
    metric = MulticlassConfusionMatrix(len(CLASS_NAMES))
    metric.update(torch.from_numpy(Y_PRED), torch.from_numpy(Y_TRUE))
    return metric.compute().cpu().numpy()


def random_counts(seed: int, n_classes: int) -> np.ndarray:
    """(C, C) counts of up to 10^5 per cell; one actual class absent for every other seed."""
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, rng.choice([5, 50, 100_000]), size=(n_classes, n_classes))
    if seed % 2:
        counts[rng.integers(n_classes)] = 0  # NaN recall, left out of the average
    return counts


def torch_scores(confusion: torch.Tensor) -> dict[str, torch.Tensor]:
    """The same formulas in torch float64 operations on torchmetrics' tensor: what the base class
    logs must not depend on which of the two computes it."""
    confusion = confusion.double()
    recall = confusion.diagonal() / confusion.sum(dim=1)
    total = confusion.sum()
    observed = confusion.diagonal().sum() / total
    expected = (confusion.sum(dim=1) * confusion.sum(dim=0)).sum() / total**2
    return {
        "kappa": (observed - expected) / (1.0 - expected),
        "avg_acc": recall.nanmean(),
        "recall": recall,
    }


def test_confusion_rows_are_actual_classes() -> None:
    np.testing.assert_array_equal(confusion(), confusion_matrix(Y_TRUE, Y_PRED))


def test_scores_match_scikit_learn() -> None:
    result = scores(confusion())
    recall = recall_score(Y_TRUE, Y_PRED, average=None)
    np.testing.assert_allclose(result["recall"], recall)
    assert recall[2] == 0.0
    assert result["avg_acc"] == pytest.approx(recall.mean())
    assert result["kappa"] == pytest.approx(cohen_kappa_score(Y_TRUE, Y_PRED))


def test_class_absent_from_actual_labels_is_left_out_of_the_average() -> None:
    result = scores(np.array([[3, 1, 0], [1, 1, 0], [0, 0, 0]]))
    assert np.isnan(result["recall"][2])
    assert result["avg_acc"] == pytest.approx((0.75 + 0.5) / 2)


def test_a_matrix_that_is_not_square_is_refused() -> None:
    with pytest.raises(ValueError, match=r"expected a \(C, C\) matrix, got shape \(2, 3\)"):
        scores(np.zeros((2, 3), np.int64))


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("n_classes", [2, 3, 4, 7])
def test_kappa_is_torchmetrics_cohen_kappa_of_the_same_matrix(seed: int, n_classes: int) -> None:
    """torchmetrics' kappa (float32) of the steps whose `MulticlassConfusionMatrix` is `counts`."""
    counts = np.random.default_rng(seed).integers(1, 300, size=(n_classes, n_classes))
    if seed % 2:
        counts[seed % n_classes] = 0  # an absent actual class
    cells = np.repeat(np.arange(n_classes**2), counts.ravel())  # one entry per step
    target, preds = torch.from_numpy(cells // n_classes), torch.from_numpy(cells % n_classes)
    matrix = MulticlassConfusionMatrix(n_classes)
    matrix.update(preds, target)
    np.testing.assert_array_equal(matrix.compute().numpy(), counts)
    theirs = multiclass_cohen_kappa(preds, target, num_classes=n_classes).item()
    assert scores(counts)["kappa"] == pytest.approx(theirs, rel=1e-5, abs=1e-6)


def same(mine: float, theirs: torch.Tensor) -> bool:
    """Equal to the last bit, or both NaN (kappa of a matrix with one class only)."""
    return mine == theirs.item() or bool(np.isnan(mine) and theirs.isnan())


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # 0/0 kappa
@pytest.mark.parametrize("seed", range(40))
@pytest.mark.parametrize("n_classes", [2, 3, 4])
def test_scores_equal_the_torch_formulas_to_the_last_bit(seed: int, n_classes: int) -> None:
    """In float64, and in the float32 the base class logs, for the robots' class counts (2 to 4:
    with more classes the sum in `avg_acc` may round in another order than torch's)."""
    counts = random_counts(seed, n_classes)
    mine, theirs = scores(counts), torch_scores(torch.from_numpy(counts))
    for key in ("kappa", "avg_acc"):
        assert same(mine[key], theirs[key]), key
        logged = torch.tensor(mine[key], dtype=torch.float32).double().item()
        assert same(logged, theirs[key].float()), key
    np.testing.assert_array_equal(mine["recall"], theirs["recall"].numpy())


class FixedPredictions(FailureIdentifier):
    """Predicts the class index stored in x_l[:, 0], to test the base class' logging."""

    def forward(self, x_h: torch.Tensor, x_l: torch.Tensor) -> torch.Tensor:
        return 10.0 * F.one_hot(x_l[:, 0].long(), self.task.n_classes).float()

    def loss_terms(self, batch):
        logits = self(batch["x_h"], batch["x_l"])
        ce = F.cross_entropy(logits, batch["y"])
        return {"loss": ce, "ce": ce}, logits


def test_logged_scores_and_confusion_match_scikit_learn() -> None:
    """Validation and test, over two batches: the logged scores are the float32 of `scores` of
    the whole epoch's counts."""
    task = TaskSpec(3, 1, CLASS_NAMES, 1.8, len(Y_TRUE), 1)
    model = FixedPredictions(task, optimizer=None)
    x_l = torch.from_numpy(Y_PRED).float()[:, None]
    y = torch.from_numpy(Y_TRUE)
    batches = [
        {"x_h": torch.zeros(len(y[part]), 3), "x_l": x_l[part], "y": y[part]}
        for part in (slice(0, 7), slice(7, 16))
    ]
    trainer = Trainer(
        accelerator="cpu", logger=False, enable_progress_bar=False, enable_model_summary=False
    )
    expected = scores(confusion_matrix(Y_TRUE, Y_PRED))
    trainer.validate(model, DataLoader(batches, batch_size=None), verbose=False)
    for key in ("kappa", "avg_acc"):
        logged = trainer.callback_metrics[f"val/{key}"]
        assert logged.dtype == torch.float32
        assert logged.item() == torch.tensor(expected[key], dtype=torch.float32).item()
    trainer.test(model, DataLoader(batches, batch_size=None), verbose=False)
    metrics = trainer.callback_metrics
    recall = recall_score(Y_TRUE, Y_PRED, average=None)
    assert metrics["test/kappa"].item() == pytest.approx(cohen_kappa_score(Y_TRUE, Y_PRED))
    assert metrics["test/avg_acc"].item() == pytest.approx(recall.mean())
    for name, expected_recall in zip(CLASS_NAMES, recall, strict=True):
        assert metrics[f"test/acc/{name}"].item() == pytest.approx(expected_recall)
    np.testing.assert_array_equal(model.test_confusion, confusion_matrix(Y_TRUE, Y_PRED))
