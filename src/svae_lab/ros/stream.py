"""What the detector node does with each message, without ROS (so that it is testable as is).

    stream = ScanStream(detector, robot)
    stream.on_wheel(stamp_ns, left, right)         # wheel message (stamp None: no header)
    stream.on_reset()                              # the operator's reset topic
    out = stream.on_scan(stamp_ns, ranges, angle_min, angle_increment, range_min, range_max)

Scans become steps as the bag importer makes them: the first, then each stamped at least one
system period (less half a scan period) after the last step; the scans between are skipped
(`on_scan` returns None), so a 40 Hz scanner is scored at the 5 Hz the model was trained at. A
step is one `Detector.step` with the inputs the importer would have written for it, so the
node's decisions on a played bag equal `svae_lab.predict` on the imported run:
- the ranges as `svae_lab.data.ros_messages.scan_ranges` reads them (REP 117), after the same
  geometry check; NaN is left to the bundle's `inputs.nan_ranges` policy (its default refuses the
  scan);
- the wheel speeds of the latest wheel message stamped at or before the scan (`wheel_alignment:
  latest`; a type without a header: the latest received), in m/s; none for a LiDAR-only robot
  (`ros.wheel_topic: null`), whose scans are scored alone;
- `t`: the scan's stamp, in seconds from the first scan (as the run log's `t`);
- `reset`: a reset message since the previous scan, or a gap in the scan stamps longer than
  `ros.reset_gap_s`. Stamps that go back (a bag played again) start a new run.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from svae_lab.core.robot import RobotConfig
from svae_lab.data.ros_messages import check_scan_geometry, scan_ranges, step_spacing_ns
from svae_lab.deploy.detector import Detector, StepOutput

WHEEL_HISTORY = 64  # wheel messages kept to find the one at or before a scan's stamp


class NoWheelSpeed(RuntimeError):
    """No wheel message has arrived yet; the scan cannot be scored."""


@dataclass(frozen=True)
class ScanResult:
    output: StepOutput
    t: float  # seconds from the first scan
    reset: bool


class ScanStream:
    """The node's state between messages (thread-safe: rospy calls back from several threads)."""

    def __init__(self, detector: Detector, robot: RobotConfig) -> None:
        if robot.has_wheel_speeds != detector.spec.wheel_speeds:
            takes = "takes wheel speeds" if detector.spec.wheel_speeds else "takes none"
            raise ValueError(
                f"robot '{robot.name}' ros.wheel_topic: {robot.ros.wheel_topic}, but bundle "
                f"{detector.bundle} {takes}"
            )
        self.detector, self.robot = detector, robot
        self.keep_nan = detector.spec.inputs.nan_ranges == "reject"
        self.wheel_scale = (
            robot.encoders.wheel_radius_m
            if robot.has_wheel_speeds and robot.ros.wheel_units == "rad/s"
            else 1.0
        )
        self._wheels: deque[tuple[int | None, float, float]] = deque(maxlen=WHEEL_HISTORY)
        self._lock = threading.Lock()
        self._reset_pending = False
        self._spacing_ns = step_spacing_ns(robot)
        self._start_ns: int | None = None
        self._last_ns: int | None = None

    def on_wheel(self, stamp_ns: int | None, left: float, right: float) -> None:
        with self._lock:
            self._wheels.append((stamp_ns, left * self.wheel_scale, right * self.wheel_scale))

    def on_reset(self) -> None:
        with self._lock:
            self._reset_pending = True

    def wheel_speeds(self, stamp_ns: int) -> tuple[float, float]:
        """The latest wheel speeds stamped at or before `stamp_ns` (m/s)."""
        with self._lock:
            if not self._wheels:
                raise NoWheelSpeed(f"no message on {self.robot.ros.wheel_topic} yet")
            chosen = self._wheels[-1]
            for wheel in reversed(self._wheels):
                if wheel[0] is None or wheel[0] <= stamp_ns:
                    chosen = wheel
                    break
            return chosen[1], chosen[2]

    def on_scan(
        self,
        stamp_ns: int,
        ranges: np.ndarray,
        angle_min: float,
        angle_increment: float,
        range_min: float,
        range_max: float,
        where: str = "scan",
    ) -> ScanResult | None:
        """Score one scan, or None for a scan between two steps. Raises BagError (geometry),
        NoWheelSpeed or ScanError (bad values). `range_min` and `range_max` are numbers, or one
        per beam (a scan joined from fragments, `scan_fragments.AssembledScan`)."""
        beams = check_scan_geometry(len(ranges), angle_min, angle_increment, self.robot, where)
        with self._lock:
            last_ns = self._last_ns
        if last_ns is not None and 0 < stamp_ns - last_ns < self._spacing_ns:
            return None
        limits = [_of_beams(limit, beams) for limit in (range_min, range_max)]
        scan = scan_ranges(np.asarray(ranges, dtype=np.float32)[beams], *limits, self.keep_nan)
        v_left = v_right = None
        if self.robot.has_wheel_speeds:
            v_left, v_right = self.wheel_speeds(stamp_ns)
        with self._lock:
            new_run = self._last_ns is None or stamp_ns <= self._last_ns
            gap = not new_run and stamp_ns - self._last_ns > self.robot.ros.reset_gap_s * 1e9
            reset = self._reset_pending or gap
        if new_run:
            self.detector.clear()
            start_ns = stamp_ns
        else:
            start_ns = self._start_ns
        t = (stamp_ns - start_ns) / 1e9
        output = self.detector.step(scan, v_left, v_right, t=t, reset=reset and not new_run)
        with self._lock:  # only a scored scan moves the stream on (a refused one leaves no trace)
            self._start_ns, self._last_ns = start_ns, stamp_ns
            self._reset_pending = False
        return ScanResult(output, t, reset)


def _of_beams(limit: float | np.ndarray, beams: slice) -> float | np.ndarray:
    """A scan's `range_min` or `range_max` for the beams kept: a number as is, or its slice."""
    return limit[beams] if np.ndim(limit) else limit
