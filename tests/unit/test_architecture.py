"""The package's structure: the import contracts of pyproject.toml hold, files stay short, and
the commands that only read the store load only what they use."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
PACKAGE = ROOT / "src" / "svae_lab"


def test_the_import_contracts_hold() -> None:
    """`lint-imports` on this checkout's package: the layers, no cycles, and what the robot
    runtime, the report and the exported networks must not import (`[tool.importlinter]`)."""
    src = os.pathsep.join(filter(None, [str(ROOT / "src"), os.environ.get("PYTHONPATH")]))
    command = [
        Path(sys.executable).with_name("lint-imports"),
        "--no-cache",
        "--config",
        "pyproject.toml",
    ]
    env = {**os.environ, "PYTHONPATH": src}
    out = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]


def test_no_file_is_over_300_lines() -> None:
    lengths = {path: len(path.read_text().splitlines()) for path in sorted(PACKAGE.rglob("*.py"))}
    over = [f"{path.relative_to(PACKAGE)}: {n}" for path, n in lengths.items() if n > 300]
    assert not over, f"files over 300 lines; split them by idea: {over}"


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
