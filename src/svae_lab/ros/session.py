"""One ROS session of the demo: roscore, `rosbag record`, the node, `rosbag play`, each stopped by
its PID (also on failure), in a private network namespace where the machine allows one.

With `ROS_IP=127.0.0.1` the master, the node and the TCPROS sockets listen on loopback only, but
the C++ tools (`rosout` of roscore, `rosbag play` and `record`) open their XML-RPC servers on all
interfaces whatever `ROS_IP` says. So the session runs, where it can, under
`unshare --net` in a network namespace of its own holding only a loopback interface: all
interfaces there are that loopback, and nothing the session starts can be reached from outside
the machine. The demo re-executes this module there (`python -m svae_lab.ros.session SPEC.json`)
and reads the results back from the work folder: the recorded outputs, the node's latency log,
`running.json` (the PIDs of the ROS processes, written once they all run) and, if the session
failed, `session-error.txt`. Without the right to make a namespace (not root, no CAP_SYS_ADMIN)
or with `SVAE_LAB_ROS_NETNS=0`, the session runs in the demo's own process, as before, and says
once that the C++ tools listen on all interfaces there.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from functools import cache
from pathlib import Path

RUNNING, ERROR = "running.json", "session-error.txt"  # written in the session's work folder


class DemoError(RuntimeError):
    """A ROS process failed or did not answer in time; the message says which."""


@dataclass
class Session:
    """What one session plays, to which node, and where it writes (JSON for the namespace)."""

    bundle: str
    bag: str
    robot: str
    work: str
    rate: float
    node: str  # the node's name
    outputs: list[str]  # the node's output topics, recorded
    inputs: list[str]  # the bag's topics played
    n_scans: int  # scans in the bag: answers to wait for
    package_path: str  # ROS_PACKAGE_PATH, where roslaunch finds the launch file


@cache
def netns_unavailable() -> str | None:
    """Why the session cannot get a private network namespace here (None: it can)."""
    if os.environ.get("SVAE_LAB_ROS_NETNS", "1") == "0":
        return "SVAE_LAB_ROS_NETNS=0"
    missing = [tool for tool in ("unshare", "ip") if shutil.which(tool) is None]
    if missing:
        return f"{missing} not installed (util-linux, iproute2)"
    probe = subprocess.run(
        ["unshare", "--net", "ip", "link", "set", "lo", "up"],
        capture_output=True, text=True, timeout=30, check=False,
    )  # fmt: skip
    if probe.returncode != 0:
        return f"`unshare --net` failed: {probe.stderr.strip() or probe.returncode}"
    return None


@cache
def warn_once(message: str) -> None:
    print(message, file=sys.stderr)


def play(session: Session, on_running: Callable[[list[int]], None] | None = None) -> None:
    """Run `session`, in a private network namespace where possible; `on_running` gets the PIDs
    of the ROS processes (of the host's PID space) while they all run."""
    work = Path(session.work)
    work.mkdir(parents=True, exist_ok=True)
    for stale in (RUNNING, ERROR):
        (work / stale).unlink(missing_ok=True)
    if reason := netns_unavailable():
        warn_once(
            f"note: no private network namespace for the ROS session ({reason}): rosout and "
            "rosbag play/record listen on all interfaces while it runs"
        )
        run_session(session, on_running)
        return
    spec = work / "session.json"
    spec.write_text(json.dumps(asdict(session)))
    command = [
        "unshare", "--net", "sh", "-c", 'ip link set lo up && exec "$0" "$@"',
        sys.executable, "-m", "svae_lab.ros.session", str(spec),
    ]  # fmt: skip
    child = subprocess.Popen(command)  # unshare and sh exec: the child's PID is the session's
    try:
        reported = on_running is None
        while child.poll() is None:
            if not reported and (work / RUNNING).exists():
                reported = True
                on_running(json.loads((work / RUNNING).read_text()))
            time.sleep(0.1)
    finally:
        stop(child, timeout=90.0)  # SIGINT: the session stops its processes, each by its PID
    if child.returncode != 0:
        error = work / ERROR
        raise DemoError(
            error.read_text() if error.exists() else f"the ROS session exited {child.returncode}"
        )


def run_session(session: Session, on_running: Callable[[list[int]], None] | None = None) -> None:
    """Play the bag to the node on a fresh master, here; stop every process by its PID."""
    work = Path(session.work)
    port = free_port()
    master = f"http://127.0.0.1:{port}"
    env = dict(
        os.environ,
        ROS_MASTER_URI=master,
        ROS_IP="127.0.0.1",
        ROS_HOME=str(work / "ros_home"),
        ROS_PACKAGE_PATH=session.package_path,
        SVAE_LAB_PYTHON=sys.executable,
    )
    latency_log, recorded = work / "latency.csv", work / "outputs.bag"
    processes: list[tuple[str, subprocess.Popen]] = []

    def start(name: str, command: list[str]) -> tuple[str, subprocess.Popen]:
        with open(work / f"{name}.log", "w") as log:
            process = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT)
        processes.append((name, process))
        return name, process

    master_proxy = xmlrpc.client.ServerProxy(master)

    def outputs_connected() -> bool:
        code, _, uri = master_proxy.lookupNode("/demo", f"/{session.node}")
        if code != 1:
            return False
        connections = xmlrpc.client.ServerProxy(uri).getBusInfo("/demo")[2]
        return set(session.outputs) <= {c[4] for c in connections if c[2] == "o"}

    def playing() -> bool:  # rosbag play advertises the bag's topics (its servers are up)
        publishers = dict(master_proxy.getSystemState("/demo")[2][0])
        return bool(publishers.get(session.inputs[0]))

    def answered() -> int:
        return len(latency_log.read_text().splitlines()) - 1 if latency_log.exists() else 0

    try:
        roscore = start("roscore", ["roscore", "-p", str(port)])
        wait_for(lambda: master_proxy.getPid("/demo")[0] == 1, 30, "starting roscore", [roscore])
        recorder = start("record", ["rosbag", "record", "-O", str(recorded), *session.outputs])
        node = start(
            "node",
            ["roslaunch", "svae_lab", "detector.launch", f"bundle:={session.bundle}",
             f"robot:={session.robot}", f"latency_log:={latency_log}", "log_every:=20"],
        )  # fmt: skip
        wait_for(outputs_connected, 60, "connecting the node to the recorder", [node, recorder])
        player = start(
            "play",
            ["rosbag", "play", "--wait-for-subscribers", "--delay", "0.5", "--rate",
             str(session.rate), "--topics", *session.inputs, "--", session.bag],
        )  # fmt: skip
        wait_for(playing, 60, "starting rosbag play", [player])
        if on_running is not None:
            on_running([process.pid for _, process in processes])
        try:
            player[1].wait(timeout=600)
        except subprocess.TimeoutExpired:
            raise DemoError("rosbag play did not finish in 600 s") from None
        if player[1].returncode != 0:
            raise DemoError(f"rosbag play exited {player[1].returncode} (see {work / 'play.log'})")
        wait_for(lambda: answered() >= session.n_scans, 20, "waiting for the last answers", [node])
        time.sleep(1.0)  # the recorder receives the last outputs
        stop(recorder[1])
    finally:
        for _, process in reversed(processes):
            stop(process)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def stop(process: subprocess.Popen, timeout: float = 10.0) -> None:
    """SIGINT (ROS tools shut down cleanly on it), then SIGKILL, by the process's own PID."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout)


def wait_for(
    condition: Callable[[], bool], timeout: float, what: str, watch: Sequence = ()
) -> None:
    """Poll `condition` until true; fail if it times out or a `watch`ed (name, process) exits."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for name, process in watch:
            if process.poll() is not None:
                raise DemoError(f"{name} exited ({process.returncode}) while {what}")
        try:
            if condition():
                return
        except (OSError, xmlrpc.client.Error):
            pass  # the master or the node is not up yet
        time.sleep(0.1)
    raise DemoError(f"timed out after {timeout:.0f} s {what}")


def main(argv: list[str] | None = None) -> int:
    """Inside the namespace: run the session of SPEC.json, report through its work folder."""
    spec = Path((argv or sys.argv[1:])[0])
    session = Session(**json.loads(spec.read_text()))
    work = Path(session.work)

    def report_running(pids: list[int]) -> None:
        partial = work / f"{RUNNING}.partial"
        partial.write_text(json.dumps(pids))
        partial.replace(work / RUNNING)  # whole or absent for the demo polling it

    try:
        run_session(session, report_running)
    except DemoError as error:
        (work / ERROR).write_text(str(error))
        return 1
    except KeyboardInterrupt:  # the demo stopped the session (after run_session's finally)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
