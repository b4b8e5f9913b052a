"""What `detector.json` holds (format 2): the dataclasses of a bundle's description.

    spec = DetectorSpec.for_robot(robot, method="svae", generative=True, latent_dim=2, ...)

`DetectorSpec.for_robot` describes a graph built for a robot (the bundle writer's spec),
`tensor_shapes` the graph's inputs and outputs that the writer declares and the detector checks;
`svae_lab.deploy.bundle` reads and checks bundles; `spec_reader` validates the JSON into these.
A LiDAR-only robot's graph (`ros.wheel_topic: null`) takes no
`wheel_speeds` input: `model.inputs` holds `ranges` alone, and `x_l` no speeds.
Format 2 added `calibration`, the temperature the graph divides the logits by before its
softmax. Format 1 bundles are still read: their graphs apply no temperature, so they read as
`calibration.method = "none"`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

from svae_lab.core.feature_layout import FeatureStats, robot_sector_beams, x_l_names
from svae_lab.deploy.decision import DecisionSettings

if TYPE_CHECKING:  # a RobotConfig comes from the caller: reading a bundle needs no OmegaConf
    from svae_lab.core.robot import RobotConfig

FORMAT_VERSION = 2
READABLE_FORMATS = (1, 2)
SPEC_FILE = "detector.json"
ONNX_FILE = "model.onnx"
METADATA_KEY = "svae_lab.detector"
"""The key of the graph's metadata entry holding the JSON of `DetectorSpec.graph_fields()`."""
NAN_POLICIES = ("reject", "no_return")
"""`reject`: a scan with a NaN range is refused (ScanError); `no_return`: NaN reads as +inf."""
CALIBRATIONS = ("none", "temperature")
"""As `model.calibrate` of the run: `temperature` graphs compute softmax(logits / T)."""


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
class Calibration:
    """The temperature scaling inside the graph (the run's `model/calibration.json`)."""

    method: str = "none"
    temperature: float = 1.0  # T fitted on the run's validation steps; 1 with method "none"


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
    calibration: Calibration = field(default_factory=Calibration)
    format_version: int = FORMAT_VERSION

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
                Calibration("temperature", temperature) if temperature != 1.0 else Calibration()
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
        return asdict(self)

    def graph_fields(self) -> dict[str, Any]:
        """What the graph is built on (stored in its metadata): all but decision, inputs, model."""
        left_out = {"decision", "inputs", "model"}
        if self.format_version == 1:
            left_out.add("calibration")  # format 1 had none, in its JSON or its graph's copy
        return {key: value for key, value in self.to_dict().items() if key not in left_out}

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
