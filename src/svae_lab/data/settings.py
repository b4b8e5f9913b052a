"""The data module's settings (`data:` of the train config) and the schemas Hydra checks.

    settings = DataSettings(val_fraction=0.0, undersampling="stride")   # checked on construction

`DataConfig` is the schema of `conf/data/*.yaml` (`defaults: [base_data, _self_]`), registered with
Hydra's config store here, with the robot config's schema, so that composing a train config checks
keys and types before anything runs.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, make_dataclass
from typing import Any, get_type_hints

from hydra.core.config_store import ConfigStore

from svae_lab.core.class_balance import ClassBalance
from svae_lab.core.config import ConfigError
from svae_lab.core.robot import RobotConfig
from svae_lab.data.balance import UNDERSAMPLING_MODES
from svae_lab.data.features import check_sector_features

AUGMENTATION_MODES = ("fresh", "fixed", "none")
STORAGE_MODES = ("memory", "mmap", "auto")


@dataclass(frozen=True)
class DataSettings:
    """How `FieldDataModule` splits, balances and batches the runs it reads (its keyword
    arguments; see its docstring), checked on construction with the config key in the error."""

    # seed of the run split and the under-sampling, fixed by default so that the training seed
    # varies only the weights, as in the paper
    split_seed: int = 0
    test_fraction: float = 0.2
    val_fraction: float = 0.0  # as conf/data/default.yaml: the paper has no validation runs
    batch_size: int = 64
    eval_batch_size: int = 1024
    balance: dict[str, ClassBalance] | None = None  # per class name; None: the robot config's
    augmentation: str = "fresh"
    range_noise: float = 0.1
    sector_noise: float = 0.4
    sector_features: str = "mean"
    # x_l standardised with training-set statistics (the paper's eq. 6 mixes speeds in m/s with
    # [0, 1] distances); false feeds it as read, as the authors' code does
    standardize_x_l: bool = True
    undersampling: str = "stride"  # which steps a class with keep < 1 keeps (`balance_plan`)
    storage: str = "auto"  # memory, mmap or auto (module docstring); the module's storage_used
    mmap_threshold_gb: float = 1.0

    def __post_init__(self) -> None:
        if self.storage not in STORAGE_MODES:
            raise ConfigError(
                f"data.storage: must be one of {list(STORAGE_MODES)}, got {self.storage!r}"
            )
        if not self.mmap_threshold_gb > 0:
            raise ConfigError(f"data.mmap_threshold_gb: must be > 0, got {self.mmap_threshold_gb}")
        if self.augmentation not in AUGMENTATION_MODES:
            raise ConfigError(
                f"data.augmentation: must be one of {list(AUGMENTATION_MODES)}, "
                f"got {self.augmentation!r}"
            )
        check_sector_features(self.sector_features)
        if self.undersampling not in UNDERSAMPLING_MODES:
            raise ConfigError(
                f"data.undersampling: must be one of {list(UNDERSAMPLING_MODES)}, "
                f"got {self.undersampling!r}"
            )
        if self.batch_size <= 0:
            raise ConfigError(f"data.batch_size: must be a positive integer, got {self.batch_size}")


# The schema of conf/data/*.yaml (`defaults: [base_data, _self_]`): the data module's class,
# where the runs come from (`path` / `simulator` / `cache_dir`:
# `svae_lab.training.builders.dataset_path` resolves them), then the `DataSettings` with their
# defaults, in order, not written twice. Mutable, as Hydra needs it.
_SETTINGS_TYPES = get_type_hints(DataSettings)
DataConfig = make_dataclass(
    "DataConfig",
    [
        ("_target_", str, "svae_lab.data.datamodule.FieldDataModule"),
        ("path", str | None, None),
        ("simulator", Any, "default"),
        ("cache_dir", str | None, None),
        *((f.name, _SETTINGS_TYPES[f.name], f.default) for f in fields(DataSettings)),
    ],
)
ConfigStore.instance().store(group="data", name="base_data", node=DataConfig)
# The schema of conf/robot/*.yaml (`defaults: [base_robot, _self_]`), registered here rather
# than in svae_lab.core.robot, which the robot runtime imports without Hydra.
ConfigStore.instance().store(group="robot", name="base_robot", node=RobotConfig)
