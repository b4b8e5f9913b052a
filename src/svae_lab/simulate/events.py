"""The anomalous situations as small state machines, their obstacles, and the annotator's labels.

An episode only sets up the world and the robot's intent (drift toward a row, an obstacle ahead);
what is labelled, and when, follows from what the robot then physically does:
- row collision: the heading drifts until a front corner pushes into a row; onset at contact;
- untraversable obstacle: a weed mass or lodged plant wider than the robot lies across the lane;
  the robot stops in front of it (or pushes into it); onset at the stop;
- traversable obstacle: a stone, clod or lodged stem mostly below the scan plane; the robot slows
  or stops when a front wheel meets it, then climbs over; onset at the slow-down.
Each ends when the operator resets the robot after a hold time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from svae_lab.simulate.config import EventConfig
from svae_lab.simulate.field import Primitives, leaves_from
from svae_lab.simulate.motion import Command, Robot


def row_penetration(robot: Robot, spacing: float) -> tuple[float, int]:
    """How far (m) the robot's front corners reach past the row line, and toward which side."""
    body = robot.robot.body
    front = 0.5 * body.length_m
    c, s = math.cos(robot.heading), math.sin(robot.heading)
    best, side = -math.inf, 0
    for lateral in (-0.5 * body.width_m, 0.5 * body.width_m):
        corner_y = robot.y + front * s + lateral * c
        depth = abs(corner_y) - 0.5 * spacing
        if depth > best:
            best, side = depth, 1 if corner_y > 0 else -1
    return best, side


@dataclass
class Episode:
    """One anomalous situation; `onset` is the first truly anomalous step (None: not yet)."""

    event: str
    hold_steps: int
    obstacle: Primitives = field(default_factory=Primitives.empty)
    onset: int | None = None
    done: bool = False

    def command(self, step: int, robot: Robot, spacing: float, cruise: float) -> Command:
        raise NotImplementedError

    def _hold(self, step: int) -> None:
        if self.onset is not None and step - self.onset + 1 >= self.hold_steps:
            self.done = True


@dataclass
class RowCollision(Episode):
    side: int = 1
    drift_heading: float = 0.3
    push_depth: float = 0.1
    stalled: bool = False

    def command(self, step: int, robot: Robot, spacing: float, cruise: float) -> Command:
        depth, _ = row_penetration(robot, spacing)
        if depth > 0 and self.onset is None:
            self.onset = step
        self._hold(step)
        blocked = float(np.clip(depth / self.push_depth, 0.0, 1.0)) if depth > 0 else 0.0
        return Command(
            speed=cruise,
            centre_offset=self.side * (0.5 * spacing + 0.4),
            max_heading=self.drift_heading,
            blocked=blocked,
            stalled=self.stalled,
        )


@dataclass
class Untraversable(Episode):
    face_x: float = 0.0  # world x of the obstacle's near face
    stop_distance: float = 0.3
    pushes: bool = False
    push_depth: float = 0.1
    stalled: bool = False

    def command(self, step: int, robot: Robot, spacing: float, cruise: float) -> Command:
        gap = self.face_x - (robot.x + 0.5 * robot.robot.body.length_m)
        if self.pushes:
            if gap < 0 and self.onset is None:
                self.onset = step
            self._hold(step)
            blocked = float(np.clip(-gap / self.push_depth, 0.0, 1.0))
            return Command(speed=cruise, blocked=blocked, stalled=self.stalled)
        if gap < self.stop_distance and self.onset is None:
            self.onset = step
        self._hold(step)
        return Command(speed=0.0 if self.onset is not None else cruise)


@dataclass
class Traversable(Episode):
    obstacle_x: float = 0.0
    lateral: float = 0.0
    slow_steps: int = 5
    slow_speed: float = 0.05
    drag: float = 0.5
    climbed_at: int | None = None

    def command(self, step: int, robot: Robot, spacing: float, cruise: float) -> Command:
        half = 0.5 * robot.robot.body.length_m
        if self.onset is None and self.obstacle_x - (robot.x + half) < 0.03:
            self.onset = step
        if self.onset is None:
            return Command(speed=cruise)
        left = self.lateral > robot.y  # obstacle under the left wheel (y to the left)
        if step - self.onset < self.slow_steps:
            drag = self.drag
            speed = self.slow_speed
        else:
            drag, speed = 0.3 * self.drag, cruise
            if self.climbed_at is None and self.obstacle_x < robot.x - half:
                self.climbed_at = step
            if self.climbed_at is not None and step - self.climbed_at >= self.hold_steps:
                self.done = True
        return Command(
            speed=speed, left_drag=drag if left else 0.0, right_drag=0.0 if left else drag
        )


def weed_mass(rng: np.random.Generator, x: float, width: float) -> Primitives:
    """Weeds or a lodged tangle wider than the robot: short leaves and thin stems in an ellipse."""
    depth = rng.uniform(0.1, 0.3)
    centre = rng.normal(0.0, 0.06)
    n = int(rng.integers(20, 46))
    r, a = np.sqrt(rng.random(n)), rng.uniform(0, 2 * math.pi, n)
    px = x + 0.5 * depth * (1 + r * np.cos(a))
    py = centre + 0.5 * width * r * np.sin(a)
    leaves = leaves_from(px, py, rng.uniform(0, 2 * math.pi, n), rng.uniform(0.05, 0.2, n))
    k = int(rng.integers(3, 9))
    stems = np.stack(
        [
            x + rng.uniform(0, depth, k),
            centre + rng.uniform(-0.4, 0.4, k) * width,
            rng.uniform(0.005, 0.015, k),
        ],
        axis=1,
    )
    return Primitives(stems[rng.random(k) < 0.75], leaves[rng.random(n) < 0.75])


def lodged_plant(rng: np.random.Generator, x: float, spacing: float) -> Primitives:
    """A plant fallen from one row across the lane, leaves on its stem."""
    side = 1.0 if rng.random() < 0.5 else -1.0
    angle = -side * rng.uniform(math.radians(35), math.radians(80))  # across, leaning forward
    length = rng.uniform(0.9, 1.3) * spacing
    stem = leaves_from(
        np.array([x]), np.array([side * 0.5 * spacing]), np.array([angle]), np.array([length])
    )
    n = int(rng.integers(6, 14))
    along = rng.uniform(0.1, 1.0, n) * length
    leaves = leaves_from(
        x + along * math.cos(angle),
        side * 0.5 * spacing + along * math.sin(angle),
        rng.uniform(0, 2 * math.pi, n),
        rng.uniform(0.1, 0.3, n),
    )
    segments = np.concatenate([stem[rng.random(1) < 0.85], leaves[rng.random(n) < 0.7]])
    return Primitives(np.zeros((0, 3)), segments)


def small_obstacle(
    rng: np.random.Generator, x: float, lateral: float, visible: float
) -> Primitives:
    """A stone, a clod or a lodged stem lying on the ground: only sometimes in the scan plane."""
    kind = rng.integers(3)
    if kind == 2:  # a thin stem lying across the lane
        angle = math.pi / 2 + rng.normal(0, 0.3)
        stem = leaves_from(
            np.array([x]), np.array([lateral - 0.3]), np.array([angle]), np.array([0.6])
        )
        return Primitives(np.zeros((0, 3)), stem[rng.random(1) < visible])
    n = 1 if kind == 0 else int(rng.integers(2, 5))
    circles = np.stack(
        [x + rng.normal(0, 0.03, n), lateral + rng.normal(0, 0.04, n), rng.uniform(0.03, 0.08, n)],
        axis=1,
    )
    return Primitives(circles[rng.random(n) < visible], np.zeros((0, 4)))


def label_steps(
    n_steps: int, episodes: list[tuple[int, int, int]], jitter: float, rng: np.random.Generator
) -> np.ndarray:
    """(T,) int8 labels from true (onset, last step, class) spans, with the annotator's jitter.

    The annotator marks onsets and offsets a step or two early or late, but never across the
    operator's reset (which they see) or into the previous episode.
    """
    labels = np.zeros(n_steps, dtype=np.int8)
    floor = 0
    for onset, last, class_index in episodes:
        start = int(np.clip(onset + round(rng.normal(0, jitter)), floor, last))
        stop = int(np.clip(last + round(rng.normal(0, jitter)), start, last))
        labels[start : stop + 1] = class_index
        floor = last + 1
    return labels


def plan_hold(cfg: EventConfig, rng: np.random.Generator, rate_hz: float) -> int:
    return max(1, int(round(rng.uniform(*cfg.hold_s) * rate_hz)))
