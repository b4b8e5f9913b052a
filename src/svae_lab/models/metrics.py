"""Classification scores of the paper derived from one confusion matrix (rows = actual class).

Like torchmetrics' Cohen kappa, every score reuses the confusion-matrix state, so validation and
test keep one `MulticlassConfusionMatrix` each.
"""

from __future__ import annotations

from torch import Tensor


def recall_per_class(confusion: Tensor) -> Tensor:
    """(C, C) counts → (C,) recall of each actual class (the paper's per-class accuracy).

    A class absent from the actual labels has no defined recall and gives NaN.
    """
    confusion = confusion.double()
    return confusion.diagonal() / confusion.sum(dim=1)


def average_accuracy(confusion: Tensor) -> Tensor:
    """Mean over the classes present in the actual labels of their recall; scalar."""
    return recall_per_class(confusion).nanmean()


def cohen_kappa(confusion: Tensor) -> Tensor:
    """Cohen's kappa, (p_o - p_e) / (1 - p_e), from (C, C) counts; scalar."""
    confusion = confusion.double()
    total = confusion.sum()
    observed = confusion.diagonal().sum() / total
    expected = (confusion.sum(dim=1) * confusion.sum(dim=0)).sum() / total**2
    return (observed - expected) / (1.0 - expected)


def scores(confusion: Tensor) -> dict[str, Tensor]:
    """`kappa`, `avg_acc` and `recall` (C,) from (C, C) counts."""
    return {
        "kappa": cohen_kappa(confusion),
        "avg_acc": average_accuracy(confusion),
        "recall": recall_per_class(confusion),
    }
