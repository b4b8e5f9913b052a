"""The package's structure: data flows one way and no module imports itself back."""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).parents[1] / "src" / "svae_lab"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}


def imported(path: Path) -> set[str]:
    """The svae_lab modules `path` imports at run time (anywhere in it, also inside functions;
    not under `if TYPE_CHECKING:`). Importing `a.b.c` runs the packages `a` and `a.b` too; those
    that contain `path` itself are left out, as Python has run them before `path`."""
    tree = ast.parse(path.read_text())
    typing_only = {
        id(node)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and getattr(block.test, "id", None) == "TYPE_CHECKING"
        for statement in block.body
        for node in ast.walk(statement)
    }
    names = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names |= {f"{node.module}.{alias.name}" for alias in node.names}
    own = module_name(path).split(".")
    ancestors = {".".join(own[:i]) for i in range(1, len(own) + 1)}
    found = set()
    for name in names:
        parts = name.split(".")
        found |= {".".join(parts[:i]) for i in range(1, len(parts) + 1)} & MODULES.keys()
    return found - ancestors


GRAPH = {name: imported(path) for name, path in MODULES.items()}


def reachable(start: str) -> set[str]:
    seen, todo = set(), list(GRAPH[start])
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(GRAPH[name])
    return seen


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_imports_one_that_imports_it_back(module: str) -> None:
    back = sorted(other for other in GRAPH[module] if module in reachable(other))
    assert not back, f"{module} imports {back}, which import {module} back"


def test_the_data_package_never_imports_the_simulator() -> None:
    for name in MODULES:
        if name.startswith("svae_lab.data"):
            simulator = sorted(m for m in reachable(name) if m.startswith("svae_lab.simulate"))
            assert not simulator, f"{name} reaches {simulator}"


def test_networks_are_plain_torch() -> None:
    """What is exported imports neither Lightning nor the training code."""
    for name, path in MODULES.items():
        if name.endswith(".torch_model") or name == "svae_lab.models.networks":
            text = path.read_text()
            assert "lightning" not in text.lower().replace("lightning_model", ""), name
            assert not any(m.endswith("lightning_model") for m in reachable(name)), name


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_file_is_over_300_lines(module: str) -> None:
    n_lines = len(MODULES[module].read_text().splitlines())
    assert n_lines <= 300, f"{MODULES[module].name}: {n_lines} lines; split it by idea"


STORE_READERS = {
    "svae_lab.report.__main__": ("lightning", "torch", "sklearn"),
    "svae_lab.export": ("lightning",),  # it exports torch networks
}
"""`python -m svae_lab.report` and `python -m svae_lab.export` (without --verify) read runs from
MLflow and never train: what each must not load, seconds of every such command's start."""

# Each imported in turn in a fresh interpreter, as the command is; prints, after each, the
# top-level packages loaded so far (`lightning` is the package itself: lightning_utilities,
# torchmetrics', is small).
IMPORT_IN_TURN = """
import importlib, json, sys
loaded = {}
for module in sys.argv[1:]:
    importlib.import_module(module)
    loaded[module] = sorted({m.split(".")[0] for m in sys.modules})
print(json.dumps(loaded))
"""


@pytest.mark.slow
def test_commands_that_only_read_the_store_leave_out_what_they_do_not_use() -> None:
    """The imports must succeed for the test to pass."""
    out = subprocess.run(
        [sys.executable, "-c", IMPORT_IN_TURN, *STORE_READERS],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    loaded = json.loads(out.stdout)
    assert list(loaded) == list(STORE_READERS)
    for module, packages in loaded.items():
        assert "mlflow" in packages, module  # it did import what it reads the store with
        unwanted = sorted(set(STORE_READERS[module]) & set(packages))
        assert not unwanted, f"after importing {module}: {unwanted}"
