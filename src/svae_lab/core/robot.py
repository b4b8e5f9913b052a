"""Robot configuration: everything robot-specific, loaded from `conf/robot/<name>.yaml`.

    from svae_lab.core.robot import load_robot
    robot = load_robot("terrasentia")          # or a path, a dict, or a Hydra node

Model input sizes, class counts, sector features and the simulator's geometry are all derived
from a `RobotConfig`; nothing downstream names a particular robot. A file is read on its own
with OmegaConf against this schema (`svae_lab.core.config.load_config`), so the ROS node reads its
robot's topics without Hydra; the schema is registered with Hydra's config store by
`svae_lab.data.settings`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from svae_lab.core.class_balance import ClassBalance, check_balance
from svae_lab.core.config import ConfigError, load_config
from svae_lab.core.paths import CONF_DIR

if TYPE_CHECKING:
    from omegaconf import DictConfig

SIMULATOR_EVENTS = ("normal", "row_collision", "untraversable_obstacle", "traversable_obstacle")
"""The situations the field simulator can produce; a robot maps each to one of its classes."""
OBSTACLE_EVENTS = ("untraversable_obstacle", "traversable_obstacle")
"""The obstacle situations: appendix A's simplified matrix merges the classes they map to."""


@dataclass
class LidarConfig:
    """A 2-D scanner in the ROS `LaserScan` convention (0 rad ahead, counter-clockwise positive)."""

    n_beams: int = 1080
    angle_min_deg: float = -135.0
    angle_increment_deg: float = 0.25
    range_max_m: float = 30.0
    range_units: str = "m"  # units of the ranges in the robot's own logs: "m" or "mm"
    rate_hz: float = 40.0
    range_noise_m: float = 0.01  # std of the Gaussian range noise, used by the simulator
    dropout_prob: float = 0.01  # chance a beam returns nothing (+inf), used by the simulator


@dataclass
class EncoderConfig:
    """Wheel encoders: speeds are measured by counting ticks over one system period."""

    counts_per_rev: int = 64
    wheel_radius_m: float = 0.085


@dataclass
class BodyConfig:
    """The robot's size and speeds (used by the field simulator)."""

    width_m: float = 0.31
    length_m: float = 0.52
    lidar_offset_m: float = 0.15  # LiDAR ahead of the wheel axle
    cruise_speed_mps: float = 0.35
    max_speed_mps: float = 0.6


@dataclass
class RosConfig:
    """How the robot's ROS bags and topics carry the detector's inputs (`ros.*`;
    docs/how-to/import-logs.md).

    Scans are `sensor_msgs/LaserScan` (REP 117). The wheel speeds come from `wheel_type` messages
    on `wheel_topic`, the two speeds at the field paths `wheel_left_field`/`wheel_right_field`
    (`velocity[0]`, `twist.linear.x`, `data[1]`, …), in `wheel_units` ("m/s", or "rad/s" times
    `encoders.wheel_radius_m`). Labels (optional) are `std_msgs/String` class names, each holding
    until the next; an operator's reset is a `std_msgs/Empty` on `reset_topic` or a gap in the scan
    stream longer than `reset_gap_s`.
    """

    scan_topic: str = "/scan"
    # "single": one LaserScan per revolution; "assemble": a revolution comes as consecutive
    # fragments, joined by `svae_lab.data.scan_fragments.ScanAssembler`.
    scan_fragments: str = "single"
    # None: a scan must have exactly lidar.n_beams beams; k: use beams k … k + n_beams - 1 of a
    # longer scan (the authors keep the first 1080 of the Hokuyo's 1081).
    scan_first_beam: int | None = None
    # null: a LiDAR-only robot (no wheel speeds; x_l is the sector features alone, and the
    # wheel_* keys and `encoders` are unused).
    wheel_topic: str | None = "/wheel_states"
    wheel_type: str = "sensor_msgs/msg/JointState"
    wheel_left_field: str = "velocity[0]"
    wheel_right_field: str = "velocity[1]"
    wheel_units: str = "rad/s"
    # Which wheel message a step takes: "latest" at or before the scan (what the ROS node does
    # online), "nearest" in time, or "interpolate" linearly between the two around the scan.
    wheel_alignment: str = "latest"
    wheel_max_age_s: float = 0.5  # a scan with no wheel message this close in time is an error
    label_topic: str | None = "/svae_lab/label"
    reset_topic: str | None = "/svae_lab/reset"
    reset_gap_s: float = 0.6


@dataclass
class RobotConfig:
    name: str = "terrasentia"
    lidar: LidarConfig = field(default_factory=LidarConfig)
    encoders: EncoderConfig | None = field(default_factory=EncoderConfig)  # null: none
    body: BodyConfig = field(default_factory=BodyConfig)
    system_rate_hz: float = 5.0  # labelled steps per second
    clip_m: float = 1.8  # ranges are clipped here and divided by it
    # Angular sectors [lo, hi] in degrees from straight ahead whose mean clipped range is a feature.
    sectors_deg: list[Any] = field(
        default_factory=lambda: [[-30.0, -15.0], [-15.0, 0.0], [0.0, 15.0], [15.0, 30.0]]
    )
    class_names: list[str] = field(
        default_factory=lambda: [
            "normal",
            "row_collision",
            "untraversable_obstacle",
            "traversable_obstacle",
        ]
    )
    # Which class each simulator situation is labelled as (a robot with fewer classes merges them).
    event_classes: dict[str, str] = field(
        default_factory=lambda: {event: event for event in SIMULATOR_EVENTS}
    )
    # Default training-set balancing per class name (data.balance overrides it).
    balance: dict[str, ClassBalance] = field(default_factory=dict)
    ros: RosConfig = field(default_factory=RosConfig)

    def __post_init__(self) -> None:
        self.sectors_deg = [_as_sector(i, sector) for i, sector in enumerate(self.sectors_deg)]
        _check_robot(self)

    @property
    def n_beams(self) -> int:
        return self.lidar.n_beams

    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    @property
    def has_wheel_speeds(self) -> bool:
        """False for a LiDAR-only robot (`ros.wheel_topic: null`)."""
        return self.ros.wheel_topic is not None

    @property
    def n_low_dim(self) -> int:
        """Size of x_l: the two wheel speeds (where the robot has them) and one per sector."""
        return 2 * self.has_wheel_speeds + len(self.sectors_deg)

    @property
    def beam_angles_rad(self) -> np.ndarray:
        """(H,) beam angles, 0 straight ahead, counter-clockwise positive."""
        k = np.arange(self.lidar.n_beams, dtype=np.float64)
        return np.deg2rad(self.lidar.angle_min_deg + k * self.lidar.angle_increment_deg)

    @property
    def sector_beam_slices(self) -> list[slice]:
        """The beams whose angle lies in each sector (inclusive bounds)."""
        angles = self.lidar.angle_min_deg + np.arange(self.lidar.n_beams) * (
            self.lidar.angle_increment_deg
        )
        slices = []
        for lo, hi in self.sectors_deg:
            inside = np.flatnonzero((angles >= lo - 1e-9) & (angles <= hi + 1e-9))
            slices.append(slice(int(inside[0]), int(inside[-1]) + 1))
        return slices

    def class_index(self, name: str) -> int:
        return self.class_names.index(name)


def _fail(key: str, message: str) -> None:
    raise ConfigError(f"robot.{key}: {message}")


def _as_sector(i: int, sector: Any) -> list[float]:
    try:
        lo, hi = (float(bound) for bound in sector)
    except (TypeError, ValueError):
        _fail(f"sectors_deg[{i}]", f"must be a pair [lo, hi] of angles in degrees, got {sector!r}")
    return [lo, hi]


def _check_robot(robot: RobotConfig) -> None:
    lidar = robot.lidar
    if lidar.n_beams <= 0:
        _fail("lidar.n_beams", f"must be a positive beam count, got {lidar.n_beams}")
    if lidar.angle_increment_deg <= 0:
        _fail("lidar.angle_increment_deg", f"must be > 0, got {lidar.angle_increment_deg}")
    fov = lidar.n_beams * lidar.angle_increment_deg
    if fov > 360.0 + 1e-6:
        _fail("lidar", f"{lidar.n_beams} beams × {lidar.angle_increment_deg}° exceed 360°")
    if lidar.range_units not in ("m", "mm"):
        _fail("lidar.range_units", f"must be 'm' or 'mm', got {lidar.range_units!r}")
    for key in ("range_max_m", "rate_hz"):
        if getattr(lidar, key) <= 0:
            _fail(f"lidar.{key}", f"must be > 0, got {getattr(lidar, key)}")
    if lidar.range_noise_m < 0:
        _fail("lidar.range_noise_m", f"must be >= 0, got {lidar.range_noise_m}")
    if not 0.0 <= lidar.dropout_prob < 1.0:
        _fail("lidar.dropout_prob", f"must be in [0, 1), got {lidar.dropout_prob}")
    if robot.encoders is None:
        if robot.has_wheel_speeds and robot.ros.wheel_units == "rad/s":
            _fail("encoders", "is null, but ros.wheel_units: rad/s needs encoders.wheel_radius_m")
    elif robot.encoders.counts_per_rev <= 0:
        _fail("encoders.counts_per_rev", f"must be > 0, got {robot.encoders.counts_per_rev}")
    elif robot.encoders.wheel_radius_m <= 0:
        _fail("encoders.wheel_radius_m", f"must be > 0, got {robot.encoders.wheel_radius_m}")
    for key in ("width_m", "length_m", "cruise_speed_mps", "max_speed_mps"):
        if getattr(robot.body, key) <= 0:
            _fail(f"body.{key}", f"must be > 0, got {getattr(robot.body, key)}")
    if robot.system_rate_hz <= 0:
        _fail("system_rate_hz", f"must be > 0, got {robot.system_rate_hz}")
    if not 0 < robot.clip_m <= lidar.range_max_m:
        _fail(
            "clip_m", f"must be in (0, lidar.range_max_m={lidar.range_max_m}], got {robot.clip_m}"
        )
    angle_max = lidar.angle_min_deg + (lidar.n_beams - 1) * lidar.angle_increment_deg
    if not robot.sectors_deg:
        _fail("sectors_deg", "needs at least one sector")
    for i, sector in enumerate(robot.sectors_deg):
        if not sector[0] < sector[1]:
            _fail(f"sectors_deg[{i}]", f"must be [lo, hi] with lo < hi, got {list(sector)}")
        lo, hi = sector
        if lo < lidar.angle_min_deg - 1e-9 or hi > angle_max + 1e-9:
            _fail(
                f"sectors_deg[{i}]",
                f"[{lo}, {hi}]° lies outside the field of view "
                f"[{lidar.angle_min_deg}, {angle_max}]°",
            )
        if math.floor(hi / lidar.angle_increment_deg) < math.ceil(lo / lidar.angle_increment_deg):
            _fail(f"sectors_deg[{i}]", f"[{lo}, {hi}]° contains no beam")
    if len(robot.class_names) < 2:
        _fail("class_names", f"needs at least two classes, got {list(robot.class_names)}")
    if len(set(robot.class_names)) != len(robot.class_names):
        _fail("class_names", f"has duplicates: {list(robot.class_names)}")
    for event, class_name in robot.event_classes.items():
        if event not in SIMULATOR_EVENTS:
            _fail(f"event_classes.{event}", f"unknown situation; known: {list(SIMULATOR_EVENTS)}")
        if class_name not in robot.class_names:
            _fail(f"event_classes.{event}", f"{class_name!r} is not in class_names")
    if robot.event_classes.get("normal") != robot.class_names[0]:
        _fail("event_classes.normal", "must map to the first class (class 0 is normal operation)")
    _check_ros(robot.ros)
    for class_name, rule in robot.balance.items():
        if class_name not in robot.class_names:
            _fail(f"balance.{class_name}", f"is not in class_names {list(robot.class_names)}")
        check_balance(rule, f"robot.balance.{class_name}")


WHEEL_UNITS = ("m/s", "rad/s")
WHEEL_ALIGNMENTS = ("latest", "nearest", "interpolate")


def _check_ros(ros: RosConfig) -> None:
    for key in ("scan_topic", "wheel_topic", "label_topic", "reset_topic"):
        topic = getattr(ros, key)
        if topic is not None and not topic.startswith("/"):
            _fail(f"ros.{key}", f"must be an absolute topic name starting with '/', got {topic!r}")
    if ros.scan_fragments not in ("single", "assemble"):
        _fail(
            "ros.scan_fragments",
            f"must be 'single' or 'assemble', got {ros.scan_fragments!r}",
        )
    if ros.scan_first_beam is not None and ros.scan_first_beam < 0:
        _fail("ros.scan_first_beam", f"must be >= 0 or null, got {ros.scan_first_beam}")
    if ros.wheel_type.count("/") not in (1, 2):
        _fail(
            "ros.wheel_type", f"must be a message type like 'pkg/msg/Name', got {ros.wheel_type!r}"
        )
    if ros.wheel_units not in WHEEL_UNITS:
        _fail("ros.wheel_units", f"must be one of {list(WHEEL_UNITS)}, got {ros.wheel_units!r}")
    if ros.wheel_alignment not in WHEEL_ALIGNMENTS:
        _fail(
            "ros.wheel_alignment",
            f"must be one of {list(WHEEL_ALIGNMENTS)}, got {ros.wheel_alignment!r}",
        )
    for key in ("wheel_max_age_s", "reset_gap_s"):
        if getattr(ros, key) <= 0:
            _fail(f"ros.{key}", f"must be > 0, got {getattr(ros, key)}")


def robot_config_file(source: Any) -> str | None:
    """The file `load_robot(source)` reads: the path given, or the package's
    `conf/robot/<name>.yaml` for a name (as error messages cite it); None for a dict, a node or a
    `RobotConfig`."""
    if not isinstance(source, str | Path):
        return None
    return str(source) if Path(source).suffix else str(CONF_DIR / "robot" / f"{source}.yaml")


def load_robot(source: str | Path | dict[str, Any] | DictConfig | RobotConfig) -> RobotConfig:
    """A validated `RobotConfig` from a name (`conf/robot/<name>.yaml`), a path, a dict, a node."""
    return load_config(RobotConfig, source, "robot")
