"""Vectorised 2-D ray casting of one LiDAR scan against circles and line segments.

    ranges = cast_scan(circles, segments, beams, max_range_m=30.0)   # (H,) metres, +inf = miss

Everything is in the sensor frame: the LiDAR at the origin, x straight ahead, y to the left,
beam k at `beams.angle_min_rad + k · beams.increment_rad` (the ROS `LaserScan` convention).

Testing every beam against every primitive costs H × N per scan (1080 × ~600 here), which is
too slow for a 25 000-step benchmark. Instead each primitive is turned into the few beams its
angular extent covers, and only those (beam, primitive) pairs are intersected; the nearest hit
per beam wins via `np.minimum.at`. That is exact: a beam can only hit a primitive inside the
primitive's angular extent as seen from the origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from svae_lab.core.robot import RobotConfig

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class BeamGeometry:
    """Evenly spaced beams: `n_beams` from `angle_min_rad` in steps of `increment_rad`."""

    angle_min_rad: float
    increment_rad: float
    n_beams: int

    @classmethod
    def for_robot(cls, robot: RobotConfig) -> BeamGeometry:
        return cls(
            angle_min_rad=math.radians(robot.lidar.angle_min_deg),
            increment_rad=math.radians(robot.lidar.angle_increment_deg),
            n_beams=robot.lidar.n_beams,
        )

    @property
    def n_full_turn(self) -> int:
        """Beam slots in a full turn (indices ≥ n_beams lie outside the field of view)."""
        return int(round(TWO_PI / self.increment_rad))


def _beam_pairs(
    lo_rad: np.ndarray, span_rad: np.ndarray, beams: BeamGeometry
) -> tuple[np.ndarray, np.ndarray]:
    """Each primitive's angular interval [lo, lo + span] → (primitive index, beam index) pairs."""
    inc = beams.increment_rad
    relative = np.mod(lo_rad - beams.angle_min_rad, TWO_PI)  # (N,)
    first = np.ceil(relative / inc - 1e-9).astype(np.int64)
    last = np.floor((relative + span_rad) / inc + 1e-9).astype(np.int64)
    counts = np.maximum(last - first + 1, 0)
    total = int(counts.sum())
    primitive = np.repeat(np.arange(len(lo_rad)), counts)  # (P,)
    offsets = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    beam = np.mod(first[primitive] + offsets, beams.n_full_turn)
    inside = beam < beams.n_beams
    return primitive[inside], beam[inside]


def _circle_hits(circles: np.ndarray, beams: BeamGeometry) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) circles (cx, cy, r) → (beam index, distance) of every hit."""
    cx, cy, r = circles[:, 0], circles[:, 1], circles[:, 2]
    dist_sq = cx * cx + cy * cy
    outside = dist_sq > r * r  # a sensor inside a primitive sees nothing of it
    cx, cy, r, dist_sq = cx[outside], cy[outside], r[outside], dist_sq[outside]
    half = np.arcsin(np.minimum(r / np.sqrt(dist_sq), 1.0))
    primitive, beam = _beam_pairs(np.arctan2(cy, cx) - half, 2.0 * half, beams)
    theta = beams.angle_min_rad + beam * beams.increment_rad
    # Ray p = t·d meets |p − c| = r at t = b − sqrt(b² − (|c|² − r²)) with b = d·c.
    b = cx[primitive] * np.cos(theta) + cy[primitive] * np.sin(theta)
    disc = b * b - (dist_sq[primitive] - r[primitive] ** 2)
    t = b - np.sqrt(np.maximum(disc, 0.0))
    hit = (disc >= 0.0) & (t > 0.0)
    return beam[hit], t[hit]


def _segment_hits(segments: np.ndarray, beams: BeamGeometry) -> tuple[np.ndarray, np.ndarray]:
    """(M, 4) segments (x0, y0, x1, y1) → (beam index, distance) of every hit."""
    x0, y0, x1, y1 = segments.T
    phi0 = np.arctan2(y0, x0)
    # Signed angle from the first end to the second, in (−π, π]: the segment's angular extent.
    delta = np.mod(np.arctan2(y1, x1) - phi0 + math.pi, TWO_PI) - math.pi
    primitive, beam = _beam_pairs(phi0 + np.minimum(delta, 0.0), np.abs(delta), beams)
    theta = beams.angle_min_rad + beam * beams.increment_rad
    dx, dy = np.cos(theta), np.sin(theta)
    px, py = x0[primitive], y0[primitive]
    ex, ey = x1[primitive] - px, y1[primitive] - py
    # Solve t·d = p + u·e: t = (p × e) / (d × e), u = (p × d) / (d × e).
    denom = dx * ey - dy * ex
    safe = np.where(np.abs(denom) < 1e-12, 1e-12, denom)
    t = (px * ey - py * ex) / safe
    u = (px * dy - py * dx) / safe
    hit = (np.abs(denom) >= 1e-12) & (t > 0.0) & (u >= -1e-9) & (u <= 1.0 + 1e-9)
    return beam[hit], t[hit]


def cast_scan(
    circles: np.ndarray,
    segments: np.ndarray,
    beams: BeamGeometry,
    max_range_m: float = math.inf,
) -> np.ndarray:
    """Distance to the nearest primitive along every beam.

    Args:
        circles: (N, 3) float, (cx, cy, r) in the sensor frame.
        segments: (M, 4) float, (x0, y0, x1, y1) in the sensor frame.
        beams: the scanner's beam angles.
        max_range_m: hits beyond this are misses.

    Returns:
        (H,) float64 ranges in metres; +inf where a beam hits nothing within `max_range_m`.
    """
    ranges = np.full(beams.n_beams, np.inf)
    for hits in (
        _circle_hits(np.asarray(circles, dtype=np.float64).reshape(-1, 3), beams),
        _segment_hits(np.asarray(segments, dtype=np.float64).reshape(-1, 4), beams),
    ):
        beam, distance = hits
        if beam.size:
            np.minimum.at(ranges, beam, distance)
    ranges[ranges > max_range_m] = np.inf
    return ranges
