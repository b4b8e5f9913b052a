"""Loading validated configs, and the error that names the file and key of a bad one.

    from svae_lab.core.config import ConfigError, load_config
    sim = load_config(SimulatorConfig, "tiny", "simulator", folder="simulate")  # conf/simulate/

Each schema is a dataclass defined beside the code it configures (`RobotConfig` in
`svae_lab.core.robot`, `SimulatorConfig` in `svae_lab.simulate.simulator_config`, …) and registered
with Hydra's config store by the training side, so a wrong key or type fails when Hydra composes the
config, with the key in the message (`data.batch_size`, `robot.lidar.n_beams`, …). `load_config`
reads a config file with plain YAML and checks its keys and types against the schema itself, as
OmegaConf would (a wrong key, a value that is not of the field's type; dicts merge onto their
defaults, lists replace them), so that what runs on the robot (the ROS node reading its robot's
topics) needs neither Hydra nor OmegaConf; a Hydra node given to it is unwrapped with OmegaConf. No
float may be `nan` or `inf`; values are checked further where they are used (the schemas'
`__post_init__`). Such a file holds plain values: a `${…}` interpolation, which only Hydra
resolves, is refused with its key; a file that is not UTF-8 is refused with its line.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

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
        path = Path(source)
        folder = folder or group
        if not path.suffix:
            path = CONF_DIR / folder / f"{source}.yaml"
        if not path.is_file():
            known = sorted(p.stem for p in (CONF_DIR / folder).glob("*.yaml"))
            raise ConfigError(f"{path}: no such {group} config (known: {known})")
        origin = str(path)
        try:
            source = yaml.safe_load(read_text_file(path, ConfigError, "")) or {}
        except yaml.YAMLError as error:
            raise ConfigError(f"{path}: not readable as YAML ({error})") from None
        if isinstance(source, dict):
            source.pop("defaults", None)  # the Hydra schema line; the schema is applied here
        interpolated = _interpolation(source, "")
        if interpolated is not None:
            raise ConfigError(
                f"{path}: {group}.{interpolated or '?'}: '${{…}}' interpolation is Hydra's and is "
                "not resolved in a file read without it; write the value itself"
            )
    elif "omegaconf" in sys.modules:  # a Hydra node exists only where OmegaConf is loaded
        from omegaconf import DictConfig, OmegaConf

        if isinstance(source, DictConfig):
            source = OmegaConf.to_container(source, resolve=True)
    try:
        config = _build(schema, source, "", None)
    except _KeyProblem as problem:
        raise ConfigError(f"{origin}: {group}.{problem.key}: {problem.reason}") from None
    except ConfigError as error:
        raise ConfigError(f"{origin}: {error}") from None
    assert isinstance(config, schema)
    return config


class _KeyProblem(Exception):
    def __init__(self, key: str, reason: str) -> None:
        super().__init__(key, reason)
        self.key, self.reason = key or "?", reason


def _build(kind: Any, value: Any, key: str, default: Any) -> Any:
    """`value` as the type `kind` (a schema's field type), merged onto `default` where it is a
    dataclass or a dict; `key` is its dotted path for the error."""
    if dataclasses.is_dataclass(kind):
        return _build_dataclass(kind, value, key, default)
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        # an Optional section (`encoders: EncoderConfig | None`) is built as its type
        return _build(next(arg for arg in args if arg is not type(None)), value, key, default)
    if value is None and kind is not Any:
        raise _KeyProblem(key, f"field '{key}' is not Optional")
    if origin is dict or kind is dict:
        if not isinstance(value, Mapping):
            raise _KeyProblem(key, f"Cannot assign {type(value).__name__} to {_name(kind)}")
        item = args[1] if args else Any
        merged = dict(default or {})
        for name, entry in value.items():
            merged[name] = _build(item, entry, f"{key}.{name}", merged.get(name))
        return merged
    if origin is list or kind is list:
        if not isinstance(value, list | tuple):
            raise _KeyProblem(key, f"Invalid value assigned: {_name(type(value))} is not a list")
        item = args[0] if args else Any
        return [_build(item, entry, f"{key}[{i}]", None) for i, entry in enumerate(value)]
    if kind in (int, float, bool, str):
        return _scalar(kind, value, key)
    return value  # Any


def _build_dataclass(schema: Any, value: Any, key: str, default: Any) -> Any:
    if isinstance(value, schema):
        return value
    if not isinstance(value, Mapping):
        raise _KeyProblem(key, f"Merge error: {_name(type(value))} is not a {schema.__name__}")
    known = {f.name: f for f in dataclasses.fields(schema) if f.init}
    for name in value:
        if name not in known:
            raise _KeyProblem(_join(key, str(name)), f"Key '{name}' not in '{schema.__name__}'")
    hints = typing.get_type_hints(schema)
    values = {}
    for name, field in known.items():
        if default is not None:  # merging onto an instance: a dict's default entry
            values[name] = getattr(default, name)
        elif field.default is not dataclasses.MISSING:
            values[name] = field.default
        elif field.default_factory is not dataclasses.MISSING:
            values[name] = field.default_factory()
        if name in value:
            values[name] = _build(hints[name], value[name], _join(key, name), values.get(name))
    return schema(**values)


def _scalar(kind: type, value: Any, key: str) -> Any:
    """A YAML scalar as `kind`, converted as OmegaConf converts it (`"5"` → 5, 1 → 1.0)."""
    if kind is str and not isinstance(value, Mapping | list | tuple):
        return str(value)
    if kind is bool and isinstance(value, bool):
        return value
    if kind in (int, float) and not isinstance(value, bool | Mapping | list | tuple):
        if kind is float or not isinstance(value, float):
            try:
                number = kind(value)
            except (TypeError, ValueError):
                pass
            else:
                if not math.isfinite(number):  # no key of any schema can be nan or inf
                    raise _KeyProblem(key, f"{value}, expected a finite number")
                return number
    names = {int: "Integer", float: "Float", bool: "Boolean", str: "String"}
    raise _KeyProblem(
        key,
        f"Value '{value}' of type '{type(value).__name__}' could not be converted to {names[kind]}",
    )


def _interpolation(value: Any, key: str) -> str | None:
    """The dotted key of the first string holding a `${…}` interpolation in `value`, or None."""
    if isinstance(value, str):
        return key if "${" in value else None
    if not isinstance(value, Mapping | list):
        return None
    entries = value.items() if isinstance(value, Mapping) else enumerate(value)
    for name, entry in entries:
        where = f"{key}[{name}]" if isinstance(value, list) else _join(key, str(name))
        found = _interpolation(entry, where)
        if found is not None:
            return found
    return None


def _join(key: str, name: str) -> str:
    return f"{key}.{name}" if key else name


def _name(kind: Any) -> str:
    return getattr(kind, "__name__", None) or str(kind)
