"""Scanners that publish one revolution as several `LaserScan` messages: fragments → whole scans.

    assembler = ScanAssembler(robot)                     # robot.ros.scan_fragments: assemble
    for message in fragments:                            # in arrival order
        for scan in assembler.push(stamp_ns, message.angle_min, message.angle_increment,
                                   message.ranges, message.range_min, message.range_max, where):
            ...                                          # one AssembledScan per revolution
    assembler.dropped                                    # incomplete revolutions left out

Safety laser scanners (Pilz PSENscan and others with fragmented output) publish each revolution
as consecutive fragments: a PSENscan's 30 ms revolution is 6 messages starting at −137.5°,
−87.5°, …, 112.5°, 500 beams each but 250 in the last. The assembler knows no transport: the bag
importer (`svae_lab.data.bags`) and the ROS node push the same messages and get the same scans.

- A revolution starts with the fragment whose first beam is the robot's `lidar.angle_min_deg`;
  each next fragment must start one `angle_increment` after the last beam so far (contiguous,
  same increment). The revolution is complete, and returned by `push`, when its beams cover the
  robot's field of view (`lidar.n_beams` beams); its stamp is its first fragment's.
- Dropped and counted in `dropped`: the fragments before the first revolution start (recording
  began mid-revolution), and a revolution cut by a gap (no fragment for longer than one
  revolution, `1 / lidar.rate_hz`) or by a new revolution start.
- Errors (`BagError`, naming `where`): a fragment that overlaps the beams before it, one that
  leaves beams out without a gap in time (a fragment lost by the driver), a change of increment,
  and beams beyond the field of view. The revolution is then abandoned (not counted in
  `dropped`: the error reported it), and `push` goes on at the next revolution start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from svae_lab.core.robot import RobotConfig
from svae_lab.data.ros_messages import ANGLE_TOLERANCE_RAD, BagError

SCAN_FRAGMENTS = ("single", "assemble")
"""`ros.scan_fragments`: one message per revolution, or fragments joined by `ScanAssembler`."""


@dataclass
class AssembledScan:
    """One revolution joined from its fragments (what one `LaserScan` would have held).

    `range_min` and `range_max` are per beam, each its fragment's, so REP 117's reading
    (`ros_messages.scan_ranges`) applies to the whole scan at once.
    """

    stamp_ns: int  # the first fragment's header.stamp
    angle_min: float  # rad, the first fragment's
    angle_increment: float  # rad
    ranges: np.ndarray  # (H,) float32, as published
    range_min: np.ndarray  # (H,) float32
    range_max: np.ndarray  # (H,) float32
    origin: object  # what the caller gave with the first fragment (e.g. its message index)


class ScanAssembler:
    """Joins consecutive `LaserScan` fragments into one scan per revolution (module docstring).

    Args:
        robot: Its `lidar` gives the revolution's first angle, beam count and period.
    """

    def __init__(self, robot: RobotConfig) -> None:
        self.angle_min = float(np.deg2rad(robot.lidar.angle_min_deg))
        self.n_beams = robot.lidar.n_beams
        self.max_gap_ns = 1e9 / robot.lidar.rate_hz
        self.dropped = 0
        self._parts: list[tuple[np.ndarray, float, float]] = []  # ranges, range_min, range_max
        self._first: tuple[int, float, float, object] | None = (
            None  # stamp, angle, increment, origin
        )
        self._count = 0  # beams collected
        self._last_stamp_ns: int | None = None
        self._in_orphans = False  # inside fragments whose revolution start was not seen

    def push(
        self,
        stamp_ns: int,
        angle_min: float,
        angle_increment: float,
        ranges: np.ndarray,
        range_min: float,
        range_max: float,
        where: str,
        origin: object = None,
    ) -> list[AssembledScan]:
        """Add one fragment (in arrival order); returns the revolutions it completes (0 or 1).

        `where` names the fragment in errors; `origin` is handed back with its revolution.
        """
        ranges = np.asarray(ranges, dtype=np.float32)
        gap = self._last_stamp_ns is not None and stamp_ns - self._last_stamp_ns > self.max_gap_ns
        self._last_stamp_ns = stamp_ns
        starts = abs(angle_min - self.angle_min) <= ANGLE_TOLERANCE_RAD
        if self._first is not None and (starts or gap):
            self._drop()  # cut short by a new start or a gap in time
        if starts:
            self._first = (stamp_ns, angle_min, angle_increment, origin)
            self._in_orphans = False
        elif self._first is None:
            if gap or not self._in_orphans:
                self.dropped += 1  # the tail of a revolution whose start was not recorded
            self._in_orphans = True
            return []
        try:
            if not starts:
                self._check_follows(angle_min, angle_increment, where)
            if self._count + len(ranges) > self.n_beams:
                raise BagError(
                    f"{where}: the fragment's {len(ranges)} beams end beyond the field of view "
                    f"({self.n_beams} beams from {np.rad2deg(self.angle_min):.6g}°, "
                    f"{self._count} so far)"
                )
        except BagError:
            # A caller that goes on (the ROS node) resumes at the next revolution start.
            self._reset()
            self._in_orphans = True
            raise
        self._parts.append((ranges, float(range_min), float(range_max)))
        self._count += len(ranges)
        if self._count < self.n_beams:
            return []
        return [self._complete()]

    def _check_follows(self, angle_min: float, angle_increment: float, where: str) -> None:
        _, first_angle, increment, _ = self._first
        if abs(angle_increment - increment) > ANGLE_TOLERANCE_RAD / max(self.n_beams, 1):
            raise BagError(
                f"{where}: angle_increment {angle_increment:.7g} rad differs from the "
                f"revolution's {increment:.7g} rad"
            )
        expected = first_angle + self._count * increment
        apart = (angle_min - expected) / increment  # in beams
        if abs(apart) * increment <= ANGLE_TOLERANCE_RAD:
            return
        degrees, expected_degrees = np.rad2deg(angle_min), np.rad2deg(expected)
        if apart < 0:
            raise BagError(
                f"{where}: the fragment starts at {degrees:.6g}°, overlapping the revolution's "
                f"beams up to {np.rad2deg(expected - increment):.6g}° ({-apart:.0f} beams)"
            )
        raise BagError(
            f"{where}: the fragment starts at {degrees:.6g}° but the revolution so far ends "
            f"before {expected_degrees:.6g}°: {apart:.0f} beams missing (a fragment lost?)"
        )

    def _drop(self) -> None:
        self.dropped += 1
        self._reset()

    def _reset(self) -> None:
        self._parts, self._first, self._count = [], None, 0

    def _complete(self) -> AssembledScan:
        stamp_ns, angle_min, increment, origin = self._first
        sizes = [len(part[0]) for part in self._parts]
        scan = AssembledScan(
            stamp_ns=stamp_ns,
            angle_min=angle_min,
            angle_increment=increment,
            ranges=np.concatenate([part[0] for part in self._parts]),
            range_min=np.repeat(np.float32([part[1] for part in self._parts]), sizes),
            range_max=np.repeat(np.float32([part[2] for part in self._parts]), sizes),
            origin=origin,
        )
        self._reset()
        return scan
