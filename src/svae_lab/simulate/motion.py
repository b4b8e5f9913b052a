"""The robot's motion: a unicycle on two slipping wheels, a noisy centre-line controller, encoders.

Motors follow the commanded wheel speeds with a first-order lag; the ground moves the body by the
wheel speed less slip, and not at all where the body is blocked (pushed into a row or a weed
mass). A blocked body loads the motors, which slow down (torque-limited: `load` 1 stalls them)
while the loaded wheels chatter and slip in the soil. Encoders count the *wheel's* rotation, so a
blocked robot whose wheels still turn reports some speed while standing still. Measured speeds
are the tick count over one system period: multiples of 2πr / (counts_per_rev · dt).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from svae_lab.core.robot import RobotConfig
from svae_lab.simulate.simulator_config import MotionConfig


@dataclass
class Command:
    """What the robot is asked to do for one system step."""

    speed: float  # m/s forward
    centre_offset: float = 0.0  # m, added to the controller's idea of the centre line
    max_heading: float | None = None  # rad; None: the controller's own limit
    blocked: float = 0.0  # 0 free … 1 the body cannot move at all
    load: float = 1.0  # how much a fully blocked body slows the motors (1: they stall)
    left_drag: float = 0.0  # extra slip on one wheel (climbing an obstacle), fraction
    right_drag: float = 0.0


class Robot:
    """Pose (axle centre, heading), motor speeds and encoder ticks of one robot."""

    def __init__(self, robot: RobotConfig, cfg: MotionConfig, rng: np.random.Generator) -> None:
        self.robot, self.cfg, self.rng = robot, cfg, rng
        self.dt = 1.0 / robot.system_rate_hz
        self.x, self.y, self.heading = 0.0, 0.0, 0.0
        self.motor = np.zeros(2)  # (left, right) wheel surface speeds, m/s
        self.wheel_angle = np.zeros(2)  # cumulative rad
        self.ticks = np.zeros(2, dtype=np.int64)
        self.centre_error = 0.0  # the controller's wandering estimate of the centre line
        self.heading_error = 0.0
        self.slip = float(rng.uniform(*cfg.slip))
        self.place(0.0, rng.normal(0.0, 0.03), rng.normal(0.0, math.radians(2.0)))

    def place(self, x: float, y: float, heading: float) -> None:
        """Put the robot down at rest (the operator's reset)."""
        self.x, self.y, self.heading = x, y, heading
        self.motor[:] = 0.0

    @property
    def lidar_xy(self) -> tuple[float, float]:
        offset = self.robot.body.lidar_offset_m
        return self.x + offset * math.cos(self.heading), self.y + offset * math.sin(self.heading)

    def _controller(self, command: Command) -> np.ndarray:
        """Commanded (left, right) wheel speeds steering toward the (mis-estimated) centre line."""
        cfg = self.cfg
        limit = command.max_heading or math.radians(cfg.max_heading_deg)
        target_y = self.centre_error + command.centre_offset
        wanted = float(np.clip(-cfg.lateral_gain * (self.y - target_y), -limit, limit))
        omega = cfg.heading_gain * (wanted - (self.heading + self.heading_error))
        half = 0.5 * self.robot.body.width_m
        return np.array([command.speed - omega * half, command.speed + omega * half])

    def step(self, command: Command) -> tuple[float, float]:
        """Advance one system period; returns the measured (v_left, v_right) in m/s."""
        cfg, rng, dt = self.cfg, self.rng, self.dt
        # The estimate errors wander as Ornstein–Uhlenbeck processes.
        decay = math.exp(-dt / cfg.centre_noise_tau_s)
        spread = math.sqrt(1.0 - decay * decay)
        self.centre_error = decay * self.centre_error + spread * rng.normal(0, cfg.centre_noise_m)
        heading_std = math.radians(cfg.heading_noise_deg)
        self.heading_error = decay * self.heading_error + spread * rng.normal(0, heading_std)

        target = self._controller(command)
        # Torque-limited motors slow down against a blocked body; wheels that still turn slip.
        target = target * (1.0 - command.blocked * command.load)
        chatter = 1.0 + cfg.blocked_chatter * command.blocked * (1.0 - command.load)
        h = dt / cfg.substeps
        lag = 1.0 - math.exp(-h / cfg.motor_time_constant_s)
        width = self.robot.body.width_m
        drag = np.array([command.left_drag, command.right_drag])
        for _ in range(cfg.substeps):
            self.motor += lag * (target - self.motor)
            wheel = self.motor + rng.normal(0.0, cfg.wheel_noise_mps * chatter, 2)
            ground = wheel * (1.0 - self.slip) * (1.0 - drag) * (1.0 - command.blocked)
            speed, omega = 0.5 * (ground[0] + ground[1]), (ground[1] - ground[0]) / width
            self.heading += omega * h
            self.x += speed * math.cos(self.heading) * h
            self.y += speed * math.sin(self.heading) * h
            self.wheel_angle += wheel * h / self.robot.encoders.wheel_radius_m
        return self._read_encoders()

    def _read_encoders(self) -> tuple[float, float]:
        counts_per_rev = self.robot.encoders.counts_per_rev
        ticks = np.floor(self.wheel_angle * counts_per_rev / (2 * math.pi)).astype(np.int64)
        delta, self.ticks = ticks - self.ticks, ticks
        quantum = encoder_quantum(self.robot)
        return float(delta[0] * quantum), float(delta[1] * quantum)


def encoder_quantum(robot: RobotConfig) -> float:
    """The smallest non-zero measured wheel speed, m/s: one tick per system period."""
    dt = 1.0 / robot.system_rate_hz
    return 2 * math.pi * robot.encoders.wheel_radius_m / (robot.encoders.counts_per_rev * dt)
