"""What an episode adds to the world, and where it meets the robot.

The obstacles of the anomalous situations (anomalies.py) as geometric primitives in the scan plane
(world frame): a weed mass or a lodged plant across the lane (untraversable), the plants a row
collision presses against the robot, a stone, clod or stem on the ground (traversable); and
`path_gap`, how far the robot's front is from the part of an obstacle in its path.
"""

from __future__ import annotations

import math

import numpy as np

from svae_lab.simulate.field import Primitives, leaves_from
from svae_lab.simulate.motion import Robot


def sample_points(obstacle: Primitives, spacing_m: float = 0.02) -> np.ndarray:
    """(N, 3) points (x, y, radius) covering an obstacle's circles and segments (its frame)."""
    parts = [obstacle.circles]
    for x0, y0, x1, y1 in obstacle.segments:
        t = np.linspace(0.0, 1.0, max(2, int(math.hypot(x1 - x0, y1 - y0) / spacing_m) + 1))
        parts.append(np.stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0), np.zeros_like(t)], axis=1))
    return np.concatenate(parts)


def path_gap(points: np.ndarray, robot: Robot) -> tuple[float, bool]:
    """How far (m) the robot's front is from the nearest obstacle point in the band its body
    sweeps (negative: pushed into it; inf: nothing in its path), and whether the whole
    obstacle lies behind its rear."""
    body = robot.robot.body
    c, s = math.cos(robot.heading), math.sin(robot.heading)
    dx, dy = points[:, 0] - robot.x, points[:, 1] - robot.y
    along, lateral = c * dx + s * dy, -s * dx + c * dy
    radius = points[:, 2]
    in_path = (np.abs(lateral) < 0.5 * body.width_m + radius) & (along + radius > 0)
    gap = (
        float((along - radius)[in_path].min()) - 0.5 * body.length_m if in_path.any() else math.inf
    )
    return gap, bool(points.size) and float((along + radius).max()) < -0.5 * body.length_m


def weed_mass(rng: np.random.Generator, x: float, width: float) -> Primitives:
    """Weeds or a lodged tangle wider than the robot: short leaves and thin stems in an ellipse."""
    depth = rng.uniform(0.1, 0.3)
    centre = rng.normal(0.0, 0.1)
    n = int(rng.integers(30, 61))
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
    return Primitives(stems[rng.random(k) < 0.75], leaves[rng.random(n) < 0.85])


def lodged_plant(rng: np.random.Generator, x: float, spacing: float) -> Primitives:
    """A plant fallen from one row across the lane, leaves on its stem."""
    side = 1.0 if rng.random() < 0.5 else -1.0
    angle = -side * rng.uniform(math.radians(40), math.radians(85))  # across, leaning forward
    length = rng.uniform(0.9, 1.3) * spacing
    stem = leaves_from(
        np.array([x]), np.array([side * 0.5 * spacing]), np.array([angle]), np.array([length])
    )
    n = int(rng.integers(10, 20))
    along = rng.uniform(0.1, 1.0, n) * length
    leaves = leaves_from(
        x + along * math.cos(angle),
        side * 0.5 * spacing + along * math.sin(angle),
        rng.uniform(0, 2 * math.pi, n),
        rng.uniform(0.1, 0.3, n),
    )
    segments = np.concatenate([stem[rng.random(1) < 0.85], leaves[rng.random(n) < 0.7]])
    return Primitives(np.zeros((0, 3)), segments)


def pressed_plants(rng: np.random.Generator, robot: Robot, side: int) -> Primitives:
    """The plants of the row a front corner crashes into, as they lie against the robot (world
    frame): leaves across part of its front, a few cm ahead, from the corner toward the middle,
    and stems and leaves pressed along its side (the canopy the body pushes aside is dropped)."""
    body = robot.robot.body
    n = int(rng.integers(3, 9))
    x = 0.5 * body.length_m + rng.uniform(0.01, 0.1, n)
    y = side * (0.5 * body.width_m + rng.uniform(-0.03, 0.08, n))
    angle = -side * (math.pi / 2 - rng.uniform(0.0, 0.7, n))
    front = leaves_from(x, y, angle, rng.uniform(0.12, 0.4, n))
    m = int(rng.integers(3, 8))
    along = rng.uniform(-0.3, 0.5, m) * body.length_m
    beside = side * (0.5 * body.width_m + rng.uniform(0.03, 0.08, m))
    alongside = leaves_from(along, beside, rng.normal(0.0, 0.25, m), rng.uniform(0.1, 0.25, m))
    local = np.concatenate([front, alongside])
    local = local[rng.random(len(local)) < 0.85]
    c, s = math.cos(robot.heading), math.sin(robot.heading)
    world = np.empty_like(local)
    for k in (0, 2):
        world[:, k] = robot.x + c * local[:, k] - s * local[:, k + 1]
        world[:, k + 1] = robot.y + s * local[:, k] + c * local[:, k + 1]
    return Primitives(np.zeros((0, 3)), world)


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
