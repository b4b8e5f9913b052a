"""Let this environment import the system's ROS 1 Python packages (rospy and the messages).

    python -m svae_lab.ros.bridge [--python /usr/bin/python3]      # `make ros-bridge` runs it

Debian's ROS 1 (`ros-core`, `python3-rospy`, …) installs rospy for the system Python, while the
detector's runtime (numpy, onnxruntime, svae_lab) lives in the project's virtual environment.
Putting all of the system's dist-packages on the venv's path would also bring in Debian's numpy,
pytest plugins and whatever else is installed there. So the bridge asks the system Python which
modules `import rospy, std_msgs.msg, sensor_msgs.msg` loads, and links only the top-level
packages of that closure the venv does not already have (rospy, rosgraph, genpy, roslib,
std_msgs, …) into `<venv>/ros-bridge/`, which a `.pth` file appends to the venv's path. Modules
the venv has (PyYAML, pyparsing) stay the venv's. It needs the same Python minor version on both
sides (Debian 12: 3.11); without ROS or with another version it says why and changes nothing.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

ROS_MODULES = ("rospy", "roslib.message", "std_msgs.msg", "sensor_msgs.msg")
"""What the detector node imports; the bridge links their closure."""
PTH_NAME = "svae_lab_ros_bridge.pth"

_PROBE = """
import json, os, sys
import {modules}
tops = {{}}
for name, module in list(sys.modules.items()):
    path = getattr(module, "__file__", None) or ""
    if "." not in name and not name.startswith("_") and "-packages" + os.sep in path:
        init = os.path.basename(path).startswith("__init__.")
        tops[name] = os.path.dirname(path) if init else path
print(json.dumps({{"version": list(sys.version_info[:2]), "modules": tops}}))
"""


class BridgeError(RuntimeError):
    """The system's ROS 1 Python packages cannot be bridged into this environment."""


def probe(python: str) -> dict:
    """Ask `python` which top-level packages importing the ROS modules loads, and from where."""
    script = _PROBE.format(modules=", ".join(ROS_MODULES))
    try:
        done = subprocess.run(
            [python, "-c", script], capture_output=True, text=True, timeout=60, check=False
        )
    except OSError as error:
        raise BridgeError(f"{python}: cannot run it ({error})") from None
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise BridgeError(
            f"{python} cannot import {', '.join(ROS_MODULES)} ({last}); install the Debian "
            "packages of scripts/system-packages.txt (make system-packages, as root)"
        )
    return json.loads(done.stdout.strip().splitlines()[-1])


def package_paths(found: dict) -> dict[str, Path]:
    """The top-level packages to link: the closure less what this environment imports itself."""
    version = tuple(found["version"])
    if version != sys.version_info[:2]:
        raise BridgeError(
            f"the system Python is {version[0]}.{version[1]} but this environment's is "
            f"{sys.version_info[0]}.{sys.version_info[1]}; rospy's compiled dependencies need the "
            "same version (make the venv with that Python: make install PYTHON=/usr/bin/python3)"
        )
    bridge = bridge_dir()
    # Judge what the venv has by itself, without an earlier bridge on the path; put the path
    # back afterwards, so that the calling process still imports rospy through the bridge.
    saved = sys.path[:]
    sys.path[:] = [entry for entry in sys.path if Path(entry).resolve() != bridge]
    importlib.invalidate_caches()
    try:
        return {
            name: Path(location)
            for name, location in sorted(found["modules"].items())
            if importlib.util.find_spec(name) is None
        }
    finally:
        sys.path[:] = saved
        importlib.invalidate_caches()


def bridge_dir() -> Path:
    return Path(sys.prefix).resolve() / "ros-bridge"


def install(python: str) -> Path:
    """(Re)make `<venv>/ros-bridge/` and the `.pth` that puts it on the venv's path."""
    if sys.prefix == sys.base_prefix:
        raise BridgeError("not running in a virtual environment; the bridge is for the venv only")
    links = package_paths(probe(python))
    bridge = bridge_dir()
    shutil.rmtree(bridge, ignore_errors=True)
    bridge.mkdir()
    for target in links.values():
        (bridge / target.name).symlink_to(target)
    (Path(sysconfig.get_paths()["purelib"]) / PTH_NAME).write_text(f"{bridge}\n")
    return bridge


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m svae_lab.ros.bridge", description=__doc__)
    parser.add_argument("--python", default="/usr/bin/python3", help="the Python that has rospy")
    args = parser.parse_args(argv)
    try:
        bridge = install(args.python)
    except BridgeError as error:
        print(f"ros-bridge: not made: {error}; the ROS tests will skip", file=sys.stderr)
        return 0
    names = sorted(p.name for p in bridge.iterdir())
    print(f"ros-bridge: {bridge} links {len(names)} packages of {args.python}: {' '.join(names)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
