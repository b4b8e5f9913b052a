"""Loading validated configs, and the error that names the file and key of a bad one.

    from svae_lab.config import ConfigError, load_config
    sim = load_config(SimulatorConfig, "tiny", "simulator", folder="simulate")  # conf/simulate/

Each schema is a dataclass defined, and registered with Hydra's config store, beside the code it
configures: `RobotConfig` in `svae_lab.robot`, `DataConfig` in `svae_lab.data.datamodule`,
`LoggerConfig` in `svae_lab.tracking`; so a wrong key or type fails when Hydra composes the
config, with the key in the message (`data.batch_size`, `robot.lidar.n_beams`, …). Values are
checked further where they are used.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any, TypeVar

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from svae_lab.paths import CONF_DIR

T = TypeVar("T")

RENAMED_FOLDERS = {"simulate": "simulator"}
"""Config folders renamed to mirror the package (`conf/simulate/` ↔ `svae_lab/simulate/`), with
their old names, still read (with a warning) until the next release."""


class ConfigError(ValueError):
    """A config failed validation; the message names the file (if any) and the key."""


def load_config(schema: type[T], source: Any, group: str, folder: str | None = None) -> T:
    """Build a validated dataclass `schema` from a config name in `conf/<folder>/` (default: the
    group's name), a YAML path, a dict or a Hydra node (an instance of `schema` passes through).
    Errors name the keys as `<group>.<key>`.

    Raises:
        ConfigError: naming the file and the offending key, e.g. `robot.lidar.n_beams`.
    """
    if isinstance(source, schema):
        return source
    origin = "<config>"
    if isinstance(source, str | Path):
        path = Path(source)
        folder = folder or group
        if not path.suffix:
            path = _named_config(folder, str(source))
        if not path.is_file():
            known = sorted(p.stem for p in (CONF_DIR / folder).glob("*.yaml"))
            raise ConfigError(f"{path}: no such {group} config (known: {known})")
        origin = str(path)
        source = OmegaConf.load(path)
        source.pop("defaults", None)  # the Hydra schema line; the schema is applied here
    try:
        config = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), source))
    except OmegaConfBaseException as error:
        key = getattr(error, "full_key", None) or "?"
        reason = str(error.msg).splitlines()[0]
        raise ConfigError(f"{origin}: {group}.{key}: {reason}") from None
    except ConfigError as error:
        raise ConfigError(f"{origin}: {error}") from None
    assert isinstance(config, schema)
    return config


def _named_config(folder: str, name: str) -> Path:
    """`conf/<folder>/<name>.yaml`, or the file of that name under the folder's old name."""
    path = CONF_DIR / folder / f"{name}.yaml"
    old = CONF_DIR / RENAMED_FOLDERS.get(folder, folder) / f"{name}.yaml"
    if not path.is_file() and old != path and old.is_file():
        warnings.warn(
            f"{old}: conf/{old.parent.name}/ is now conf/{folder}/ (it mirrors "
            f"svae_lab/{folder}/); move the file there: the old folder is read only until the "
            "next release",
            FutureWarning,
            stacklevel=3,
        )
        return old
    return path
