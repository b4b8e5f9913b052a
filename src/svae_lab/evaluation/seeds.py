"""Mean ± std over the seeds of a sweep's runs, as the report's tables and the sweep's summary
line give them.

    mean, std = mean_std(values, ddof=1)     # values: (S, ...) one entry per seed
"""

from __future__ import annotations

import numpy as np


def mean_std(values: np.ndarray, ddof: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std over axis 0 (the seeds); std is NaN where fewer than ddof + 1 seeds.

    Args:
        values: (S, ...) one entry per seed.
        ddof: 1 for the sample standard deviation, 0 for the population one.

    Returns:
        (mean, std), each shaped like one entry; both NaN when S = 0.
    """
    values = np.asarray(values, dtype=np.float64)
    shape = values.shape[1:]
    if values.shape[0] == 0:
        return np.full(shape, np.nan), np.full(shape, np.nan)
    if values.shape[0] <= ddof:
        return values.mean(axis=0), np.full(shape, np.nan)
    return values.mean(axis=0), values.std(axis=0, ddof=ddof)
