"""What a run log is (docs/how-to/formats.md#run-logs): the records a dataset holds, in memory and
in `dataset.json` (`DatasetInfo`, its pydantic model).

    from svae_lab.data.schema import DatasetInfo, RunLog
    info = DatasetInfo.for_robot(robot, source={"simulator": "tiny"})

A dataset is a directory::

    dataset.json            robot, beam geometry, range units, class names, format version, runs
    runs/<run_id>.parquet   one row per time step: t, ranges, v_left, v_right, label, reset

A dataset of a LiDAR-only robot (`ros.wheel_topic: null`) says `"wheel_speeds": false` in
`dataset.json`; its runs keep the v_left and v_right columns, NaN on every row (the format stays
one format, and a reader checks that no speed was made up).

Reading and writing it is `svae_lab.data.runlog`; the checks of a run's values are in
`svae_lab.data.run_checks`; `svae_lab.data.dataset_json` reads `dataset.json` into the model.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

if TYPE_CHECKING:
    from svae_lab.core.robot import RobotConfig


FORMAT_VERSION = 1
COLUMNS = ("t", "ranges", "v_left", "v_right", "label", "reset")
UNLABELLED = -1
RANGE_SCALE = {"m": 1.0, "mm": 1e-3}  # range_units -> metres
RUN_ID_PATTERN = re.compile(r"[A-Za-z0-9_\-][A-Za-z0-9_.\-]*")
PLAIN_FILE_NAME = "letters, digits, '_', '-', '.'; not starting with '.'"
"""What a run id may be made of: it becomes the name of the run's file."""


class RunLogError(ValueError):
    """A dataset on disk is malformed; the message names the file, row and field."""


@dataclass
class RunLog:
    """One run: T time steps at the system rate. Ranges are in metres, +inf for no return."""

    run_id: str
    t: np.ndarray  # (T,) float64, seconds, strictly increasing
    ranges: np.ndarray  # (T, H) float32, metres
    v_left: np.ndarray  # (T,) float32, m/s; NaN throughout for a robot without wheel speeds
    v_right: np.ndarray  # (T,) float32, m/s; likewise
    label: np.ndarray  # (T,) int8, class index or -1 (unlabelled)
    reset: np.ndarray  # (T,) bool, the operator repositioned the robot before this step

    @property
    def n_steps(self) -> int:
        return len(self.t)


StepCounts = dict[str, Annotated[int, Field(ge=0)]]
"""run_id -> number of steps, in `dataset.json`."""


class DatasetInfo(BaseModel):
    """The contents of `dataset.json` (`runs` fills in as the runs are written): strict types (no
    "5" for a number, no 1080.0 for an integer, no 0 for a boolean), no unknown field, finite
    numbers."""

    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False)

    robot: str
    n_beams: int = Field(gt=0)
    angle_min_deg: float
    angle_increment_deg: float
    class_names: list[str] = Field(min_length=1)
    system_rate_hz: float = Field(gt=0)
    runs: StepCounts = Field(default_factory=dict)
    range_units: Literal["m", "mm"] = "m"  # the keys of RANGE_SCALE
    format_version: int = FORMAT_VERSION
    source: dict[str, Any] = Field(default_factory=dict)  # where the data came from
    wheel_speeds: bool = True  # false: a LiDAR-only robot, v_left and v_right NaN throughout

    @field_validator("runs")
    @classmethod
    def _run_ids_are_file_names(cls, runs: dict[str, int]) -> dict[str, int]:
        for run_id in runs:
            if not RUN_ID_PATTERN.fullmatch(run_id):
                raise ValueError(f"run id {run_id!r} is not a plain file name ({PLAIN_FILE_NAME})")
        return runs

    @classmethod
    def for_robot(cls, robot: RobotConfig, source: dict[str, Any] | None = None) -> DatasetInfo:
        return cls(
            robot=robot.name,
            n_beams=robot.lidar.n_beams,
            angle_min_deg=robot.lidar.angle_min_deg,
            angle_increment_deg=robot.lidar.angle_increment_deg,
            class_names=list(robot.class_names),
            system_rate_hz=robot.system_rate_hz,
            source=dict(source or {}),
            wheel_speeds=robot.has_wheel_speeds,
        )


@dataclass
class Dataset:
    root: Path
    info: DatasetInfo
    runs: list[RunLog]

    @property
    def n_steps(self) -> int:
        return sum(run.n_steps for run in self.runs)

    def class_counts(self) -> dict[str, int]:
        labels = np.concatenate([run.label for run in self.runs])
        return {name: int((labels == i).sum()) for i, name in enumerate(self.info.class_names)}


def check_run_id(run_id: object, where: str) -> None:
    """A run id becomes a file name: letters, digits, `_`, `-`, `.`, not starting with a dot."""
    if not isinstance(run_id, str) or not RUN_ID_PATTERN.fullmatch(run_id):
        raise RunLogError(
            f"{where}: run id {run_id!r} is not a plain file name ({PLAIN_FILE_NAME})"
        )
