"""The paper's scores from one confusion matrix, against scikit-learn, and as the base class
logs them at test time."""

import numpy as np
import pytest
import torch
from lightning import Trainer
from sklearn.metrics import cohen_kappa_score, confusion_matrix, recall_score
from torch.nn import functional as F
from torch.utils.data import DataLoader
from torchmetrics.classification import MulticlassConfusionMatrix

from svae_lab.evaluation import confusion as numpy_scores
from svae_lab.models.base import FailureIdentifier
from svae_lab.models.metrics import average_accuracy, cohen_kappa, recall_per_class, scores
from svae_lab.models.task import TaskSpec

CLASS_NAMES = ["normal", "row_collision", "untraversable_obstacle", "traversable_obstacle"]
# Class 2 is never predicted; class 3 is predicted for actual 0 and 3.
Y_TRUE = np.array([0, 0, 0, 0, 0, 1, 1, 1, 2, 2, 3, 3, 3, 0, 1, 2])
Y_PRED = np.array([0, 0, 3, 0, 1, 1, 1, 0, 0, 1, 3, 3, 0, 0, 1, 3])


def confusion() -> torch.Tensor:
    metric = MulticlassConfusionMatrix(len(CLASS_NAMES))
    metric.update(torch.from_numpy(Y_PRED), torch.from_numpy(Y_TRUE))
    return metric.compute()


def test_confusion_rows_are_actual_classes() -> None:
    np.testing.assert_array_equal(confusion().numpy(), confusion_matrix(Y_TRUE, Y_PRED))


def test_scores_match_scikit_learn() -> None:
    recall = recall_score(Y_TRUE, Y_PRED, average=None)
    np.testing.assert_allclose(recall_per_class(confusion()).numpy(), recall)
    assert recall[2] == 0.0
    assert average_accuracy(confusion()).item() == pytest.approx(recall.mean())
    assert cohen_kappa(confusion()).item() == pytest.approx(cohen_kappa_score(Y_TRUE, Y_PRED))


def test_class_absent_from_actual_labels_is_left_out_of_the_average() -> None:
    counts = torch.tensor([[3, 1, 0], [1, 1, 0], [0, 0, 0]])
    assert torch.isnan(recall_per_class(counts)[2])
    assert average_accuracy(counts).item() == pytest.approx((0.75 + 0.5) / 2)


@pytest.mark.parametrize("seed", range(5))
def test_numpy_scores_equal_the_torch_ones(seed: int) -> None:
    """`evaluation.confusion` (predict, without torch) and `models.metrics` (training) agree."""
    counts = np.random.default_rng(seed).integers(0, 50, size=(4, 4))
    counts[seed % 4] = 0  # an absent actual class: NaN recall, left out of the average
    mine, theirs = numpy_scores.scores(counts), scores(torch.from_numpy(counts))
    assert mine["kappa"] == theirs["kappa"].item()
    assert mine["avg_acc"] == theirs["avg_acc"].item()
    np.testing.assert_array_equal(mine["recall"], theirs["recall"].numpy())


class FixedPredictions(FailureIdentifier):
    """Predicts the class index stored in x_l[:, 0], to test the base class' test-time logging."""

    def forward(self, x_h: torch.Tensor, x_l: torch.Tensor) -> torch.Tensor:
        return 10.0 * F.one_hot(x_l[:, 0].long(), self.task.n_classes).float()

    def loss_terms(self, batch):
        logits = self(batch["x_h"], batch["x_l"])
        ce = F.cross_entropy(logits, batch["y"])
        return {"loss": ce, "ce": ce}, logits


def test_logged_test_scores_and_confusion_match_scikit_learn() -> None:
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
    trainer.test(model, DataLoader(batches, batch_size=None), verbose=False)
    metrics = trainer.callback_metrics
    recall = recall_score(Y_TRUE, Y_PRED, average=None)
    assert metrics["test/kappa"].item() == pytest.approx(cohen_kappa_score(Y_TRUE, Y_PRED))
    assert metrics["test/avg_acc"].item() == pytest.approx(recall.mean())
    for name, expected in zip(CLASS_NAMES, recall, strict=True):
        assert metrics[f"test/acc/{name}"].item() == pytest.approx(expected)
    np.testing.assert_array_equal(model.test_confusion, confusion_matrix(Y_TRUE, Y_PRED))
