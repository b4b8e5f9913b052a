"""Simulator configuration, loaded from `conf/simulate/<name>.yaml`.

    from svae_lab.simulate.simulator_config import load_simulator
    cfg = load_simulator("default")        # or "tiny", a YAML path, a dict or a Hydra node

Only the world and the situations live here; everything about the robot (beams, encoders, size,
speeds, rates) comes from its `RobotConfig`. Intervals `[lo, hi]` are drawn uniformly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from svae_lab.core.config import ConfigError, load_config
from svae_lab.core.robot import SIMULATOR_EVENTS

ANOMALIES = SIMULATOR_EVENTS[1:]


@dataclass
class FieldConfig:
    """Crop rows under canopy, as geometric primitives in the scan plane."""

    row_spacing_m: float = 0.76  # mean lane width (paper: ≈0.76–0.8 m)
    row_spacing_std_m: float = 0.04  # varies from run to run (field to field)
    rows_per_side: int = 2  # the adjacent row and the one behind it (seen through gaps)
    plant_spacing_m: list[float] = field(default_factory=lambda: [0.15, 0.25])
    gap_prob: float = 0.08  # a missing plant
    row_scatter_m: float = 0.03  # stems stand this far (std) off the row line
    stem_radius_m: list[float] = field(default_factory=lambda: [0.01, 0.025])
    # Leaves along the row make it a nearly opaque wall; each crosses the scan plane or not.
    row_leaves_per_plant: list[int] = field(default_factory=lambda: [3, 6])
    row_leaf_length_m: list[float] = field(default_factory=lambda: [0.1, 0.35])
    in_plane_prob: float = 0.8
    # Leaves hanging into the lane: they close the lane ahead at a metre or two.
    lane_leaf_prob: float = 0.7
    lane_leaf_length_m: list[float] = field(default_factory=lambda: [0.08, 0.45])
    weeds_per_m: float = 0.8  # small clutter in the lane close to the ground
    leaf_curtains_per_m: float = 0.03  # dense hanging-leaf curtains the robot pushes through
    view_radius_m: float = 3.5  # primitives farther than this are not cast (beams then miss)


@dataclass
class MotionConfig:
    """Unicycle robot with a noisy centre-line controller and slipping wheels."""

    substeps: int = 4  # integration steps per system step
    motor_time_constant_s: float = 0.25
    lateral_gain: float = 2.5  # rad of heading per metre of lateral error
    heading_gain: float = 3.0  # 1/s
    max_heading_deg: float = 25.0
    centre_noise_m: float = 0.05  # std of the controller's wandering estimate of the centre line
    centre_noise_tau_s: float = 3.0
    heading_noise_deg: float = 1.5  # std of the controller's heading estimate error
    wheel_noise_mps: float = 0.02  # terrain bumps in each wheel's speed
    slip: list[float] = field(default_factory=lambda: [0.0, 0.08])  # normal wheel slip fraction
    push_depth_m: list[float] = field(default_factory=lambda: [0.05, 0.15])  # into a row or weed
    # How much a fully blocked body slows the torque-limited motors (1: they stall), per episode.
    blocked_load: list[float] = field(default_factory=lambda: [0.6, 1.0])
    blocked_chatter: float = 3.0  # extra wheel-speed noise of loaded wheels slipping in the soil


@dataclass
class EventConfig:
    """How often each situation happens and how the robot and the operator behave."""

    anomalies_per_minute: float = 1.6
    weights: dict[str, float] = field(
        default_factory=lambda: {
            "row_collision": 0.55,
            "untraversable_obstacle": 0.17,
            "traversable_obstacle": 0.28,
        }
    )
    settle_s: float = 6.0  # normal driving after a reset before the next anomaly can start
    slowdowns_per_minute: float = 2.0  # normal slow-downs and brief stops
    slowdown_speed_mps: list[float] = field(default_factory=lambda: [0.0, 0.15])
    slowdown_s: list[float] = field(default_factory=lambda: [1.0, 5.0])
    drift_heading_deg: list[float] = field(default_factory=lambda: [8.0, 22.0])
    wobbles_per_minute: float = 1.5  # normal drifts toward a row that recover before contact
    obstacle_distance_m: list[float] = field(default_factory=lambda: [1.2, 2.5])
    # Untraversable: contact this close to the obstacle's face (its outer leaves bend).
    stop_gap_m: list[float] = field(default_factory=lambda: [0.0, 0.06])
    # Held by a row or an obstacle, the navigation stops the motors after a reaction time with
    # this probability; else the robot keeps pushing until the operator resets it.
    give_up_prob: float = 0.5
    give_up_s: list[float] = field(default_factory=lambda: [0.4, 1.5])
    obstacle_dodge_m: list[float] = field(default_factory=lambda: [0.05, 0.22])  # veer off centre
    # Traversable: the stop or crawl when a front wheel meets it, then the slow climb over it.
    traversable_stop_s: list[float] = field(default_factory=lambda: [1.0, 3.5])
    traversable_stop_speed_mps: list[float] = field(default_factory=lambda: [0.0, 0.06])
    traversable_climb_speed_mps: list[float] = field(default_factory=lambda: [0.04, 0.14])
    traversable_visible_prob: float = 0.15  # a stone or stem reaches the scan plane
    hold_s: list[float] = field(default_factory=lambda: [1.5, 4.5])  # until the operator resets
    reset_jump_m: list[float] = field(default_factory=lambda: [1.0, 3.0])
    label_jitter_steps: float = 1.5  # std of the annotator's onset/offset error


@dataclass
class SimulatorConfig:
    name: str = "default"
    seed: int = 0
    n_runs: int = 80
    run_steps: list[int] = field(default_factory=lambda: [200, 420])
    motion: MotionConfig = field(default_factory=MotionConfig)
    events: EventConfig = field(default_factory=EventConfig)
    # Last, because the attribute's name shadows `dataclasses.field` in the class body.
    field: FieldConfig = field(default_factory=FieldConfig)

    def __post_init__(self) -> None:
        _check(self)


def _interval(key: str, value: list[float], minimum: float = 0.0) -> None:
    if len(value) != 2 or not minimum <= value[0] <= value[1]:
        raise ConfigError(
            f"simulator.{key}: must be an interval [lo, hi] with {minimum} <= lo <= hi, got {value}"
        )


def _check(cfg: SimulatorConfig) -> None:
    if cfg.n_runs < 3:
        raise ConfigError(f"simulator.n_runs: must be >= 3 (runs are split), got {cfg.n_runs}")
    _interval("run_steps", cfg.run_steps, minimum=1)
    for group in ("field", "motion", "events"):
        node = getattr(cfg, group)
        for key, value in vars(node).items():
            if isinstance(value, list):
                _interval(f"{group}.{key}", value)
            elif isinstance(value, float | int) and value < 0:
                raise ConfigError(f"simulator.{group}.{key}: must be >= 0, got {value}")
            if key.endswith("_prob") and not 0 <= value <= 1:
                raise ConfigError(f"simulator.{group}.{key}: must be in [0, 1], got {value}")
    if cfg.field.row_spacing_m <= 0.1:
        raise ConfigError(f"simulator.field.row_spacing_m: too narrow: {cfg.field.row_spacing_m}")
    if cfg.motion.substeps < 1:
        raise ConfigError(f"simulator.motion.substeps: must be >= 1, got {cfg.motion.substeps}")
    for event, weight in cfg.events.weights.items():
        if event not in ANOMALIES:
            raise ConfigError(f"simulator.events.weights.{event}: unknown; known: {ANOMALIES}")
        if weight < 0:
            raise ConfigError(f"simulator.events.weights.{event}: must be >= 0, got {weight}")
    if sum(cfg.events.weights.values()) <= 0:
        raise ConfigError("simulator.events.weights: at least one weight must be > 0")


def load_simulator(
    source: str | Path | dict[str, Any] | DictConfig | SimulatorConfig,
) -> SimulatorConfig:
    """A validated `SimulatorConfig` from a name (`conf/simulate/<name>.yaml`), a YAML path,
    a dict or a node; errors name the file and the key."""
    return load_config(SimulatorConfig, source, "simulator", folder="simulate")
