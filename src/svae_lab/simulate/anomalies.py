"""The anomalous situations as small state machines, their obstacles, and the annotator's labels.

An episode only sets up the world and the robot's intent (drift toward a row, an obstacle ahead);
what is labelled, and when, follows from what the robot then physically does:
- row collision: the heading drifts until a front corner crashes into a row; the stems stop the
  body, the loaded motors slow or stall, pressed plants lean over the front; onset at contact;
- untraversable obstacle: a weed mass or lodged plant wider than the robot lies across the lane;
  the robot drives on until its front meets it where it lies in the body's path and stands
  against it, stopped or pushing; onset at contact; it ends when the operator resets the robot
  after a hold time, as a row collision (a robot that steers past it untouched has no episode);
- traversable obstacle: a stone, clod or lodged stem mostly below the scan plane; the robot stops
  or slows right down when a front wheel meets it, then climbs over slowly; the label spans the
  stop and the climb and ends when the rear wheel is over, the robot driving on (no reset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from svae_lab.simulate.field import Primitives
from svae_lab.simulate.motion import Command, Robot
from svae_lab.simulate.obstacles import path_gap, pressed_plants, sample_points
from svae_lab.simulate.simulator_config import EventConfig

WHEELBASE_FRACTION = 0.6  # axle distance / body length: the wheels sit inside the body
CONTACT_BITE = 0.4  # share of the body's motion that stems or weeds stop at first contact
DODGE_RANGE_M = 1.0  # the navigation reacts to an obstacle this close to the front
HELD = 0.7  # a body this blocked has crashed: the row holds it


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


def contact_block(depth: float, push_depth: float) -> float:
    """How blocked (0 … 1) a body is that reaches `depth` m into stems or a weed mass: they resist
    from the first contact (CONTACT_BITE) and stop it within `push_depth`."""
    return float(np.clip(CONTACT_BITE + depth / push_depth, 0.0, 1.0)) if depth > 0 else 0.0


@dataclass
class Episode:
    """One anomalous situation; `onset` is the first truly anomalous step (None: not yet).

    `obstacle` is what the episode adds to the world (world frame); unlike the canopy's leaves,
    the robot does not bend it out of the way ahead of its front, only crushes what its body
    covers. `reset_after`: the operator repositions the robot when the episode is done.
    """

    event: str
    hold_steps: int
    obstacle: Primitives = field(default_factory=Primitives.empty)
    onset: int | None = None
    done: bool = False
    reset_after: bool = True
    # Held by a row or an obstacle, the robot keeps driving into it (loaded motors, slipping
    # wheels) until the navigation gives up and stops the motors this many steps after the
    # onset (None: it never does before the operator's reset). Same for every held robot.
    stop_after: int | None = None

    def command(self, step: int, robot: Robot, spacing: float, cruise: float) -> Command:
        raise NotImplementedError

    def _drive(self, step: int, cruise: float) -> float:
        """The speed commanded while held: cruise until the navigation stops the motors."""
        given_up = self.onset is not None and self.stop_after is not None
        return 0.0 if given_up and step - self.onset >= self.stop_after else cruise

    def _hold(self, step: int) -> None:
        if self.onset is not None and step - self.onset + 1 >= self.hold_steps:
            self.done = True


@dataclass
class RowCollision(Episode):
    """The heading drifts until a front corner crashes into a row; the stems there stop the body,
    the motors slow or stall under the load, and the plants the corner presses lean over the
    robot's front (`drape`, drawn at contact)."""

    side: int = 1
    drift_heading: float = 0.3
    push_depth: float = 0.1
    load: float = 1.0
    rng: np.random.Generator = field(default_factory=np.random.default_rng)

    def command(self, step: int, robot: Robot, spacing: float, cruise: float) -> Command:
        depth, side = row_penetration(robot, spacing)
        blocked = contact_block(depth, self.push_depth)
        if blocked >= HELD and self.onset is None:  # the annotator sees it held by the row
            self.onset = step
            self.obstacle = pressed_plants(self.rng, robot, side)
        self._hold(step)
        return Command(
            speed=self._drive(step, cruise),
            centre_offset=self.side * (0.5 * spacing + 0.4),
            max_heading=self.drift_heading,
            blocked=blocked,
            load=self.load,
        )


@dataclass
class Untraversable(Episode):
    """The robot drives on until its front meets the obstacle (it cannot tell weeds from canopy
    leaves), then stands against it, pushing with loaded motors until the navigation stops
    them, as against a row. The obstacle blocks the body where it lies in the band the body
    sweeps: a lodged plant slanting across the lane is met where it crosses the robot's path,
    not at its base by the row. Within a metre the navigation takes the obstacle's edge for a
    row's and veers toward the side it reads as more open (`dodge`, m off the centre line), so
    the robot often meets it off centre and at an angle; if that takes it past the obstacle
    untouched, nothing happened (no label, no reset)."""

    face_x: float = 0.0  # world x of the obstacle's nearest point: the navigation reacts to it
    stop_gap: float = 0.03  # contact: leaves at the face bend, the stems behind them hold
    push_depth: float = 0.1
    load: float = 1.0
    dodge: float = 0.0

    def __post_init__(self) -> None:
        self.points = sample_points(self.obstacle)

    def command(self, step: int, robot: Robot, spacing: float, cruise: float) -> Command:
        gap, behind = path_gap(self.points, robot)
        if gap < self.stop_gap and self.onset is None:
            self.onset = step
        if self.onset is None and behind:  # steered past it without touching it
            self.done, self.reset_after = True, False
        self._hold(step)
        blocked = contact_block(-gap, self.push_depth)
        ahead = self.face_x - (robot.x + 0.5 * robot.robot.body.length_m)
        return Command(
            speed=self._drive(step, cruise),
            centre_offset=self.dodge if ahead < DODGE_RANGE_M else 0.0,
            blocked=blocked,
            load=self.load,
        )


@dataclass
class Traversable(Episode):
    """A stone, clod or stem under one wheel track: when the front wheel meets it the robot stops
    or slows right down (the torque is not enough at first), then climbs over it slowly, one
    wheel dragging; the label spans the stop and the climb, until the rear wheel is over. The
    robot then drives on: no reset."""

    obstacle_x: float = 0.0
    lateral: float = 0.0
    stop_steps: int = 5
    stop_speed: float = 0.0
    climb_speed: float = 0.08
    drag: float = 0.5
    reset_after: bool = False

    def command(self, step: int, robot: Robot, spacing: float, cruise: float) -> Command:
        body, radius = robot.robot.body, robot.robot.encoders.wheel_radius_m
        half_base = 0.5 * WHEELBASE_FRACTION * body.length_m
        if self.onset is None and self.obstacle_x - (robot.x + half_base + radius) < 0.02:
            self.onset = step
        if self.onset is None:
            return Command(speed=cruise)
        if self.obstacle_x < robot.x - half_base - radius:  # the rear wheel is over it
            self.done = True
        left = self.lateral > robot.y  # obstacle under the left wheel (y to the left)
        stopped = step - self.onset < self.stop_steps
        drag = 0.5 * self.drag if stopped else self.drag
        return Command(
            speed=self.stop_speed if stopped else self.climb_speed,
            left_drag=drag if left else 0.0,
            right_drag=0.0 if left else drag,
        )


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
