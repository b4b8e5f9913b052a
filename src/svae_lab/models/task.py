"""The task a model is built for: sizes, classes and training-set size, which the robot config and
the data decide (`TaskSpec`); the loss and every method's LightningModule read it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.robot import RobotConfig


@dataclass
class TaskSpec:
    """What the robot config and the data decide; the training code builds it and passes `task=`.

    Attributes:
        n_beams: H, the size of x_h.
        n_low_dim: L, the size of x_l.
        class_names: Names of the C classes, in label order.
        clip_m: Clip distance of the ranges in metres (x_h = clipped range / clip_m).
        n_train: N, the number of training datapoints (after balancing).
        n_train_batches: Number of training batches per epoch.
        x_l_mean, x_l_std: The standardisation of the x_l the model is given (training-set
            statistics); None where x_l is not standardised. svae_uni undoes it (paper units).
    """

    n_beams: int
    n_low_dim: int
    class_names: list[str]
    clip_m: float
    n_train: int
    n_train_batches: int
    x_l_mean: list[float] | None = None
    x_l_std: list[float] | None = None

    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    def network_sizes(self) -> dict[str, int]:
        """The input and output sizes every network takes (`n_beams`, `n_low_dim`, `n_classes`)."""
        return {"n_beams": self.n_beams, "n_low_dim": self.n_low_dim, "n_classes": self.n_classes}

    @classmethod
    def for_robot(
        cls,
        robot: RobotConfig,
        n_train: int,
        n_train_batches: int,
        x_l_stats: FeatureStats | None = None,
    ) -> TaskSpec:
        """The sizes and classes of a `RobotConfig`, with the training set's size and, where
        given, the standardisation of x_l."""
        return cls(
            n_beams=robot.n_beams,
            n_low_dim=robot.n_low_dim,
            class_names=list(robot.class_names),
            clip_m=robot.clip_m,
            n_train=n_train,
            n_train_batches=n_train_batches,
            x_l_mean=None if x_l_stats is None else list(x_l_stats.mean),
            x_l_std=None if x_l_stats is None else list(x_l_stats.std),
        )

    @classmethod
    def from_mapping(cls, task: TaskSpec | Mapping) -> TaskSpec:
        """Accept a `TaskSpec` or a mapping of its fields (Hydra turns `task=` into a config)."""
        if isinstance(task, TaskSpec):
            return task
        return cls(
            n_beams=int(task["n_beams"]),
            n_low_dim=int(task["n_low_dim"]),
            class_names=[str(name) for name in task["class_names"]],
            clip_m=float(task["clip_m"]),
            n_train=int(task["n_train"]),
            n_train_batches=int(task["n_train_batches"]),
            x_l_mean=_floats(task.get("x_l_mean")),
            x_l_std=_floats(task.get("x_l_std")),
        )


def _floats(values: Iterable[float] | None) -> list[float] | None:
    return None if values is None else [float(value) for value in values]
