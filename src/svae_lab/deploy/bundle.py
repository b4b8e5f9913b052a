"""A detector bundle (DESIGN.md §7): a folder with `model.onnx` and `detector.json`.

    spec = read_bundle("bundles/svae")          # validated DetectorSpec; raises BundleError
    spec.check_robot(load_robot("terrasentia"))

`detector.json` says what the graph was built for: the robot's beam geometry, class names, the
x_l layout and its standardisation, the method, where it came from (run, commit, dataset), and
how decisions are made (hold and debounce, `deploy.decision`) and what the detector does with an
invalid reading (`inputs.nan_ranges`). The graph carries a copy of everything but `decision` and
`inputs` in its metadata, and the JSON carries the graph's sha256, so an edited JSON or a swapped
graph is refused with the key that differs. `decision` and `inputs` may be edited by hand.

Nothing here unpickles: the graph is protobuf (read by ONNX Runtime), the rest JSON.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from svae_lab.data.features import SECTOR_FEATURES
from svae_lab.deploy.decision import DecisionSettings
from svae_lab.robot import RobotConfig

FORMAT_VERSION = 1
SPEC_FILE = "detector.json"
ONNX_FILE = "model.onnx"
METADATA_KEY = "svae_lab.detector"
"""The key of the graph's metadata entry holding the JSON of `DetectorSpec.graph_fields()`."""
NAN_POLICIES = ("reject", "no_return")
"""`reject`: a scan with a NaN range is refused (ScanError); `no_return`: NaN reads as +inf."""


class BundleError(ValueError):
    """A bundle is missing, malformed or inconsistent; the message names the file and the key."""


@dataclass
class RobotGeometry:
    """What the graph assumes about the robot's scanner and features."""

    name: str
    n_beams: int
    angle_min_deg: float
    angle_increment_deg: float
    range_max_m: float
    clip_m: float
    system_rate_hz: float
    sectors_deg: list[list[float]]
    sector_beams: list[list[int]]  # [start, stop) beams of each sector, as the x_l reading has it

    @classmethod
    def of(cls, robot: RobotConfig, sector_features: str = "mean") -> RobotGeometry:
        from svae_lab.deploy.preprocessing import robot_sector_beams

        return cls(
            name=robot.name,
            n_beams=robot.n_beams,
            angle_min_deg=robot.lidar.angle_min_deg,
            angle_increment_deg=robot.lidar.angle_increment_deg,
            range_max_m=robot.lidar.range_max_m,
            clip_m=robot.clip_m,
            system_rate_hz=robot.system_rate_hz,
            sectors_deg=[list(map(float, sector)) for sector in robot.sectors_deg],
            sector_beams=[list(beams) for beams in robot_sector_beams(robot, sector_features)],
        )


@dataclass
class InputPolicy:
    nan_ranges: str = "reject"


@dataclass
class GraphInfo:
    """The ONNX file: its name, hash, opset and tensor shapes (None: the dynamic batch)."""

    file: str
    sha256: str
    opset: int
    inputs: dict[str, list[int | None]]
    outputs: dict[str, list[int | None]]


@dataclass
class Source:
    run_id: str | None
    git_commit: str
    dataset_fingerprint: str | None
    experiment_id: str | None = None


@dataclass
class DetectorSpec:
    """The contents of `detector.json`."""

    method: str
    generative: bool
    latent_dim: int | None
    robot: RobotGeometry
    class_names: list[str]
    x_l: list[str]
    sector_features: str
    feature_stats: dict[str, list[float]]
    source: Source
    model: GraphInfo
    decision: DecisionSettings = field(default_factory=DecisionSettings)
    inputs: InputPolicy = field(default_factory=InputPolicy)
    format_version: int = FORMAT_VERSION

    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def graph_fields(self) -> dict[str, Any]:
        """What the graph is built on (stored in its metadata): all but decision, inputs, model."""
        return {
            key: value
            for key, value in self.to_dict().items()
            if key not in ("decision", "inputs", "model")
        }

    def check_robot(self, robot: RobotConfig, where: str = "robot") -> None:
        """Raise BundleError unless `robot` has this bundle's name, beam geometry and classes."""
        mine, theirs = asdict(self.robot), asdict(RobotGeometry.of(robot, self.sector_features))
        keys = ["name", "n_beams", "angle_min_deg", "angle_increment_deg", "clip_m"]
        for key in [*keys, "sector_beams"]:
            if mine[key] != theirs[key]:
                raise BundleError(
                    f"this bundle is for robot '{self.robot.name}' ({key} = {mine[key]}), "
                    f"{where} is '{robot.name}' ({key} = {theirs[key]})"
                )
        if list(robot.class_names) != self.class_names:
            raise BundleError(
                f"this bundle's classes are {self.class_names}, {where} '{robot.name}' has "
                f"{list(robot.class_names)}"
            )


def write_spec(spec: DetectorSpec, bundle: Path) -> Path:
    path = Path(bundle) / SPEC_FILE
    path.write_text(json.dumps(spec.to_dict(), indent=2) + "\n")
    return path


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with Path(path).open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class _Reader:
    """Typed access to a parsed JSON object whose errors name the file and the dotted key."""

    def __init__(self, path: Path, data: Any, prefix: str = "") -> None:
        self.path, self.data, self.prefix = path, data, prefix
        if not isinstance(data, dict):
            self.fail(f"must be an object, got {type(data).__name__}", prefix.rstrip(".") or "")

    def fail(self, message: str, key: str) -> None:
        where = f"key '{key}'" if key else "top level"
        raise BundleError(f"{self.path}: {where}: {message}")

    def get(self, key: str, kind: Any, optional: bool = False, default: Any = None) -> Any:
        name = self.prefix + key
        if key not in self.data:
            if optional:
                return default
            self.fail("missing", name)
        value = self.data[key]
        if value is None and optional:
            return None
        return self.check(value, kind, name)

    def check(self, value: Any, kind: Any, name: str) -> Any:
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                self.fail(f"must be a number, got {value!r}", name)
            if not math.isfinite(value):
                self.fail(f"must be finite, got {value!r}", name)
            return float(value)
        if kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                self.fail(f"must be an integer, got {value!r}", name)
            return value
        if isinstance(kind, list):  # [item kind]
            if not isinstance(value, list):
                self.fail(f"must be a list, got {value!r}", name)
            return [self.check(item, kind[0], f"{name}[{i}]") for i, item in enumerate(value)]
        if not isinstance(value, kind):
            self.fail(f"must be {kind.__name__}, got {value!r}", name)
        return value

    def child(self, key: str, optional: bool = False) -> _Reader | None:
        if optional and key not in self.data:
            return None
        return _Reader(self.path, self.get(key, dict), f"{self.prefix}{key}.")

    def unknown(self, known: set[str]) -> None:
        extra = sorted(set(self.data) - known)
        if extra:
            self.fail(f"unknown key; known: {sorted(known)}", self.prefix + extra[0])


def _dims(reader: _Reader, key: str) -> dict[str, list[int | None]]:
    shapes = reader.child(key)
    out = {}
    for name in shapes.data:
        dims = shapes.get(name, list)
        for i, dim in enumerate(dims):
            if dim is not None:
                shapes.check(dim, int, f"{shapes.prefix}{name}[{i}]")
        out[name] = dims
    return out


def parse_spec(path: Path, data: Any) -> DetectorSpec:
    """Validate the parsed `detector.json` at `path`; BundleError names the key on failure."""
    top = _Reader(path, data)
    version = top.get("format_version", int)
    if version != FORMAT_VERSION:
        top.fail(f"this svae_lab reads format {FORMAT_VERSION}, got {version}", "format_version")
    top.unknown({f for f in DetectorSpec.__dataclass_fields__})
    robot = top.child("robot")
    robot.unknown(set(RobotGeometry.__dataclass_fields__))
    geometry = RobotGeometry(
        name=robot.get("name", str),
        n_beams=robot.get("n_beams", int),
        angle_min_deg=robot.get("angle_min_deg", float),
        angle_increment_deg=robot.get("angle_increment_deg", float),
        range_max_m=robot.get("range_max_m", float),
        clip_m=robot.get("clip_m", float),
        system_rate_hz=robot.get("system_rate_hz", float),
        sectors_deg=robot.get("sectors_deg", [[float]]),
        sector_beams=robot.get("sector_beams", [[int]]),
    )
    if geometry.n_beams < 1 or not geometry.clip_m > 0 or not geometry.system_rate_hz > 0:
        robot.fail("n_beams, clip_m and system_rate_hz must be > 0", "robot")
    for i, beams in enumerate(geometry.sector_beams):
        if len(beams) != 2 or not 0 <= beams[0] < beams[1] <= geometry.n_beams:
            robot.fail(
                f"must be [start, stop) with 0 <= start < stop <= {geometry.n_beams}, got {beams}",
                f"robot.sector_beams[{i}]",
            )
    class_names = top.get("class_names", [str])
    if len(class_names) < 2 or len(set(class_names)) != len(class_names):
        top.fail(f"must be at least two distinct names, got {class_names}", "class_names")
    x_l = top.get("x_l", [str])
    n_low_dim = 2 + len(geometry.sector_beams)
    if len(x_l) != n_low_dim:
        top.fail(f"must name {n_low_dim} features (2 speeds + sectors), got {x_l}", "x_l")
    stats = top.child("feature_stats")
    stats.unknown({"mean", "std"})
    feature_stats = {"mean": stats.get("mean", [float]), "std": stats.get("std", [float])}
    for key, values in feature_stats.items():
        if len(values) != n_low_dim:
            stats.fail(f"must hold {n_low_dim} values, got {len(values)}", f"feature_stats.{key}")
    if min(feature_stats["std"]) <= 0:
        stats.fail("must be > 0", "feature_stats.std")
    sector_features = top.get("sector_features", str)
    if sector_features not in SECTOR_FEATURES:
        top.fail(f"must be one of {list(SECTOR_FEATURES)}", "sector_features")
    generative = top.get("generative", bool)
    latent_dim = top.get("latent_dim", int, optional=True)
    if generative and (latent_dim is None or latent_dim < 1):
        top.fail("a generative method needs a latent size >= 1", "latent_dim")

    source = top.child("source")
    source.unknown(set(Source.__dataclass_fields__))
    model = top.child("model")
    model.unknown(set(GraphInfo.__dataclass_fields__))
    graph = GraphInfo(
        file=model.get("file", str),
        sha256=model.get("sha256", str),
        opset=model.get("opset", int),
        inputs=_dims(model, "inputs"),
        outputs=_dims(model, "outputs"),
    )
    if Path(graph.file).name != graph.file:
        model.fail(f"must be a file name inside the bundle, got {graph.file!r}", "model.file")

    decision = top.child("decision", optional=True)
    settings = DecisionSettings()
    if decision is not None:
        decision.unknown(set(DecisionSettings.__dataclass_fields__))
        values = {
            "hold_s": decision.get("hold_s", float, optional=True),
            "max_gap_s": decision.get("max_gap_s", float, optional=True),
            "debounce_k": decision.get("debounce_k", int, optional=True, default=1),
            "debounce_n": decision.get("debounce_n", int, optional=True, default=1),
        }
        try:
            settings = DecisionSettings(**values)
        except ValueError as error:
            decision.fail(str(error).split(": ", 1)[-1], f"decision.{str(error).split(':')[0]}")
    inputs = top.child("inputs", optional=True)
    policy = InputPolicy()
    if inputs is not None:
        inputs.unknown({"nan_ranges"})
        policy = InputPolicy(nan_ranges=inputs.get("nan_ranges", str))
        if policy.nan_ranges not in NAN_POLICIES:
            inputs.fail(f"must be one of {list(NAN_POLICIES)}", "inputs.nan_ranges")

    return DetectorSpec(
        method=top.get("method", str),
        generative=generative,
        latent_dim=latent_dim,
        robot=geometry,
        class_names=class_names,
        x_l=x_l,
        sector_features=sector_features,
        feature_stats=feature_stats,
        source=Source(
            run_id=source.get("run_id", str, optional=True),
            git_commit=source.get("git_commit", str),
            dataset_fingerprint=source.get("dataset_fingerprint", str, optional=True),
            experiment_id=source.get("experiment_id", str, optional=True),
        ),
        model=graph,
        decision=settings,
        inputs=policy,
        format_version=version,
    )


def read_spec(bundle: str | Path) -> DetectorSpec:
    """The validated `detector.json` of a bundle folder (does not open the graph)."""
    bundle = Path(bundle)
    if not bundle.is_dir():
        raise BundleError(f"{bundle}: no such bundle folder")
    path = bundle / SPEC_FILE
    if not path.is_file():
        raise BundleError(f"{path}: missing; a bundle holds {SPEC_FILE} and {ONNX_FILE}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise BundleError(f"{path}: line {error.lineno}: not valid JSON ({error.msg})") from None
    return parse_spec(path, data)


def check_graph_file(bundle: Path, spec: DetectorSpec) -> Path:
    """The graph's path, after checking it exists and has the sha256 that detector.json names."""
    path = Path(bundle) / spec.model.file
    if not path.is_file():
        raise BundleError(f"{path}: missing (detector.json key 'model.file')")
    digest = file_sha256(path)
    if digest != spec.model.sha256:
        raise BundleError(
            f"{path}: does not match {Path(bundle) / SPEC_FILE} (key 'model.sha256' says "
            f"{spec.model.sha256[:12]}…, the file hashes to {digest[:12]}…): the graph was "
            "replaced or edited"
        )
    return path


def compare_with_graph(spec_path: Path, spec: DetectorSpec, embedded: str | None) -> None:
    """Raise BundleError naming the first key where detector.json and the graph's copy differ."""
    if embedded is None:
        raise BundleError(f"{spec_path}: the graph has no '{METADATA_KEY}' metadata: not a bundle")
    try:
        theirs = json.loads(embedded)
    except json.JSONDecodeError:
        raise BundleError(
            f"{spec_path}: the graph's '{METADATA_KEY}' metadata is corrupt"
        ) from None
    difference = _first_difference(spec.graph_fields(), theirs)
    if difference is not None:
        key, mine, graph = difference
        raise BundleError(
            f"{spec_path}: key '{key}' = {mine!r} does not match the graph, which was exported "
            f"with {graph!r}: detector.json was edited or belongs to another model"
        )


def _first_difference(mine: Any, theirs: Any, key: str = "") -> tuple[str, Any, Any] | None:
    if isinstance(mine, dict) and isinstance(theirs, dict):
        for name in sorted(set(mine) | set(theirs)):
            found = _first_difference(mine.get(name), theirs.get(name), f"{key}.{name}".strip("."))
            if found:
                return found
        return None
    if isinstance(mine, list) and isinstance(theirs, list) and len(mine) == len(theirs):
        for i, (a, b) in enumerate(zip(mine, theirs)):
            found = _first_difference(a, b, f"{key}[{i}]")
            if found:
                return found
        return None
    return None if mine == theirs else (key, mine, theirs)
