"""The training progress bar of a single run, redrawn a few times a second rather than every batch.

Lightning's `TQDMProgressBar` redraws the bar and recomputes its metrics after every batch,
a noticeable share of a small network's step; a bar that moves ten times a second looks the same.
"""

from __future__ import annotations

import time
from typing import Any

from lightning.pytorch.callbacks import TQDMProgressBar


class ThrottledProgressBar(TQDMProgressBar):
    """`TQDMProgressBar` whose training bar is redrawn at most every `interval_s` seconds.

    The first and the last batch of an epoch are always drawn, so the bar starts at once and ends
    on the epoch's true count and metrics.

    Args:
        interval_s: Least time between two redraws of the training bar.
    """

    def __init__(self, interval_s: float = 0.1) -> None:
        super().__init__()
        if not interval_s >= 0:
            raise ValueError(f"interval_s must be >= 0, got {interval_s!r}")
        self.interval_s = interval_s
        self._drawn_at = float("-inf")

    def on_train_epoch_start(self, trainer: Any, *args: Any) -> None:
        super().on_train_epoch_start(trainer, *args)
        self._drawn_at = float("-inf")

    def on_train_batch_end(
        self, trainer: Any, pl_module: Any, outputs: Any, batch: Any, batch_idx: int
    ) -> None:
        now = time.monotonic()
        last = batch_idx + 1 == self.total_train_batches
        if last or now - self._drawn_at >= self.interval_s:
            self._drawn_at = now
            super().on_train_batch_end(trainer, pl_module, outputs, batch, batch_idx)
