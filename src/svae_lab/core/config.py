"""Loading validated configs, and the error that names the file and key of a bad one.

    from svae_lab.core.config import ConfigError, load_config
    sim = load_config(SimulatorConfig, "tiny", "simulator", folder="simulate")  # conf/simulate/

Each schema is a dataclass defined beside the code it configures (`RobotConfig` in
`svae_lab.core.robot`, `SimulatorConfig` in `svae_lab.simulate.simulator_config`, …) and registered
with Hydra's config store by the training side, so a wrong key or type fails when Hydra composes the
config, with the key in the message (`data.batch_size`, `robot.lidar.n_beams`, …). `load_config`
applies
the same schema to one file, dict or node without Hydra (the ROS node reads its robot this way):
OmegaConf merges it onto `OmegaConf.structured(schema)` (a wrong key, a value not of the field's
type; dicts merge onto their defaults, lists replace them) and builds the dataclass with
`OmegaConf.to_object`, which runs the schema's `__post_init__` checks. OmegaConf's errors become
`ConfigError`s naming the file and the full key. No float may be `nan` or `inf`. Such a file
holds plain values: a `${…}` interpolation, which would be resolved against nothing but the file
itself, is refused with its key; a file that is not UTF-8 is refused with its line.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from svae_lab.core.config_error import ConfigError
from svae_lab.core.json_file import read_text_file
from svae_lab.core.paths import CONF_DIR

T = TypeVar("T")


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
        path = _config_file(source, group, folder or group)
        origin = str(path)
        source = read_text_file(path, ConfigError, "")
    elif isinstance(source, DictConfig):  # a node of a composed config: resolved against its root
        source = OmegaConf.to_container(source, resolve=True)
    elif isinstance(source, Mapping):
        source = dict(source)
    try:
        node = OmegaConf.create(source)
    except yaml.YAMLError as error:
        raise ConfigError(f"{origin}: not readable as YAML ({error})") from None
    except OmegaConfBaseException as error:
        raise ConfigError(f"{origin}: {_message(error)}") from None
    if not isinstance(node, DictConfig):
        raise ConfigError(f"{origin}: expected a mapping of {group} keys, got a list")
    node.pop("defaults", None)  # a file's Hydra schema line; the schema is applied here
    for key, parent, name in _entries(node):
        if OmegaConf.is_interpolation(parent, name):
            raise ConfigError(
                f"{origin}: {group}.{key}: '${{…}}' interpolation is Hydra's and is not "
                "resolved in a config read on its own; write the value itself"
            )
    base = OmegaConf.structured(schema)
    try:
        merged = OmegaConf.merge(base, node)
    except OmegaConfBaseException as error:
        # OmegaConf names no key when a plain value stands where a section belongs
        key = error.full_key or _misplaced_value(base, node) or ""
        raise ConfigError(f"{origin}: {_join(group, key)}: {_message(error)}") from None
    for key, parent, name in _entries(merged):
        value = parent[name]
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{origin}: {group}.{key}: {value}, expected a finite number")
    try:
        config = OmegaConf.to_object(merged)
    except OmegaConfBaseException as error:
        key = _join(group, error.full_key)
        raise ConfigError(f"{origin}: {key}: {_message(error)}") from None
    except ConfigError as error:  # a schema's own check, already naming its key
        raise ConfigError(f"{origin}: {error}") from None
    assert isinstance(config, schema)
    return config


def _config_file(source: str | Path, group: str, folder: str) -> Path:
    """The file of a config name (`conf/<folder>/<name>.yaml`) or path, which must exist."""
    path = Path(source)
    if not path.suffix:
        path = CONF_DIR / folder / f"{source}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (CONF_DIR / folder).glob("*.yaml"))
        raise ConfigError(f"{path}: no such {group} config (known: {known})")
    return path


def _message(error: OmegaConfBaseException) -> str:
    """OmegaConf's message without the lines it adds (`full_key: …`, `object_type=…`)."""
    return str(error).split("\n    full_key:")[0]


def _entries(node: DictConfig | ListConfig, key: str = "") -> Iterator[tuple[str, Any, Any]]:
    """Every entry of `node`, depth first, as (full key: `lidar.n_beams`, `sectors_deg[1][0]`;
    its parent node; its name there). Interpolations are not resolved, nor looked into."""
    names = range(len(node)) if isinstance(node, ListConfig) else list(node.keys())
    for name in names:
        if OmegaConf.is_missing(node, name):
            continue
        where = f"{key}[{name}]" if isinstance(node, ListConfig) else _join(key, str(name))
        yield where, node, name
        if not OmegaConf.is_interpolation(node, name):
            child = node[name]
            if isinstance(child, DictConfig | ListConfig):
                yield from _entries(child, where)


def _misplaced_value(base: DictConfig, node: DictConfig, key: str = "") -> str | None:
    """The full key of the first value in `node` that is not a mapping where `base` has a
    section (`lidar: 3`)."""
    for name in node:
        if name not in base or not isinstance(base[name], DictConfig):
            continue
        where = _join(key, str(name))
        value = node[name]
        if not isinstance(value, DictConfig) and value is not None:
            return where
        if isinstance(value, DictConfig):
            inner = _misplaced_value(base[name], value, where)
            if inner is not None:
                return inner
    return None


def _join(key: str, name: str) -> str:
    return f"{key}.{name}" if key and name else key or name
