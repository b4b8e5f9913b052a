"""Structured schemas of the config groups, so that a wrong key or type fails when Hydra composes
the config, with the key in the message (`data.batch_size`, `robot.lidar.n_beams`, …).

The YAML files of `conf/robot`, `conf/data` and `conf/logger` start from these schemas (their
`defaults: [base_<group>, _self_]`). Values are checked further where they are used: robots by
`RobotConfig`, the data module's by `FieldDataModule`, models' by their constructors, and the
trainer's arguments (any `lightning.Trainer` argument may be added) by Lightning.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig

from svae_lab.robot import CONF_DIR, ClassBalance, RobotConfig


@dataclass
class DataConfig:
    """Arguments of `svae_lab.data.datamodule.FieldDataModule` (see conf/data/default.yaml)."""

    path: str | None = None
    simulator: Any = "default"
    cache_dir: str | None = None
    split_seed: int = 0
    test_fraction: float = 0.2
    val_fraction: float = 0.1
    batch_size: int = 64
    eval_batch_size: int = 1024
    balance: dict[str, ClassBalance] | None = None
    augmentation: str = "fresh"
    range_noise: float = 0.1
    sector_noise: float = 0.4


@dataclass
class LoggerConfig:
    """MLflow tracking (see conf/logger/mlflow.yaml)."""

    tracking_uri: str | None = None
    experiment_name: str = "svae_lab"
    artifact_location: str | None = None
    log_artifacts: bool = True


def register_schemas() -> None:
    store = ConfigStore.instance()
    store.store(group="robot", name="base_robot", node=RobotConfig)
    store.store(group="data", name="base_data", node=DataConfig)
    store.store(group="logger", name="base_logger", node=LoggerConfig)


register_schemas()  # here, where they are defined: whoever composes a config imports this module


def compose_config(
    overrides: Sequence[str] = (), name: str = "train", return_hydra_config: bool = False
) -> DictConfig:
    """The config `conf/<name>.yaml` with `overrides`, as `python -m svae_lab.train` composes it
    (outside a Hydra app: tests, benchmarks)."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(name, overrides=list(overrides), return_hydra_config=return_hydra_config)
