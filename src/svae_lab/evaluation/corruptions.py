"""Test-time sensor faults applied to raw run logs, for robustness without retraining.

    faulty = corrupt(run, "blocked_sector", severity=0.1, robot=robot, seed=0)

Each corruption takes a `RunLog` (ranges in metres, +inf for no return; wheel speeds in m/s)
and returns a new one; the labels, times and resets are untouched, so the same scores apply.
The severity's unit depends on the fault:

| name | fault | severity |
|---|---|---|
| `beam_dropout` | beams return nothing (+inf), per beam and scan | share of beams |
| `blocked_sector` | mud: an arc centred straight ahead reads 0.05 m | share of field of view |
| `range_noise` | Gaussian noise on every return (clipped at 0) | std in m |
| `encoder_bias` | the left wheel encoder reads too fast by a constant | m/s |
| `frozen_encoder` | the left wheel encoder stops updating at the end | share of each run |
| `scan_delay` | each scan arrives k steps late against the encoders | k steps |

Severity 0 leaves the run as it is for every fault.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Callable

import numpy as np

from svae_lab.core.robot import RobotConfig
from svae_lab.data.runlog import RunLog

MUD_RANGE_M = 0.05
"""What a beam blocked by mud on the sensor window reads."""


def beam_dropout(run: RunLog, severity: float, robot: RobotConfig, rng) -> RunLog:
    ranges = run.ranges.copy()
    ranges[rng.random(ranges.shape) < severity] = np.inf
    return dataclasses.replace(run, ranges=ranges)


def blocked_sector(run: RunLog, severity: float, robot: RobotConfig, rng) -> RunLog:
    angles = np.asarray(robot.beam_angles_rad)
    field_of_view = angles.max() - angles.min()
    blocked = np.abs(angles) < severity * field_of_view / 2  # the arc, centred straight ahead
    ranges = run.ranges.copy()
    ranges[:, blocked] = MUD_RANGE_M
    return dataclasses.replace(run, ranges=ranges)


def range_noise(run: RunLog, severity: float, robot: RobotConfig, rng) -> RunLog:
    noise = rng.standard_normal(run.ranges.shape).astype(np.float32) * np.float32(severity)
    ranges = np.maximum(run.ranges + noise, 0.0).astype(np.float32)  # +inf stays +inf
    return dataclasses.replace(run, ranges=ranges)


def encoder_bias(run: RunLog, severity: float, robot: RobotConfig, rng) -> RunLog:
    v_left = (run.v_left + np.float32(severity)).astype(np.float32)
    return dataclasses.replace(run, v_left=v_left)


def frozen_encoder(run: RunLog, severity: float, robot: RobotConfig, rng) -> RunLog:
    first_frozen = int(np.floor((1.0 - severity) * run.n_steps))
    v_left = run.v_left.copy()
    if first_frozen < run.n_steps:
        v_left[first_frozen:] = v_left[max(first_frozen - 1, 0)]
    return dataclasses.replace(run, v_left=v_left)


def scan_delay(run: RunLog, severity: float, robot: RobotConfig, rng) -> RunLog:
    k = int(severity)
    source = np.maximum(np.arange(run.n_steps) - k, 0)
    return dataclasses.replace(run, ranges=run.ranges[source])


Corruption = Callable[[RunLog, float, RobotConfig, np.random.Generator], RunLog]
CORRUPTIONS: dict[str, Corruption] = {
    "beam_dropout": beam_dropout,
    "blocked_sector": blocked_sector,
    "range_noise": range_noise,
    "encoder_bias": encoder_bias,
    "frozen_encoder": frozen_encoder,
    "scan_delay": scan_delay,
}
SEVERITY_UNITS = {
    "beam_dropout": "share of beams",
    "blocked_sector": "share of the field of view",
    "range_noise": "std (m)",
    "encoder_bias": "m/s on the left wheel",
    "frozen_encoder": "share of each run",
    "scan_delay": "steps",
}


_SHARE = (lambda s: 0.0 <= s <= 1.0, "a share in [0, 1]")
SEVERITY_RULES: dict[str, tuple[Callable[[float], bool], str]] = {
    "beam_dropout": _SHARE,
    "blocked_sector": _SHARE,
    "range_noise": (lambda s: s >= 0.0, "a std in m >= 0"),
    "encoder_bias": (np.isfinite, "a finite speed in m/s"),
    "frozen_encoder": _SHARE,
    "scan_delay": (lambda s: np.isfinite(s) and s >= 0 and s == int(s), "a whole number >= 0"),
}
"""What each fault's severity may be, and how to say it."""


def check_fault(name: str, severity: float) -> None:
    """A ValueError unless `name` is a known fault and `severity` one of its values (the
    evaluation checks this before it reads anything)."""
    if name not in CORRUPTIONS:
        raise ValueError(f"unknown corruption {name!r}; known: {', '.join(CORRUPTIONS)}")
    allowed, rule = SEVERITY_RULES[name]
    if not allowed(float(severity)):
        raise ValueError(f"corruption {name}: severity is {rule}, got {severity}")


def corrupt(run: RunLog, name: str, severity: float, robot: RobotConfig, seed: int = 0) -> RunLog:
    """`run` with the fault `name` at `severity`; random faults are seeded by (seed, run id)."""
    check_fault(name, severity)
    rng = np.random.default_rng([seed, zlib.crc32(run.run_id.encode())])
    return CORRUPTIONS[name](run, float(severity), robot, rng)
