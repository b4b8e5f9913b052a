"""The simplified confusion matrices of appendix A: the obstacle classes merged.

Confusion matrices are in the paper's layout (`svae_lab.evaluation.confusion.
percent_predicted_by_actual`): column j is actual class j, row i predicted class i, in percent
of the actual class. The simplified matrix (the obstacle classes merged,
appendix A) is computed from each seed's counts, normalised per actual class, and only then
averaged, so a merged column is the share of all obstacle samples, not a mean of two shares.
Which classes are obstacles comes from the robot config (`report.runs.sweep_obstacle_classes`).
"""

from __future__ import annotations

import numpy as np

MERGED_OBSTACLE = "obstacle"


def simplified_classes(class_names: list[str], obstacles: list[str]) -> list[str] | None:
    """The class list with the `obstacles` classes merged into one, in the place of the first, or
    None if fewer than two of them are classes (nothing to merge). The merged class is called
    `obstacle` unless another class has that name, then by the names it merges (`a+b`)."""
    obstacles = [name for name in class_names if name in obstacles]
    if len(obstacles) < 2:
        return None
    others = [name for name in class_names if name not in obstacles]
    merged_name = "+".join(obstacles) if MERGED_OBSTACLE in others else MERGED_OBSTACLE
    merged = list(others)
    merged.insert(class_names.index(obstacles[0]), merged_name)
    return merged


def merge_obstacles(counts: np.ndarray, class_names: list[str], obstacles: list[str]) -> np.ndarray:
    """(C, C) counts (rows actual) → (C', C') counts with the `obstacles` classes summed.

    Raises:
        ValueError: if fewer than two of `obstacles` are in the class list.
    """
    merged_names = simplified_classes(class_names, obstacles)
    if merged_names is None:
        raise ValueError(
            f"merge_obstacles: classes {class_names} do not contain two of {list(obstacles)}"
        )
    counts = np.asarray(counts, dtype=np.float64)
    if counts.shape != (len(class_names), len(class_names)):
        raise ValueError(
            f"merge_obstacles: counts have shape {counts.shape}, expected "
            f"({len(class_names)}, {len(class_names)}) for classes {class_names}"
        )
    # The merged class stands where the first obstacle class stood.
    first = min(class_names.index(name) for name in obstacles if name in class_names)
    target = [first if name in obstacles else merged_names.index(name) for name in class_names]
    merge = np.zeros((len(merged_names), len(class_names)))  # (C', C): old class → new class
    merge[target, np.arange(len(class_names))] = 1.0
    return merge @ counts @ merge.T
