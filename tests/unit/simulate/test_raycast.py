"""Ray casting against shapes whose distances are known exactly."""

import math

import numpy as np
import pytest

from svae_lab.core.robot import load_robot
from svae_lab.simulate.raycast import BeamGeometry, cast_scan

NO_CIRCLES = np.zeros((0, 3))
NO_SEGMENTS = np.zeros((0, 4))


@pytest.fixture(scope="module")
def beams() -> BeamGeometry:
    return BeamGeometry.for_robot(load_robot("terrasentia"))


def beam_at(beams: BeamGeometry, angle_deg: float) -> int:
    return int(round((math.radians(angle_deg) - beams.angle_min_rad) / beams.increment_rad))


def test_circle_straight_ahead(beams):
    ranges = cast_scan(np.array([[1.0, 0.0, 0.1]]), NO_SEGMENTS, beams)
    assert ranges[beam_at(beams, 0.0)] == pytest.approx(0.9, abs=1e-12)
    # Beam at angle θ meets the circle at b − sqrt(b² − (|c|² − r²)), b = cos θ.
    k = beam_at(beams, 3.0)
    b = math.cos(math.radians(3.0))
    assert ranges[k] == pytest.approx(b - math.sqrt(b * b - (1.0 - 0.01)), abs=1e-12)
    # Half-width of the circle as seen from the origin: asin(0.1) ≈ 5.74°.
    assert np.isinf(ranges[beam_at(beams, 6.0)])
    hit = np.flatnonzero(np.isfinite(ranges))
    assert hit.size == 2 * int(math.degrees(math.asin(0.1)) / 0.25) + 1


def test_segment_at_an_angle(beams):
    # The line x + y = 1 from (1, 0) to (0, 1): beam θ hits it at 1 / (cos θ + sin θ).
    ranges = cast_scan(NO_CIRCLES, np.array([[1.0, 0.0, 0.0, 1.0]]), beams)
    for angle in (0.0, 10.0, 45.0, 80.0, 90.0):
        rad = math.radians(angle)
        expected = 1.0 / (math.cos(rad) + math.sin(rad))
        assert ranges[beam_at(beams, angle)] == pytest.approx(expected, abs=1e-9)
    assert np.isinf(ranges[beam_at(beams, -1.0)])
    assert np.isinf(ranges[beam_at(beams, 91.0)])


def test_miss_is_inf(beams):
    behind = np.array([[-1.0, 0.0, 0.1]])  # outside the 270° field of view
    ranges = cast_scan(behind, np.array([[5.0, -1.0, 5.0, 1.0]]), beams, max_range_m=3.0)
    assert np.isinf(ranges).all()


def test_nearest_of_two(beams):
    circles = np.array([[2.0, 0.0, 0.2], [1.0, 0.0, 0.05]])
    segments = np.array([[1.5, -1.0, 1.5, 1.0]])
    ranges = cast_scan(circles, segments, beams)
    assert ranges[beam_at(beams, 0.0)] == pytest.approx(0.95, abs=1e-12)
    rad = math.radians(20.0)
    assert ranges[beam_at(beams, 20.0)] == pytest.approx(1.5 / math.cos(rad), abs=1e-9)


def test_full_turn_scanner_wraps_behind():
    beams = BeamGeometry.for_robot(load_robot("orchard_scout"))  # 720 beams over 360°
    ranges = cast_scan(np.array([[-1.0, 0.0, 0.1]]), NO_SEGMENTS, beams)
    assert beams.n_beams == 720
    assert ranges[0] == pytest.approx(0.9, abs=1e-12)  # beam 0 points at −180°
    assert np.isfinite(ranges[-5:]).all()  # the circle straddles ±180°
