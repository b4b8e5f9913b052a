"""Validate a parsed `detector.json` into a `DetectorSpec`, naming the file and the dotted key
of anything missing, mistyped, unknown or out of range (`BundleError`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from svae_lab.core.feature_layout import SECTOR_FEATURES
from svae_lab.deploy.decision import DecisionSettings
from svae_lab.deploy.spec import (
    CALIBRATIONS,
    FORMAT_VERSION,
    NAN_POLICIES,
    READABLE_FORMATS,
    BundleError,
    Calibration,
    DetectorSpec,
    GraphInfo,
    InputPolicy,
    RobotGeometry,
    Source,
)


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

    def fields(self, record: type, kinds: dict[str, Any]) -> dict[str, Any]:
        """The value of each key of `kinds`, of its kind; this object may hold no key that is
        not a field of the dataclass `record`."""
        self.unknown(set(record.__dataclass_fields__))
        return {key: self.get(key, kind) for key, kind in kinds.items()}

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
    if version not in READABLE_FORMATS:
        top.fail(
            f"this svae_lab reads formats {', '.join(map(str, READABLE_FORMATS))}, got {version} "
            f"(export the run again with this svae_lab: it writes format {FORMAT_VERSION})",
            "format_version",
        )
    known = set(DetectorSpec.__dataclass_fields__) - ({"calibration"} if version == 1 else set())
    top.unknown(known)
    robot = top.child("robot")
    kinds = {"name": str, "n_beams": int, "angle_min_deg": float, "angle_increment_deg": float}
    kinds |= {"range_max_m": float, "clip_m": float, "system_rate_hz": float}
    kinds |= {"sectors_deg": [[float]], "sector_beams": [[int]]}
    geometry = RobotGeometry(**robot.fields(RobotGeometry, kinds))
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
    model = top.child("model")
    graph = GraphInfo(
        **model.fields(GraphInfo, {"file": str, "sha256": str, "opset": int}),
        inputs=_dims(model, "inputs"),
        outputs=_dims(model, "outputs"),
    )
    if Path(graph.file).name != graph.file:
        model.fail(f"must be a file name inside the bundle, got {graph.file!r}", "model.file")
    speeds = "wheel_speeds" in graph.inputs  # a LiDAR-only robot's graph takes the ranges alone
    n_low_dim = 2 * speeds + len(geometry.sector_beams)
    x_l = top.get("x_l", [str])
    if len(x_l) != n_low_dim:
        what = "2 speeds + sectors" if speeds else "sectors alone: model.inputs has no wheel_speeds"
        top.fail(f"must name {n_low_dim} features ({what}), got {x_l}", "x_l")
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

    calibration = Calibration()  # format 1: the graph applies no temperature
    if version >= 2:
        calibration = _calibration(top.child("calibration"))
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
        calibration=calibration,
        format_version=version,
    )


def _calibration(reader: _Reader) -> Calibration:
    calibration = Calibration(**reader.fields(Calibration, {"method": str, "temperature": float}))
    if calibration.method not in CALIBRATIONS:
        reader.fail(f"must be one of {list(CALIBRATIONS)}", "calibration.method")
    if not calibration.temperature > 0:
        reader.fail(f"must be > 0, got {calibration.temperature}", "calibration.temperature")
    if calibration.method == "none" and calibration.temperature != 1.0:
        reader.fail("must be 1 when calibration.method is 'none'", "calibration.temperature")
    return calibration
