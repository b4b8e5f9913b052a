"""The ROS 2 node's parameters, passed as ROS 2 users pass them.

    python -m svae_lab.ros2 --ros-args -p bundle:=bundles/svae -p threads:=1
    python -m svae_lab.ros2 --ros-args --params-file detector.yaml -p latency_log:=lat.csv

A parameters file is ROS 2's YAML: parameters under `ros__parameters` of the node's name
(`svae_lab_detector`, with or without a leading slash) or of the wildcard `/**`. Values are YAML,
as `ros2 run` reads them (`-p threads:=2` is an integer, `-p robot:=terrasentia` a string); a
later `-p` or file wins over an earlier one. Unlike rclpy, a parameter the node does not declare
is an error that names it, not silently ignored.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from svae_lab.ros.core import ROBOT_KEYS
from svae_lab.ros.node import NODE_NAME, OUTPUT_TOPICS

DEFAULTS: dict[str, Any] = {
    "bundle": "",  # required: the bundle folder
    "robot": "",  # empty: the bundle's robot
    **OUTPUT_TOPICS,
    "threads": 1,  # ONNX Runtime's
    "latency_log": "",  # a CSV of each scan's stamp and latency; empty: none
    "log_every": 100,  # a latency summary every this many scans
}
"""The node's parameters and defaults; the robot's `ros.*` keys (ROBOT_KEYS) come on top."""
NODE_KEYS = (NODE_NAME, f"/{NODE_NAME}", "/**")


class ParameterError(ValueError):
    """A parameter is unknown, malformed or missing; the message names it and its source."""


def read_parameters(argv: list[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the node's parameters with their defaults, the `ros.*` overrides given) from `argv`."""
    given: dict[str, Any] = {}
    arguments = list(argv)
    if arguments and arguments[0] == "--ros-args":
        arguments = arguments[1:]
    elif arguments:
        raise ParameterError(
            f"argument {arguments[0]!r}: expected --ros-args, then -p NAME:=VALUE or "
            "--params-file FILE"
        )
    while arguments:
        flag = arguments.pop(0)
        if flag in ("-p", "--param", "--params-file") and not arguments:
            raise ParameterError(f"{flag}: a value must follow it")
        if flag in ("-p", "--param"):
            assignment = arguments.pop(0)
            name, sep, value = assignment.partition(":=")
            if not sep or not name:
                raise ParameterError(f"-p {assignment!r}: expected NAME:=VALUE")
            given[name] = _value(value, f"-p {assignment!r}")
        elif flag == "--params-file":
            given.update(_file(Path(arguments.pop(0))))
        elif flag == "--ros-args":
            continue  # ROS 2 allows several --ros-args blocks
        else:
            raise ParameterError(f"argument {flag!r}: expected -p NAME:=VALUE or --params-file")
    known = set(DEFAULTS) | set(ROBOT_KEYS)
    unknown = sorted(set(given) - known)
    if unknown:
        raise ParameterError(f"unknown parameter {unknown}; the node's are {sorted(known)}")
    parameters = {key: given.get(key, default) for key, default in DEFAULTS.items()}
    if not parameters["bundle"]:
        raise ParameterError("parameter bundle is not set: give the bundle folder (-p bundle:=DIR)")
    for key in ("threads", "log_every"):
        if not isinstance(parameters[key], int) or isinstance(parameters[key], bool):
            raise ParameterError(f"parameter {key}: expected an integer, got {parameters[key]!r}")
    overrides = {key: given[key] for key in ROBOT_KEYS if key in given}
    return parameters, overrides


def _value(text: str, where: str) -> Any:
    try:
        return yaml.safe_load(text) if text else ""
    except yaml.YAMLError as error:
        raise ParameterError(f"{where}: not a YAML value ({error})") from None


def _file(path: Path) -> dict[str, Any]:
    """The node's parameters in a ROS 2 parameters file (the wildcard's first, then its own)."""
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ParameterError(f"{path}: cannot read it as a parameters file ({error})") from None
    if not isinstance(document, dict):
        raise ParameterError(f"{path}: expected a mapping of node names, got {document!r}")
    found: dict[str, Any] = {}
    for node in sorted((k for k in document if k in NODE_KEYS), key=lambda k: k != "/**"):
        section = document[node]
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise ParameterError(f"{path}: {node}: expected a ros__parameters mapping")
        found.update(section["ros__parameters"])
    if not found:
        raise ParameterError(
            f"{path}: no ros__parameters for any of {list(NODE_KEYS)} (keys: {list(document)})"
        )
    return found
