"""The package as a user installs it: a wheel in a clean venv trains and reports from elsewhere.

The wheel is built from a copy of the sources (`pip wheel --no-deps`, no network) and installed
into a fresh venv that sees the dependencies of the dev venv through a `.pth` file, never its
sources; the commands run in an empty directory, with the default store and dataset cache.
"""

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from svae_lab.core.paths import PROJECT_DIR

OFFLINE = ["--no-index", "--no-deps", "--disable-pip-version-check", "--quiet"]


def run(command: list, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    done = subprocess.run(
        [str(part) for part in command], cwd=cwd, env=env, capture_output=True, text=True,
        timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, f"{command}:\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A venv holding only the built wheel, plus a directory with nothing of the project."""
    root = tmp_path_factory.mktemp("wheel")
    source = root / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(PROJECT_DIR / name, source / name)
    shutil.copytree(
        PROJECT_DIR / "src",
        source / "src",
        ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "*.so"),
    )
    env = {key: value for key, value in os.environ.items()
           if key not in ("PYTHONPATH", "MLFLOW_TRACKING_URI", "SVAE_LAB_CACHE")}  # fmt: skip
    pip = [sys.executable, "-m", "pip"]
    run([*pip, "wheel", *OFFLINE, "--no-build-isolation", "-w", root / "dist", source], root, env)
    (wheel,) = (root / "dist").glob("svae_lab-*.whl")
    venv = root / "venv"
    run([sys.executable, "-m", "venv", "--without-pip", venv], root, env)
    python = venv / "bin" / "python"
    run([*pip, "--python", python, "install", *OFFLINE, wheel], root, env)
    site = run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
               root, env).stdout.strip()  # fmt: skip
    # After the venv's own site-packages on the path: the dependencies, not the dev sources
    # (a directory a .pth names does not have its own .pth files, the editable hook, read).
    (Path(site) / "dev_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    work = root / "elsewhere"
    work.mkdir()
    return {"python": python, "work": work, "env": env, "site": Path(site)}


@pytest.mark.slow
def test_the_installed_wheel_trains_one_epoch_and_reports_from_another_directory(installed):
    python, work, env = installed["python"], installed["work"], installed["env"]
    where = run([python, "-c", "import svae_lab.core.paths as p; print(p.CONF_DIR, p.PROJECT_DIR)"],
                work, env).stdout.split()  # fmt: skip
    assert where == [str(installed["site"] / "svae_lab" / "conf"), str(work)]
    run(
        [python, "-m", "svae_lab.train", "-m", "model=mlp", "seed=0", "data.simulator=tiny",
         "trainer.max_epochs=1", "trainer.limit_train_batches=2",
         "trainer.enable_progress_bar=false", "tracking.log_artifacts=false",
         "hydra.launcher.n_jobs=1"],
        work, env,
    )  # fmt: skip
    assert (work / "mlruns" / "mlflow.db").is_file()  # the default store, in this directory
    assert len(list((work / ".cache" / "datasets").iterdir())) == 1  # the tiny benchmark
    run([python, "-m", "svae_lab.report", "--latest", "--name", "wheel", "--no-log"], work, env)
    report = (work / "reports" / "wheel" / "report.md").read_text()
    assert "| runs | 1 (1 FINISHED); 1 counted |" in report
    assert "\n| mlp | " in report  # Table 1's row of the one method
    header, *rows = (work / "reports" / "wheel" / "runs.csv").read_text().splitlines()
    assert header.startswith("row,seed,status,counted,")
    assert [row.split(",")[:4] for row in rows] == [["mlp", "0", "FINISHED", "True"]]
