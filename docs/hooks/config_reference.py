"""The configuration reference page, generated from the structured configs and the YAML of
the package's config tree (`src/svae_lab/conf/`, `svae_lab.core.paths.CONF_DIR`).

    python docs/hooks/config_reference.py > /tmp/configuration.md   # the page on its own
    mkdocs build                                                    # the hook adds it to the site

Every group of the tree is listed with its options. A group whose files name a schema (the Hydra
config store's `base_<group>` nodes, or the loader's dataclass for `simulate/`) gets the
schema's table: every key with its type, default and meaning, the meaning taken from the comment
beside the field in the dataclass's source. Each option file then gets a table of the values it
sets, with the comment beside the key in the YAML. Model configs take their types from the
`_target_` class's signature. Nothing here is typed by hand, so the page cannot drift from code.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import re
import types
import typing
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[2]
PAGE = "reference/configuration.md"

# Schemas the config loader applies without Hydra's store (svae_lab.core.config.load_config).
LOADER_SCHEMAS = {"simulate": "svae_lab.simulate.simulator_config:SimulatorConfig"}
# Nodes inside an option whose type is a dataclass of their own.
NODE_SCHEMAS = {"model.loss": "svae_lab.models.losses:LossConfig"}
# Modules whose import registers the Hydra config store's schemas.
REGISTERING = ("svae_lab.data.datamodule", "svae_lab.tracking.store")
# Groups whose keys are the arguments of a class the code builds from them.
GROUP_TARGETS = {"trainer": "lightning.Trainer"}


def conf_dir() -> Path:
    from svae_lab.core.paths import CONF_DIR

    return Path(CONF_DIR)


def _load(spec: str) -> Any:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


# --- comments -----------------------------------------------------------------------------


def yaml_comments(path: Path) -> tuple[str, dict[str, str]]:
    """The file's leading comment and, per dotted key, the comment beside it or just above it
    (continuation comment lines indented under a trailing comment join it)."""
    lines = path.read_text().splitlines()
    header, i = [], 0
    while i < len(lines) and lines[i].startswith("#"):
        if lines[i].strip() != "# @package _global_":
            header.append(lines[i].lstrip("# ").rstrip())
        i += 1
    comments: dict[str, str] = {}
    stack: list[tuple[int, str]] = []
    above: list[str] = []
    last_key: str | None = None
    last_column: int | None = None
    for line in lines[i:]:
        stripped = line.strip()
        if not stripped:
            above, last_key = [], None
            continue
        if stripped.startswith("#"):
            column = len(line) - len(line.lstrip())
            if last_key is not None and last_column is not None and column >= last_column:
                comments[last_key] += " " + stripped.lstrip("# ")
            else:
                above.append(stripped.lstrip("# "))
                last_key = None
            continue
        match = re.match(r"^( *)([A-Za-z_][\w./-]*|- [\w./-]+):(.*)$", line)
        if not match:
            above, last_key = [], None
            continue
        indent, key, rest = len(match.group(1)), match.group(2), match.group(3)
        while stack and stack[-1][0] >= indent:
            stack.pop()
        dotted = ".".join([k for _, k in stack] + [key])
        value, _, trailing = _split_comment(rest)
        text = " ".join(above + ([trailing] if trailing else []))
        if text:
            comments[dotted] = text
        last_key = dotted if trailing else None
        last_column = line.index("#", len(line) - len(rest)) if trailing else None
        above = []
        if not value.strip():
            stack.append((indent, key))
    return " ".join(header), comments


def _split_comment(rest: str) -> tuple[str, str, str]:
    """`value  # comment` → (value, '#', comment), leaving a `#` inside quotes alone."""
    quote = None
    for i, char in enumerate(rest):
        if char in "'\"" and quote in (None, char):
            quote = None if quote == char else char
        elif char == "#" and quote is None and (i == 0 or rest[i - 1] in " \t"):
            return rest[:i], "#", rest[i + 1 :].strip()
    return rest, "", ""


def source_comments(schema: type) -> dict[str, str]:
    """Per field of a dataclass, the comment beside it or the comment lines just above it in
    its source; the Attributes section of its docstring where the source has none."""
    found: dict[str, str] = {}
    doc = inspect.getdoc(schema) or ""
    if "Attributes:" in doc:
        block = doc.split("Attributes:", 1)[1]
        for match in re.finditer(r"^\s+(\w+): (.+(?:\n\s{8,}.+)*)", block, re.M):
            found[match.group(1)] = " ".join(match.group(2).split())
    try:
        source = inspect.getsource(schema)
    except (OSError, TypeError):
        return found
    above: list[str] = []
    for line in source.splitlines()[1:]:
        stripped = line.strip()
        if stripped.startswith("#"):
            above.append(stripped.lstrip("# "))
            continue
        match = re.match(r"^\s+(\w+): [^=]+(?:=.*?)?(?:\s+#\s*(.*))?$", line)
        if match and not stripped.startswith(("def ", "return", "@")):
            text = " ".join(above + ([match.group(2)] if match.group(2) else []))
            if text:
                found[match.group(1)] = text
        above = []
    return found


# --- schemas ------------------------------------------------------------------------------


def type_name(kind: Any) -> str:
    if kind is type(None):
        return "None"
    if isinstance(kind, type) and not typing.get_args(kind):
        return kind.__name__
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin in (typing.Union, types.UnionType):
        return " | ".join(type_name(arg) for arg in args)
    if origin is not None:
        return f"{getattr(origin, '__name__', str(origin))}[{', '.join(map(type_name, args))}]"
    return str(kind).replace("typing.", "")


def _node_schema(kind: Any) -> type | None:
    """The dataclass a field holds: `X` or `X | None` (a section that may be left out)."""
    if dataclasses.is_dataclass(kind):
        return kind
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        nodes = [arg for arg in typing.get_args(kind) if dataclasses.is_dataclass(arg)]
        if len(nodes) == 1 and type(None) in typing.get_args(kind):
            return nodes[0]
    return None


def schema_rows(schema: type, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """(key, type, default, meaning) for every field, nested dataclasses flattened."""
    if not dataclasses.is_dataclass(schema):
        return []
    hints = typing.get_type_hints(schema)
    comments = {}
    for klass in reversed(schema.__mro__):
        if dataclasses.is_dataclass(klass):
            comments |= source_comments(klass)
    rows = []
    for field in dataclasses.fields(schema):
        kind = hints[field.name]
        key = f"{prefix}{field.name}"
        if field.default is not dataclasses.MISSING:
            default = field.default
        elif field.default_factory is not dataclasses.MISSING:
            default = field.default_factory()
        else:
            default = "(required)"
        node = _node_schema(kind)
        if node is not None:
            meaning = comments.get(field.name) or (inspect.getdoc(node) or "").split("\n")[0]
            rows.append((key, type_name(kind), "", meaning))
            rows += schema_rows(node, prefix=f"{key}.")
            continue
        rows.append((key, type_name(kind), _value(default), comments.get(field.name, "")))
    return rows


def store_schema(group: str, name: str) -> type | None:
    """The dataclass of the Hydra config store's node `group/name`, or None."""
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    for module in REGISTERING:
        importlib.import_module(module)
    repo = ConfigStore.instance().repo
    for part in group.split("/"):
        repo = repo.get(part, {})
    node = repo.get(f"{name}.yaml")
    if node is None:
        return None
    kind = OmegaConf.get_type(node.node)
    return kind if dataclasses.is_dataclass(kind) else None


def group_schema(group: str, files: list[Path]) -> type | None:
    if group in LOADER_SCHEMAS:
        return _load(LOADER_SCHEMAS[group])
    for path in files:
        data = yaml.safe_load(path.read_text()) or {}
        for entry in data.get("defaults", []) if isinstance(data, dict) else []:
            if isinstance(entry, str) and entry.startswith("base_"):
                return store_schema(group, entry)
    return None


def schema_name(schema: type) -> str:
    """`module.Name`; a class made by `make_dataclass` is named after the module that holds it."""
    module = schema.__module__
    if module == "types":
        module = next(
            (m for m in REGISTERING if getattr(importlib.import_module(m), schema.__name__, None)),
            module,
        )
    return f"{module}.{schema.__qualname__}"


def target_types(data: dict, target: str | None = None) -> tuple[dict[str, str], dict[str, str]]:
    """Types and docstring meanings of the `_target_` class's constructor arguments."""
    target = target or (data.get("_target_") if isinstance(data, dict) else None)
    if not target:
        return {}, {}
    module, _, name = target.rpartition(".")
    try:
        klass = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        return {}, {}
    try:
        hints = typing.get_type_hints(klass.__init__)
    except Exception:  # a hint that names what only a type checker imports
        hints = {}
    kinds = {key: type_name(kind) for key, kind in hints.items() if key != "return"}
    doc = inspect.getdoc(klass.__init__) or inspect.getdoc(klass) or ""
    meanings = {}
    if "Args:" in doc:
        block = doc.split("Args:", 1)[1].split("\n\n", 1)[0]
        for match in re.finditer(r"^\s*(\w+)(?: \([^)]*\))?: (.+(?:\n\s{6,}.+)*)", block, re.M):
            meanings[match.group(1)] = " ".join(match.group(2).split())
    return kinds, meanings


# --- the page -----------------------------------------------------------------------------


def flatten(data: Any, prefix: str = "") -> list[tuple[str, Any]]:
    if isinstance(data, dict) and data:
        out = []
        for key, value in data.items():
            out += flatten(value, f"{prefix}{key}.")
        return out
    return [(prefix.rstrip("."), data)]


def _value(value: Any) -> str:
    if value is None:
        return "`null`"
    if value == "":
        return ""
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
    text = text.removesuffix("\n...").removesuffix("...").strip()
    return f"`{text}`".replace("|", "\\|")


def _cell(text: str) -> str:
    return _prose(text).replace("|", "\\|")


def _prose(text: str) -> str:
    """A comment as Markdown text: one line, and `[...]` not read as a link."""
    text = " ".join(str(text).split())
    if text.startswith("`"):
        return text
    return text.replace("[", "\\[").replace("]", "\\]")


def table(header: tuple[str, ...], rows: list[tuple]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return lines + [""]


def option_rows(path: Path, group: str, schema: type | None) -> list[tuple[str, str, str, str]]:
    data = yaml.safe_load(path.read_text()) or {}
    _, comments = yaml_comments(path)
    kinds, meanings = target_types(data, GROUP_TARGETS.get(group))
    known = {key: (kind, meaning) for key, kind, _, meaning in schema_rows(schema or object)}
    for node, spec in NODE_SCHEMAS.items():
        node_group, _, node_key = node.partition(".")
        if node_group == group and isinstance(data, dict) and node_key in data:
            for key, kind, _, meaning in schema_rows(_load(spec), prefix=f"{node_key}."):
                known[key] = (kind, meaning)
    rows = []
    for key, value in flatten({k: v for k, v in data.items() if k != "defaults"}):
        schema_kind, schema_meaning = known.get(key, ("", ""))
        top = key.split(".")[0]
        kind = schema_kind or kinds.get(top, "") if "." not in key else schema_kind
        meaning = comments.get(key) or schema_meaning or meanings.get(key, "")
        rows.append((f"`{key}`", kind and f"`{kind}`", _value(value), meaning))
    return rows


_UNSET = object()


def _option_values(path: Path) -> dict:
    data = yaml.safe_load(path.read_text()) if path.is_file() else None
    return {k: v for k, v in data.items() if k != "defaults"} if isinstance(data, dict) else {}


def _shown(path: Path, root: Path) -> str:
    """A config file's path as a user of a checkout finds it: `src/svae_lab/conf/…`."""
    return f"src/svae_lab/conf/{path.relative_to(root).as_posix()}"


def default_option(group: str, root: Path) -> str | None:
    """The option of `group` that train.yaml's defaults list chooses, or None."""
    data = yaml.safe_load((root / "train.yaml").read_text()) or {}
    for entry in data.get("defaults", []):
        if isinstance(entry, dict) and isinstance(entry.get(group), str):
            return entry[group]
    return None


def _run_default(schema_default: str, run_value: Any) -> str:
    """The default a run gets; the schema's beside it where the default option sets another."""
    if run_value is _UNSET or _value(run_value) == schema_default:
        return schema_default
    return f"{_value(run_value)} (schema: {schema_default or 'none'})"


def group_section(folder: Path, root: Path) -> list[str]:
    group = folder.relative_to(root).as_posix()
    files = sorted(folder.glob("*.yaml"))
    schema = group_schema(group, files)
    lines = [f"## `{group}`", ""]
    options = []
    for path in files:
        header, _ = yaml_comments(path)
        options.append((f"`{group}={path.stem}`", header))
    lines += table(("option", "what it is"), options)
    if schema is not None:
        where = f"`{schema_name(schema)}`"
        from_yaml: dict[str, str] = {}
        for path in files:
            from_yaml = yaml_comments(path)[1] | from_yaml
        lines += [
            f"### Schema {where}",
            "",
            "Every key a file of this group may set; a key not listed, or a value of another "
            "type, fails when the config is composed, naming the key.",
            "",
        ]
        chosen = default_option(group, root)
        run_values = dict(flatten(_option_values(folder / f"{chosen}.yaml"))) if chosen else {}
        if run_values:
            lines[-2] += (
                f" The default is what a run gets: the value `{group}={chosen}` sets, beside the "
                "schema's own where they differ."
            )
        rows = [
            (
                f"`{k}`",
                f"`{t}`",
                _run_default(d, run_values.get(k, _UNSET)),
                m or from_yaml.get(k, ""),
            )
            for k, t, d, m in schema_rows(schema)
        ]
        lines += table(("key", "type", "default", "meaning"), rows)
    for path in files:
        lines += [f"### `{_shown(path, root)}`", ""]
        rows = option_rows(path, group, schema)
        lines += table(("key", "type", "value", "meaning"), rows) if rows else ["(no keys)", ""]
    return lines


def primary_section(path: Path, root: Path) -> list[str]:
    header, comments = yaml_comments(path)
    data = yaml.safe_load(path.read_text()) or {}
    lines = [f"## `{_shown(path, root)}`", "", _prose(header), ""]
    defaults = [
        entry
        for entry in data.get("defaults", [])
        if isinstance(entry, dict) and not any(str(k).startswith("override") for k in entry)
    ]
    if defaults:
        rows = [(f"`{k}`", _value(v), f"[`{k}`](#{k})") for d in defaults for k, v in d.items()]
        lines += ["Config groups and their default option:", ""]
        lines += table(("group", "default", "meaning"), rows)
    body = {k: v for k, v in data.items() if k not in ("defaults", "hydra")}
    rows = [(f"`{k}`", _value(v), comments.get(k, "")) for k, v in flatten(body)]
    lines += table(("key", "default", "meaning"), rows)
    return lines


def render() -> str:
    root = conf_dir()
    lines = [
        "# Configuration reference",
        "",
        "Generated from the structured configs and the YAML under `src/svae_lab/conf/` when the "
        "site is "
        "built (`docs/hooks/config_reference.py`); do not edit. Override any key on the "
        "command line (`python -m svae_lab.train data.batch_size=128`), choose an option of a "
        "group with `group=option` (`model=mlp`, `robot=orchard_scout`).",
        "",
    ]
    for path in sorted(root.glob("*.yaml")):
        lines += primary_section(path, root)
    folders = sorted({p.parent for p in root.rglob("*.yaml") if p.parent != root})
    for folder in folders:
        lines += group_section(folder, root)
    return "\n".join(lines) + "\n"


def on_files(files, config):  # noqa: ANN001, ANN201 (mkdocs hook)
    from mkdocs.structure.files import File

    files.append(File.generated(config, PAGE, content=render()))
    return files


if __name__ == "__main__":
    print(render(), end="")
