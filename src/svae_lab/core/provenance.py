"""Where a run comes from: the checkout's commit, and the host and process that run it.

tags = {"git_commit": git_commit(), **process_tags()}
process_gone(run.data.tags)   # True once that process has certainly ended (this host only)
"""

from __future__ import annotations

import os
import socket
import subprocess
from collections.abc import Mapping
from pathlib import Path

from svae_lab.core.paths import PROJECT_DIR


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args], cwd=PROJECT_DIR, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def git_commit() -> str:
    """The checkout's short commit, `-dirty` when tracked files changed; `unknown` outside git."""
    commit = _git("rev-parse", "--short", "HEAD")
    if commit is None:
        return "unknown"
    return commit + ("-dirty" if _git("status", "--porcelain", "--untracked-files=no") else "")


def _process_start(pid: int) -> str | None:
    """When process `pid` started (clock ticks since boot, Linux), to tell it from a later one;
    None where there is no such process, or it is a zombie (it ended, unreaped)."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            fields = stat.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return None if fields[0] in ("Z", "X") else fields[19]


def pid_running(pid: int) -> bool:
    """Whether process `pid` runs on this machine; one that ended (a zombie, too) does not."""
    if Path("/proc/self/stat").is_file():
        return _process_start(pid) is not None
    try:  # no /proc: ask the kernel
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _boot_id() -> str:
    """This machine's boot (Linux), so that two machines of one host name are told apart."""
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


def process_tags() -> dict[str, str]:
    """Tags naming the host and process that run a run (see `stale_runs`)."""
    pid = os.getpid()
    return {
        "svae_lab.host": socket.gethostname(),
        "svae_lab.boot_id": _boot_id(),
        "svae_lab.pid": str(pid),
        "svae_lab.process_start": _process_start(pid) or "",
    }


def process_gone(tags: Mapping[str, str]) -> bool:
    """Whether the process that `process_tags` recorded is certainly gone (on this host).

    A run from another host, or without the tags, cannot be checked here: never gone.
    """
    if tags.get("svae_lab.host") != socket.gethostname() or not tags.get("svae_lab.pid"):
        return False
    if tags.get("svae_lab.boot_id", "") != _boot_id():
        return False  # another machine of the same name, or this one before a reboot
    pid = int(tags["svae_lab.pid"])
    started = _process_start(pid)
    if started is not None:  # alive, unless its pid now belongs to another process
        return (
            bool(tags.get("svae_lab.process_start")) and started != tags["svae_lab.process_start"]
        )
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False
