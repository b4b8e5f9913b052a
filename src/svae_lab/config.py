"""Loading validated configs, and the error that names the file and key of a bad one.

    from svae_lab.config import ConfigError, load_config
    sim = load_config(SimulatorConfig, "tiny", "simulator", folder="simulate")  # conf/simulate/
    sys.argv[1:] = renamed_overrides(sys.argv[1:], "train")  # logger.x=… → tracking.x=…

Each schema is a dataclass defined, and registered with Hydra's config store, beside the code it
configures: `RobotConfig` in `svae_lab.robot`, `DataConfig` in `svae_lab.data.datamodule`,
`TrackingConfig` in `svae_lab.tracking`; so a wrong key or type fails when Hydra composes the
config, with the key in the message (`data.batch_size`, `robot.lidar.n_beams`, …). Values are
checked further where they are used.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from svae_lab.config_error import ConfigError
from svae_lab.paths import CONF_DIR

T = TypeVar("T")

RENAMED_FOLDERS = {"simulate": "simulator", "tracking": "logger"}
"""Config folders renamed to mirror the package (`conf/simulate/` ↔ `svae_lab/simulate/`,
`conf/tracking/` ↔ `svae_lab/tracking.py`), with their old names, still read (with a warning)
until the next release: files by `load_config`, Hydra groups on the command line by
`renamed_overrides`."""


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


def renamed_overrides(overrides: Sequence[str], primary: str) -> list[str]:
    """Command-line `overrides` of the primary config `conf/<primary>.yaml` with each Hydra group
    of it that `RENAMED_FOLDERS` renamed written under its new name (`logger=mlflow`,
    `logger.log_artifacts=false` → `tracking=…`, `tracking.log_artifacts=…`), with a warning.

    Raises:
        ConfigError: for an option only the old folder has (`conf/logger/mine.yaml`): Hydra
            composes groups from their folder, so the file must move.
    """
    defaults = OmegaConf.load(CONF_DIR / f"{primary}.yaml").get("defaults", [])
    groups = {key for entry in defaults if isinstance(entry, DictConfig) for key in entry}
    renamed = {old: new for new, old in RENAMED_FOLDERS.items() if new in groups}
    out = []
    for override in overrides:
        prefix = override[: len(override) - len(override.lstrip("+~"))]
        key, sep, value = override[len(prefix) :].partition("=")
        group, dot, rest = key.partition(".")
        if group not in renamed:
            out.append(override)
            continue
        new = renamed[group]
        if sep and not dot and not (CONF_DIR / new / f"{value}.yaml").is_file():
            old = CONF_DIR / group / f"{value}.yaml"
            if old.is_file():
                raise ConfigError(_moved(old, new) + f"; move it to {CONF_DIR / new}/")
        out.append(f"{prefix}{new}{dot}{rest}{sep}{value}")
        what = f"{override!r}: the config group {group} is now {new} ({out[-1]!r})"
        _warn_renamed(what, new, stacklevel=3)
    return out


def _named_config(folder: str, name: str) -> Path:
    """`conf/<folder>/<name>.yaml`, or the file of that name under the folder's old name."""
    path = CONF_DIR / folder / f"{name}.yaml"
    old = CONF_DIR / RENAMED_FOLDERS.get(folder, folder) / f"{name}.yaml"
    if not path.is_file() and old != path and old.is_file():
        _warn_renamed(_moved(old, folder) + "; move the file there", folder, stacklevel=4)
        return old
    return path


def _moved(old: Path, folder: str) -> str:
    return f"{old}: conf/{old.parent.name}/ is now conf/{folder}/"


def _warn_renamed(what: str, folder: str, stacklevel: int) -> None:
    warnings.warn(
        f"{what} (it mirrors svae_lab.{folder}): the old name is read only until the next release",
        FutureWarning,
        stacklevel=stacklevel,
    )
