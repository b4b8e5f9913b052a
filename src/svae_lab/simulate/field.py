"""The crop field as geometric primitives in the scan plane: stems (circles) and leaves (segments).

World frame: the robot's lane is centred on y = 0 and runs along +x; crop rows stand at
y = ±(k − ½)·spacing. Each row is a line of stems every 0.15–0.25 m (with gaps) whose leaves,
crossing the scan plane along the row, make it a nearly opaque wall; some leaves hang into the
lane and close it a metre or two ahead; weeds and leaf curtains add clutter close to the sensor.
The field is generated lazily in blocks as the robot drives on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from svae_lab.simulate.simulator_config import FieldConfig

BLOCK_M = 8.0  # field generated this far ahead at a time
MAX_HALF_EXTENT_M = 0.7  # no primitive reaches farther than this from its sort key


@dataclass
class Primitives:
    """Circles (N, 3) = (cx, cy, r) and segments (M, 4) = (x0, y0, x1, y1), in one frame."""

    circles: np.ndarray
    segments: np.ndarray

    @classmethod
    def empty(cls) -> Primitives:
        return cls(np.zeros((0, 3)), np.zeros((0, 4)))

    @classmethod
    def concat(cls, parts: list[Primitives]) -> Primitives:
        return cls(
            np.concatenate([p.circles for p in parts] or [np.zeros((0, 3))]),
            np.concatenate([p.segments for p in parts] or [np.zeros((0, 4))]),
        )

    def to_sensor(self, x: float, y: float, heading: float) -> Primitives:
        """World → sensor frame of a LiDAR at (x, y) looking along `heading`."""
        c, s = math.cos(heading), math.sin(heading)

        def rotate(px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            dx, dy = px - x, py - y
            return c * dx + s * dy, -s * dx + c * dy

        cx, cy = rotate(self.circles[:, 0], self.circles[:, 1])
        x0, y0 = rotate(self.segments[:, 0], self.segments[:, 1])
        x1, y1 = rotate(self.segments[:, 2], self.segments[:, 3])
        return Primitives(
            np.stack([cx, cy, self.circles[:, 2]], axis=1), np.stack([x0, y0, x1, y1], axis=1)
        )

    def outside_box(self, x_lo: float, x_hi: float, half_width: float) -> Primitives:
        """Drop what lies in the box (sensor frame): plants the robot's body pushes aside."""

        def inside(px: np.ndarray, py: np.ndarray) -> np.ndarray:
            return (px > x_lo) & (px < x_hi) & (np.abs(py) < half_width)

        seg = self.segments
        pushed = (
            inside(seg[:, 0], seg[:, 1])
            | inside(seg[:, 2], seg[:, 3])
            | inside(0.5 * (seg[:, 0] + seg[:, 2]), 0.5 * (seg[:, 1] + seg[:, 3]))
        )
        circles = self.circles[~inside(self.circles[:, 0], self.circles[:, 1])]
        return Primitives(circles, seg[~pushed])


def leaves_from(x: np.ndarray, y: np.ndarray, angle: np.ndarray, length: np.ndarray) -> np.ndarray:
    """(N, 4) segments starting at (x, y) with the given directions and lengths."""
    return np.stack([x, y, x + length * np.cos(angle), y + length * np.sin(angle)], axis=1)


class Field:
    """One run's field: rows `spacing` apart, generated on demand, queried near the robot."""

    def __init__(self, cfg: FieldConfig, spacing: float, rng: np.random.Generator) -> None:
        self.cfg, self.spacing, self.rng = cfg, spacing, rng
        self.x_end = -3.0
        self.circles = np.zeros((0, 3))
        self.segments = np.zeros((0, 4))
        self._circle_keys = np.zeros(0)
        self._segment_keys = np.zeros(0)

    def near(self, x: float, radius: float) -> Primitives:
        """World-frame primitives that may lie within `radius` of x (along the lane)."""
        while self.x_end < x + radius + MAX_HALF_EXTENT_M:
            self._grow()
        lo, hi = x - radius - MAX_HALF_EXTENT_M, x + radius + MAX_HALF_EXTENT_M
        c0, c1 = np.searchsorted(self._circle_keys, [lo, hi])
        s0, s1 = np.searchsorted(self._segment_keys, [lo, hi])
        return Primitives(self.circles[c0:c1], self.segments[s0:s1])

    def _grow(self) -> None:
        x0, x1 = self.x_end, self.x_end + BLOCK_M
        parts = [
            self._row(x0, x1, k, side) for k in range(self.cfg.rows_per_side) for side in (-1, 1)
        ]
        parts.append(self._weeds(x0, x1))
        parts.append(self._curtains(x0, x1))
        block = Primitives.concat(parts)
        circles = np.concatenate([self.circles, block.circles])
        segments = np.concatenate([self.segments, block.segments])
        c_keys = circles[:, 0]
        s_keys = 0.5 * (segments[:, 0] + segments[:, 2])
        c_order, s_order = np.argsort(c_keys, kind="stable"), np.argsort(s_keys, kind="stable")
        self.circles, self._circle_keys = circles[c_order], c_keys[c_order]
        self.segments, self._segment_keys = segments[s_order], s_keys[s_order]
        self.x_end = x1

    def _row(self, x0: float, x1: float, k: int, side: int) -> Primitives:
        cfg, rng = self.cfg, self.rng
        lo, hi = cfg.plant_spacing_m
        n = int((x1 - x0) / lo) + 2
        x = x0 + np.cumsum(rng.uniform(lo, hi, n))
        x = x[(x < x1) & (rng.random(n) >= cfg.gap_prob)]
        m = len(x)
        y = side * (k + 0.5) * self.spacing + rng.normal(0.0, cfg.row_scatter_m, m)
        stems = np.stack([x, y, rng.uniform(*cfg.stem_radius_m, m)], axis=1)
        # Leaves along the row, either way, tilted up to 40° off it: the row's wall.
        n_leaves = rng.integers(cfg.row_leaves_per_plant[0], cfg.row_leaves_per_plant[1] + 1, m)
        base = np.repeat(np.arange(m), n_leaves)
        along = rng.choice([0.0, math.pi], base.size) + rng.uniform(-0.7, 0.7, base.size)
        wall = leaves_from(x[base], y[base], along, rng.uniform(*cfg.row_leaf_length_m, base.size))
        # Leaves hanging into the lane(s) beside the row, up to 60° off the row's normal.
        hangs = rng.random(m) < cfg.lane_leaf_prob
        inward = np.where(rng.random(m) < 0.5, -1.0, 1.0) if k else np.full(m, -float(side))
        normal = np.where(inward > 0, math.pi / 2, -math.pi / 2)
        lane = leaves_from(
            x[hangs],
            y[hangs],
            normal[hangs] + rng.uniform(-1.05, 1.05, hangs.sum()),
            rng.uniform(*cfg.lane_leaf_length_m, hangs.sum()),
        )
        segments = np.concatenate([wall, lane])
        segments = segments[rng.random(len(segments)) < cfg.in_plane_prob]
        return Primitives(stems, segments)

    def _weeds(self, x0: float, x1: float) -> Primitives:
        cfg, rng = self.cfg, self.rng
        n = rng.poisson(cfg.weeds_per_m * (x1 - x0))
        x = rng.uniform(x0, x1, n)
        y = rng.uniform(-0.5, 0.5, n) * self.spacing
        weeds = leaves_from(x, y, rng.uniform(0, math.pi, n), rng.uniform(0.04, 0.15, n))
        return Primitives(np.zeros((0, 3)), weeds[rng.random(n) < 0.5])

    def _curtains(self, x0: float, x1: float) -> Primitives:
        """Dense leaves from both rows at about the same place: the lane closes right there."""
        cfg, rng = self.cfg, self.rng
        parts = []
        for x in rng.uniform(x0, x1, rng.poisson(cfg.leaf_curtains_per_m * (x1 - x0))):
            n = int(rng.integers(6, 13))
            side = np.where(rng.random(n) < 0.5, -1.0, 1.0)
            parts.append(
                leaves_from(
                    x + rng.normal(0.0, 0.12, n),
                    side * self.spacing / 2,
                    -side * math.pi / 2 + rng.uniform(-0.8, 0.8, n),
                    rng.uniform(0.25, 0.6, n),
                )
            )
        segments = np.concatenate(parts) if parts else np.zeros((0, 4))
        return Primitives(np.zeros((0, 3)), segments)
