"""ROS 2's conventions on DDS: topic names, QoS profiles, the domain, a loopback-only config.

    participant = DomainParticipant(domain_id())           # ROS_DOMAIN_ID, as ROS 2 reads it
    reader = subscribe(participant, "/scan", LaserScan, scan_qos(1))  # DDS topic "rt/scan"

A ROS 2 topic `/a/b` is the DDS topic `rt/a/b`. The QoS are those a ROS 2 user expects of a
detector: the scan subscription best-effort with a depth of 1, so that it matches a driver's
sensor-data (best-effort) publisher and a default (reliable) one alike and always scores the
newest scan (a deeper one for a scanner that publishes fragments, `scan_qos`, since each
fragment is needed); the wheel subscription best-effort with a depth of 10 for the same reason; the
reset subscription reliable (an operator's reset must not be lost; `ros2 topic pub` is reliable);
the outputs reliable with a depth of 10, ROS 2's default profile. Durability is volatile
everywhere, as in ROS 2's defaults.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable

from cyclonedds.core import (
    InstanceState,
    Policy,
    Qos,
    ReadCondition,
    SampleState,
    ViewState,
    WaitSet,
)
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader, InvalidSample
from cyclonedds.topic import Topic
from cyclonedds.util import duration


def scan_qos(depth: int) -> Qos:
    """The scan subscription's QoS, keeping the last `depth` scans (1: only the newest)."""
    return Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(depth))


WHEEL_QOS = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(10))
RELIABLE = Policy.Reliability.Reliable(duration(milliseconds=100))  # a write blocks at most so
RESET_QOS = Qos(RELIABLE, Policy.History.KeepLast(10))
OUTPUT_QOS = Qos(RELIABLE, Policy.History.KeepLast(10))
MAX_DOMAIN_ID = 232  # the largest ROS_DOMAIN_ID ROS 2 allows on Linux (its port ranges)
LOOPBACK_URI = (
    "<CycloneDDS><Domain Id='any'><General><Interfaces>"
    "<NetworkInterface address='127.0.0.1'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
)
"""A CYCLONEDDS_URI that keeps a participant on loopback: unicast discovery of the participants
on this machine, nothing sent to or received from another (the demo's and the tests')."""


class DdsError(RuntimeError):
    """The DDS side is misconfigured or a peer did not appear; the message says which."""


def domain_id(environ: dict[str, str] | None = None) -> int:
    """The domain of `ROS_DOMAIN_ID` (0 when unset or empty, as in ROS 2)."""
    value = (os.environ if environ is None else environ).get("ROS_DOMAIN_ID", "").strip()
    if not value:
        return 0
    if not value.isdigit() or int(value) > MAX_DOMAIN_ID:
        raise DdsError(f"ROS_DOMAIN_ID={value!r}: expected an integer from 0 to {MAX_DOMAIN_ID}")
    return int(value)


def dds_topic(name: str) -> str:
    """The DDS topic of the ROS 2 topic `name` (`/scan` or `scan` → `rt/scan`)."""
    stripped = name.strip("/")
    if not stripped or "//" in stripped or " " in stripped:
        raise DdsError(f"topic {name!r}: expected a ROS topic name like /scan or /robot/scan")
    return f"rt/{stripped}"


def subscribe(participant: DomainParticipant, name: str, kind: type, qos: Qos) -> DataReader:
    return DataReader(participant, Topic(participant, dds_topic(name), kind), qos=qos)


def advertise(participant: DomainParticipant, name: str, kind: type, qos: Qos) -> DataWriter:
    return DataWriter(participant, Topic(participant, dds_topic(name), kind), qos=qos)


def take(reader: DataReader, n: int) -> list:
    """Up to `n` messages `reader` holds, without the notices of a writer gone (no data)."""
    return [sample for sample in reader.take(N=n) if not isinstance(sample, InvalidSample)]


def waitset_on(participant: DomainParticipant, readers: Iterable[DataReader]) -> WaitSet:
    """A wait set that wakes when any of `readers` holds a sample."""
    waitset = WaitSet(participant)
    any_sample = SampleState.Any | ViewState.Any | InstanceState.Any
    for reader in readers:
        waitset.attach(ReadCondition(reader, any_sample))
    return waitset


def wait_until(condition: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll `condition` (discovery on loopback takes tens of milliseconds) or raise DdsError."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise DdsError(f"timed out after {timeout:g} s {what}")
        time.sleep(0.02)
