"""What the robot needs: the deploy runtime and `svae_lab.predict` on a dataset run
with numpy, ONNX Runtime and pydantic (and pyarrow for Parquet), and the ROS node with numpy,
ONNX Runtime, pydantic and OmegaConf (its robot config), never importing the training stack."""

import json
import os
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from bundle_factory import make_toy_bundle
from svae_lab.core.paths import PROJECT_DIR
from svae_lab.core.robot import load_robot

TRAINING_STACK = ("torch", "lightning", "mlflow", "hydra", "onnx")
"""Top-level packages the runtime must not load (`onnx`: the exporter's, not ONNX Runtime;
OmegaConf, which reads a robot config, is no part of it)."""
BUNDLE_FORBIDDEN = (*TRAINING_STACK, "omegaconf")
"""Running a bundle (the Detector, predict on a dataset) reads no robot config either."""
NODE_FORBIDDEN = (*TRAINING_STACK, "pyarrow", "tqdm")
"""The ROS node reads no Parquet and shows no progress bar either."""

# Run in a fresh interpreter: the test process has imported torch itself. Prints the training
# packages it loaded, and what it computed, so a runtime that skips the work cannot pass.
STREAM = """
import json, sys
import numpy as np
import svae_lab.deploy
imported = [name for name in {stack} if name in sys.modules]
from svae_lab.deploy import Detector
detector = Detector(sys.argv[1])
outs = [detector.step(np.full(detector.n_beams, 0.3 + 0.1 * i), 0.3, 0.3, t=0.2 * i)
        for i in range(5)]
print(json.dumps({{"after_import": imported,
                   "after_steps": [name for name in {stack} if name in sys.modules],
                   "probs_sum": [float(out.probs.sum()) for out in outs]}}))
"""
PREDICT = """
import json, sys
from pathlib import Path
from svae_lab.predict import predict
summary = predict(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]), 1, False)
print(json.dumps({{"imported": [name for name in {stack} if name in sys.modules],
                   "n_steps": summary["raw"]["n_steps"]}}))
"""


# What `python -m svae_lab.ros` does up to `rospy.spin()`, without a master: the node module,
# its robot config from the parameters (its YAML file, the `ros.*` overrides), scans through the
# node's stream; and a bad robot file refused naming the file and key, also without Hydra.
NODE = """
import json, sys
import numpy as np
import svae_lab.ros.node as node
imported = [name for name in {stack} if name in sys.modules]
from svae_lab.core.config_error import ConfigError
from svae_lab.deploy import Detector
from svae_lab.ros.stream import ScanStream

class Parameters:  # the parameter server, as the node asks it (rospy.get_param, has_param)
    def __init__(self, values):
        self.values = values
    def get_param(self, name, default=None):
        return self.values.get(name, default)
    def has_param(self, name):
        return name in self.values

detector = Detector(sys.argv[1])
robot = node.robot_from_parameters(Parameters({{"~scan_topic": "/front/scan"}}), detector)
stream = ScanStream(detector, robot)
stream.on_wheel(0, 1.0, 1.0)
lidar = robot.lidar
angle_min, step = np.deg2rad(lidar.angle_min_deg), np.deg2rad(lidar.angle_increment_deg)
outs = [stream.on_scan(i * 200_000_000, np.full(lidar.n_beams, 0.3 + 0.1 * i), angle_min, step,
                       0.05, lidar.range_max_m) for i in range(5)]
try:
    node.robot_from_parameters(Parameters({{"~robot": sys.argv[2]}}), detector)
    refused = None
except ConfigError as error:
    refused = str(error)
print(json.dumps({{"after_import": imported,
                   "after_steps": [name for name in {stack} if name in sys.modules],
                   "scan_topic": robot.ros.scan_topic, "refused": refused,
                   "probs_sum": [float(out.output.probs.sum()) for out in outs]}}))
"""


LOADED = "\nprint(json.dumps(sorted({name.partition('.')[0] for name in sys.modules})))\n"
"""Appended to each script: every top-level module it ended up with."""
ONLY_INSTALLED = """
import json, os, sys
class NotInstalled:  # what a runtime-only install lacks cannot be imported
    absent = set(json.loads(os.environ["SVAE_LAB_NOT_INSTALLED"]))
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in self.absent:
            raise ModuleNotFoundError(f"No module named {{name!r}} (not in the base install)")
sys.meta_path.insert(0, NotInstalled())
"""
"""Prepended to a script to run it as on a robot with only the base install: the packages the
dev environment has beyond it fail to import, as they would there."""


def run_fresh(
    script: str, *args: str, stack: tuple[str, ...] = TRAINING_STACK, absent: set[str] = frozenset()
) -> dict:
    prelude = ONLY_INSTALLED if absent else ""
    command = [sys.executable, "-c", (prelude + script).format(stack=stack) + LOADED, *args]
    env = dict(os.environ, SVAE_LAB_NOT_INSTALLED=json.dumps(sorted(absent)))
    done = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    *_, result, loaded = done.stdout.strip().splitlines()
    return json.loads(result) | {"modules": json.loads(loaded)}


@pytest.fixture(scope="module")
def toy_bundle(tmp_path_factory):
    path = tmp_path_factory.mktemp("bundle") / "toy"
    make_toy_bundle(path, load_robot("terrasentia"))
    return path


def predict_args(toy_bundle, tiny_dataset, tmp_path_factory) -> list[str]:
    return [
        str(toy_bundle),
        str(tiny_dataset),
        str(tmp_path_factory.mktemp("predict") / "p.parquet"),
    ]


def node_args(toy_bundle, tmp_path_factory) -> list[str]:
    bad = tmp_path_factory.mktemp("robot") / "bad_robot.yaml"
    bad.write_text("name: terrasentia\nlidar:\n  n_beams: many\n")
    return [str(toy_bundle), str(bad)]


@pytest.fixture(scope="module")
def stream_run(toy_bundle):
    return run_fresh(STREAM, str(toy_bundle), stack=BUNDLE_FORBIDDEN)


@pytest.fixture(scope="module")
def predict_run(toy_bundle, tiny_dataset, tmp_path_factory):
    args = predict_args(toy_bundle, tiny_dataset, tmp_path_factory)
    return run_fresh(PREDICT, *args, stack=BUNDLE_FORBIDDEN) | {"out": args[-1]}


@pytest.fixture(scope="module")
def node_run(toy_bundle, tmp_path_factory):
    args = node_args(toy_bundle, tmp_path_factory)
    return run_fresh(NODE, *args, stack=NODE_FORBIDDEN) | {"bad": args[-1]}


def test_detector_runs_without_the_training_stack(stream_run):
    assert stream_run["after_import"] == []
    assert stream_run["after_steps"] == []
    assert stream_run["probs_sum"] == pytest.approx([1.0] * 5, abs=1e-5)


def test_predict_on_a_dataset_runs_without_the_training_stack(predict_run):
    assert predict_run["imported"] == []
    assert predict_run["n_steps"] > 0
    assert Path(predict_run["out"]).is_file()


def test_ros_node_builds_and_scores_without_the_training_stack(node_run):
    assert node_run["after_import"] == []
    assert node_run["after_steps"] == []
    assert node_run["scan_topic"] == "/front/scan"  # the parameter overrides the robot config
    assert node_run["probs_sum"] == pytest.approx([1.0] * 5, abs=1e-5)
    assert node_run["refused"].startswith(f"{node_run['bad']}: robot.lidar.n_beams: Value 'many'")


def runtime_distributions() -> set[str]:
    """What `pip install svae_lab` (no extra) installs: pyproject's `dependencies` and, as the
    installed distributions declare them, their own requirements, recursively."""
    project = tomllib.loads((PROJECT_DIR / "pyproject.toml").read_text())["project"]
    todo = [(Requirement(line), "") for line in project["dependencies"]]
    found: set[str] = set()
    while todo:
        requirement, extra = todo.pop()
        if requirement.marker and not requirement.marker.evaluate({"extra": extra}):
            continue
        name = canonicalize_name(requirement.name)
        if name in found:
            continue
        found.add(name)
        for line in metadata.requires(name) or []:
            todo += [(Requirement(line), e) for e in ("", *requirement.extras)]
    return found


def test_the_runtime_runs_on_the_base_install_alone(toy_bundle, tiny_dataset, tmp_path_factory):
    """The Detector, predict and the node run with only what pyproject's `dependencies` install
    importable (what else the dev environment has fails to import, as on a robot), and the base
    install brings none of the training stack: the `train` extra cannot rot."""
    runtime = runtime_distributions()
    assert not runtime & {"torch", "lightning", "mlflow", "hydra-core", "onnx"}
    providers = metadata.packages_distributions()
    installed = {name for name, dists in providers.items()
                 if {canonicalize_name(d) for d in dists} & runtime}  # fmt: skip
    absent = set(providers) - installed - {"svae_lab"}
    runs = [
        run_fresh(STREAM, str(toy_bundle), absent=absent),
        run_fresh(
            PREDICT, *predict_args(toy_bundle, tiny_dataset, tmp_path_factory), absent=absent
        ),
        run_fresh(NODE, *node_args(toy_bundle, tmp_path_factory), absent=absent),
    ]
    assert runs[0]["probs_sum"] == pytest.approx([1.0] * 5, abs=1e-5)
    assert runs[1]["n_steps"] > 0
    assert runs[2]["probs_sum"] == pytest.approx([1.0] * 5, abs=1e-5)
    loaded = set().union(*(run["modules"] for run in runs))
    third_party = sorted(
        name for name in loaded - set(sys.stdlib_module_names) - {"__main__", "svae_lab"}
        if not name.startswith("_") and name != "cython_runtime"  # CPython's and Cython's own
    )  # fmt: skip
    assert {"numpy", "onnxruntime", "pyarrow", "tqdm", "yaml", "omegaconf", "pydantic"} <= set(
        third_party
    )
    assert set(third_party) <= installed, "loaded, but from no distribution the base installs"
