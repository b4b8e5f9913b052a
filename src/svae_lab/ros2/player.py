"""Play a ROS 2 bag's topics over DDS, as `ros2 bag play` does, from a plain Cyclone participant.

    python -m svae_lab.ros2.player BAG --topics /scan /wheels [--rate 1] [--delay 0.5]
                                   [--wait-for-subscribers] [--published published.csv]

Each message goes out at its log time (relative to the first, divided by `--rate`) on the DDS
topic of its ROS 2 topic (`rt/...`), reliable with a depth of 10 (`ros2 bag play`'s default). The
bag's CDR bytes are not re-encoded by the project: Cyclone's type of the message
(`ros2/messages.py`) reads them and writes that sample. `--wait-for-subscribers` waits until
every played topic has a matched subscriber; `--published` writes, for each message, its topic,
its `header.stamp` (ns; empty without a header) and the CLOCK_MONOTONIC time (ns) just before
it was written, which another process on the machine can compare with its own clock.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from cyclonedds.domain import DomainParticipant

from svae_lab.data.ros_messages import stamp_ns
from svae_lab.ros2 import dds
from svae_lab.ros2.messages import TYPES

MATCH_TIMEOUT_S = 30.0


def play(
    bag: Path,
    topics: list[str],
    rate: float = 1.0,
    delay: float = 0.0,
    wait_for_subscribers: bool = False,
    published: Path | None = None,
) -> int:
    """Play `topics` of `bag`; return how many messages were written."""
    from rosbags.rosbag2 import Reader

    participant = DomainParticipant(dds.domain_id())
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic in topics]
        missing = sorted(set(topics) - {c.topic for c in connections})
        if len(missing) == len(set(topics)):
            raise dds.DdsError(f"{bag}: none of {missing} (topics: {sorted(reader.topics)})")
        if missing:  # as `ros2 bag play --topics`: a run without resets has no reset topic
            print(f"{bag} has no messages on {missing}; playing the others", file=sys.stderr)
        writers, kinds = {}, {}
        for connection in connections:
            if connection.msgtype not in TYPES:
                raise dds.DdsError(
                    f"{bag}: topic {connection.topic} is {connection.msgtype}; the player "
                    f"plays {sorted(TYPES)}"
                )
            kinds[connection.topic] = TYPES[connection.msgtype]
            writers[connection.topic] = dds.advertise(
                participant, connection.topic, kinds[connection.topic], dds.OUTPUT_QOS
            )
        if wait_for_subscribers:
            dds.wait_until(
                lambda: all(w.get_matched_subscriptions() for w in writers.values()),
                MATCH_TIMEOUT_S,
                f"waiting for subscribers of {sorted(writers)}",
            )
        time.sleep(delay)
        log = open(published, "w", buffering=1 << 16) if published else None
        if log:
            log.write("topic,stamp_ns,published_ns\n")
        count, first_ns, start = 0, None, time.monotonic()
        for connection, log_ns, raw in reader.messages(connections=connections):
            message = kinds[connection.topic].deserialize(bytes(raw))
            first_ns = log_ns if first_ns is None else first_ns
            due = start + (log_ns - first_ns) / 1e9 / rate
            while (wait := due - time.monotonic()) > 0:
                time.sleep(wait)
            now_ns = time.monotonic_ns()
            writers[connection.topic].write(message)
            count += 1
            if log:
                stamp = stamp_ns(message) if hasattr(message, "header") else ""
                log.write(f"{connection.topic},{stamp},{now_ns}\n")
        if log:
            log.close()
    time.sleep(0.2)  # reliable writers deliver their last samples before the participant goes
    return count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m svae_lab.ros2.player", description=__doc__)
    parser.add_argument("bag", type=Path, help="a ROS 2 bag folder (sqlite3 or mcap)")
    parser.add_argument("--topics", nargs="+", required=True, help="the ROS 2 topics to play")
    parser.add_argument("--rate", type=float, default=1.0, help="1: real time")
    parser.add_argument("--delay", type=float, default=0.0, help="seconds before the first")
    parser.add_argument("--wait-for-subscribers", action="store_true")
    parser.add_argument("--published", type=Path, help="a CSV of each message's publish time")
    args = parser.parse_args(argv)
    try:
        count = play(
            args.bag, args.topics, args.rate, args.delay, args.wait_for_subscribers, args.published
        )
    except dds.DdsError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(f"played {count} messages of {args.bag}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
