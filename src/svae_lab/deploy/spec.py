"""What `detector.json` holds (format 2): the pydantic models of a bundle's description.

    spec = DetectorSpec.for_robot(robot, method="svae", generative=True, latent_dim=2, ...)

`DetectorSpec.for_robot` describes a graph built for a robot (the bundle writer's spec),
`tensor_shapes` the graph's inputs and outputs that the writer declares and the detector checks;
`svae_lab.deploy.bundle` reads and checks bundles (`spec_reader`: the JSON into these models,
with the format version it names). The models are the file's schema, for what the writer builds
and what the reader accepts alike: strict types (no 1.0 for an integer, no true for a number), no
unknown key, finite numbers, and checks across fields that name the field they blame.
A LiDAR-only robot's graph (`ros.wheel_topic: null`) takes no
`wheel_speeds` input: `model.inputs` holds `ranges` alone, and `x_l` no speeds.
Format 2 added `calibration`, the temperature the graph divides the logits by before its
softmax. Format 1 bundles are still read: their graphs apply no temperature, so they read as
`calibration.method = "none"`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from svae_lab.core.feature_layout import (
    SECTOR_FEATURES,
    FeatureStats,
    robot_sector_beams,
    x_l_names,
)
from svae_lab.core.json_file import FieldProblem
from svae_lab.deploy.decision import DecisionSettings

if TYPE_CHECKING:  # a RobotConfig comes from the caller: reading a bundle needs no OmegaConf
    from svae_lab.core.robot import RobotConfig

FORMAT_VERSION = 2
READABLE_FORMATS = (1, 2)
SPEC_FILE = "detector.json"
ONNX_FILE = "model.onnx"
METADATA_KEY = "svae_lab.detector"
"""The key of the graph's metadata entry holding the JSON of `DetectorSpec.graph_fields()`."""
NanPolicy = Literal["reject", "no_return"]
"""`reject`: a scan with a NaN range is refused (ScanError); `no_return`: NaN reads as +inf."""
NAN_POLICIES = get_args(NanPolicy)
CalibrationMethod = Literal["none", "temperature"]
"""As `model.calibrate` of the run: `temperature` graphs compute softmax(logits / T)."""
CALIBRATIONS = get_args(CalibrationMethod)


def tensor_shapes(
    n_beams: int, n_classes: int, latent_dim: int | None, wheel_speeds: bool = True
) -> dict[str, dict[str, list[int | None]]]:
    """The graph's inputs and outputs by name, with their shapes (None: the dynamic batch): raw
    ranges (B, H) and, for a robot with wheel speeds, the speeds (B, 2) in, probabilities (B, C)
    out, and for a generative method (`latent_dim` not None) mu and log σ² (B, d)."""
    outputs: dict[str, list[int | None]] = {"probs": [None, n_classes]}
    if latent_dim is not None:
        outputs |= {"mu": [None, latent_dim], "log_var": [None, latent_dim]}
    inputs: dict[str, list[int | None]] = {"ranges": [None, n_beams]}
    if wheel_speeds:
        inputs["wheel_speeds"] = [None, 2]
    return {"inputs": inputs, "outputs": outputs}


class BundleError(ValueError):
    """A bundle is missing, malformed or inconsistent; the message names the file and the key."""


class _Section(BaseModel):
    """A part of `detector.json`: strict types, no unknown key, finite numbers."""

    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False)


class RobotGeometry(_Section):
    """What the graph assumes about the robot's scanner and features."""

    name: str
    n_beams: int = Field(ge=1)
    angle_min_deg: float
    angle_increment_deg: float
    range_max_m: float
    clip_m: float = Field(gt=0)
    system_rate_hz: float = Field(gt=0)
    sectors_deg: list[list[float]]
    sector_beams: list[list[int]]  # [start, stop) beams of each sector, as the x_l reading has it

    @model_validator(mode="after")
    def _sectors_inside_the_scan(self) -> RobotGeometry:
        for i, beams in enumerate(self.sector_beams):
            if len(beams) != 2 or not 0 <= beams[0] < beams[1] <= self.n_beams:
                raise FieldProblem(
                    f"sector_beams[{i}]",
                    f"must be [start, stop) with 0 <= start < stop <= {self.n_beams}, got {beams}",
                )
        return self

    @classmethod
    def of(cls, robot: RobotConfig, sector_features: str = "mean") -> RobotGeometry:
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


class InputPolicy(_Section):
    nan_ranges: NanPolicy = "reject"


class Calibration(_Section):
    """The temperature scaling inside the graph (the run's `model/calibration.json`)."""

    method: CalibrationMethod = "none"
    temperature: float = Field(1.0, gt=0)  # T fitted on the run's validation steps; 1 with "none"

    @model_validator(mode="after")
    def _no_temperature_without_calibration(self) -> Calibration:
        if self.method == "none" and self.temperature != 1.0:
            raise FieldProblem("temperature", "must be 1 when calibration.method is 'none'")
        return self


class GraphInfo(_Section):
    """The ONNX file: its name, hash, opset and tensor shapes (None: the dynamic batch)."""

    file: str
    sha256: str
    opset: int
    inputs: dict[str, list[int | None]]
    outputs: dict[str, list[int | None]]

    @field_validator("file")
    @classmethod
    def _inside_the_bundle(cls, file: str) -> str:
        if Path(file).name != file:
            raise ValueError(f"must be a file name inside the bundle, got {file!r}")
        return file


class Source(_Section):
    run_id: str | None = None
    git_commit: str
    dataset_fingerprint: str | None = None
    experiment_id: str | None = None


class Standardisation(_Section):
    """x_l's standardisation inside the graph: (x_l - mean) / std, per feature."""

    mean: list[float]
    std: list[Annotated[float, Field(gt=0)]]


class DetectorSpec(_Section):
    """The contents of `detector.json`."""

    method: str
    generative: bool
    latent_dim: int | None = None
    robot: RobotGeometry
    class_names: list[str]
    x_l: list[str]
    sector_features: str
    feature_stats: Standardisation
    source: Source
    model: GraphInfo
    decision: DecisionSettings = Field(default_factory=DecisionSettings)
    inputs: InputPolicy = Field(default_factory=InputPolicy)
    calibration: Calibration = Field(default_factory=Calibration)
    format_version: int = FORMAT_VERSION

    @field_validator("class_names")
    @classmethod
    def _distinct_classes(cls, names: list[str]) -> list[str]:
        if len(names) < 2 or len(set(names)) != len(names):
            raise ValueError(f"must be at least two distinct names, got {names}")
        return names

    @field_validator("sector_features")
    @classmethod
    def _known_sector_features(cls, name: str) -> str:
        if name not in SECTOR_FEATURES:
            raise ValueError(f"must be one of {list(SECTOR_FEATURES)}, got {name!r}")
        return name

    @model_validator(mode="after")
    def _consistent(self) -> DetectorSpec:
        if self.generative and (self.latent_dim is None or self.latent_dim < 1):
            raise FieldProblem("latent_dim", "a generative method needs a latent size >= 1")
        n_low_dim = 2 * self.wheel_speeds + len(self.robot.sector_beams)
        if len(self.x_l) != n_low_dim:
            what = "sectors alone: model.inputs has no wheel_speeds"
            what = "2 speeds + sectors" if self.wheel_speeds else what
            raise FieldProblem("x_l", f"must name {n_low_dim} features ({what}), got {self.x_l}")
        for key in ("mean", "std"):
            values = getattr(self.feature_stats, key)
            if len(values) != n_low_dim:
                raise FieldProblem(
                    f"feature_stats.{key}", f"must hold {n_low_dim} values, got {len(values)}"
                )
        return self

    @classmethod
    def for_robot(
        cls,
        robot: RobotConfig,
        *,
        method: str,
        generative: bool,
        latent_dim: int | None,
        sector_features: str,
        feature_stats: FeatureStats,
        temperature: float,
        opset: int,
        source: Source,
    ) -> DetectorSpec:
        """The description of a graph built for `robot`: its geometry, classes and x_l layout
        come from the robot; `model.sha256` stays empty until the graph's file is written, and
        `decision` and `inputs`, which the graph does not depend on, are the defaults."""
        shapes = tensor_shapes(
            robot.n_beams,
            robot.n_classes,
            latent_dim if generative else None,
            robot.has_wheel_speeds,
        )
        return cls(
            method=method,
            generative=generative,
            latent_dim=latent_dim,
            robot=RobotGeometry.of(robot, sector_features),
            class_names=list(robot.class_names),
            x_l=x_l_names(robot, sector_features),
            sector_features=sector_features,
            feature_stats={"mean": list(feature_stats.mean), "std": list(feature_stats.std)},
            source=source,
            model=GraphInfo(file=ONNX_FILE, sha256="", opset=opset, **shapes),
            calibration=(
                Calibration(method="temperature", temperature=temperature)
                if temperature != 1.0
                else Calibration()
            ),
        )

    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    @property
    def wheel_speeds(self) -> bool:
        """Whether the graph takes the wheel speeds (`model.inputs`); a LiDAR-only robot's
        (`ros.wheel_topic: null`) takes the ranges alone."""
        return "wheel_speeds" in self.model.inputs

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump()

    def graph_fields(self) -> dict[str, Any]:
        """What the graph is built on (stored in its metadata): all but decision, inputs, model."""
        left_out = {"decision", "inputs", "model"}
        if self.format_version == 1:
            left_out.add("calibration")  # format 1 had none, in its JSON or its graph's copy
        return {key: value for key, value in self.to_dict().items() if key not in left_out}

    def check_robot(self, robot: RobotConfig, where: str = "robot") -> None:
        """Raise BundleError unless `robot` has this bundle's name, beam geometry and classes."""
        mine = self.robot.model_dump()
        theirs = RobotGeometry.of(robot, self.sector_features).model_dump()
        keys = ["name", "n_beams", "angle_min_deg", "angle_increment_deg", "clip_m"]
        for key in [*keys, "sector_beams"]:
            if mine[key] != theirs[key]:
                raise BundleError(
                    f"this bundle is for robot '{self.robot.name}' ({key} = {mine[key]}), "
                    f"{where} is '{robot.name}' ({key} = {theirs[key]})"
                )
        if robot.has_wheel_speeds != self.wheel_speeds:
            takes = "takes wheel speeds" if self.wheel_speeds else "is LiDAR-only (no wheel_speeds)"
            has = (
                "has wheel speeds" if robot.has_wheel_speeds else "has none (ros.wheel_topic: null)"
            )
            raise BundleError(f"this bundle {takes}, {where} '{robot.name}' {has}")
        if list(robot.class_names) != self.class_names:
            raise BundleError(
                f"this bundle's classes are {self.class_names}, {where} '{robot.name}' has "
                f"{list(robot.class_names)}"
            )
