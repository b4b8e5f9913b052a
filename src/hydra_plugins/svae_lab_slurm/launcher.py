"""svae_lab's SLURM launcher: Hydra's submitit launcher, with the jobs' progress lines relayed.

(A Hydra launcher must live in the `hydra_plugins` namespace package, hence this module here.)

`hydra/launcher=slurm` (`conf/hydra/launcher/slurm.yaml`) submits the jobs of a multirun as one
SLURM job array through `hydra-submitit-launcher`. The launching process stays in charge of the
sweep as with local jobs: Hydra calls `SweepCallback.on_multirun_start` there (one parent run in
MLflow, the benchmark generated once), it waits for the array, and it prints the closing summary.
Each job writes its progress lines to its own log in the submitit folder; `SlurmLauncher` relays
them to the launching shell while it waits, so a SLURM sweep reads like a local one.
"""

from __future__ import annotations

import subprocess
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn
from hydra_plugins.hydra_submitit_launcher import submitit_launcher

PROGRESS_PREFIX = "[svae_lab]"


class _ProgressRelay(threading.Thread):
    """Prints the `[svae_lab]` lines that jobs append to their logs under `folder`."""

    def __init__(self, folder: Path, interval_s: float = 1.0) -> None:
        super().__init__(name="svae_lab-progress-relay", daemon=True)
        self.folder, self.interval_s = folder, interval_s
        self.stopped = threading.Event()
        # Logs of an earlier launch into the same folder were printed then.
        self.offsets = {path: path.stat().st_size for path in self._logs()}

    def _logs(self) -> list[Path]:
        return sorted(self.folder.glob("**/*_log.out")) if self.folder.is_dir() else []

    def poll(self) -> None:
        for path in self._logs():
            start = self.offsets.get(path, 0)
            try:
                with path.open("rb") as log:
                    log.seek(start)
                    chunk = log.read()
            except OSError:
                continue
            complete = chunk[: chunk.rfind(b"\n") + 1]  # a line still being written waits
            self.offsets[path] = start + len(complete)
            for line in complete.decode(errors="replace").splitlines():
                if line.startswith(PROGRESS_PREFIX):
                    print(line, flush=True)

    def run(self) -> None:
        while not self.stopped.wait(self.interval_s):
            self.poll()
        self.poll()


def _squeue_fallback_watcher() -> Any:
    """A submitit job watcher (built here: submitit is imported only when a sweep launches)."""
    from submitit.slurm.slurm import SlurmInfoWatcher

    class _SqueueFallbackWatcher(SlurmInfoWatcher):
        """Job states from `sacct`, else from `squeue -t all`.

        submitit asks `sacct`; a cluster without accounting (the local one of
        scripts/slurm-local.sh) refuses, and submitit would then know a job only by its result
        file: a job that SLURM killed (time limit, memory, scancel) before writing one would be
        waited for forever. `squeue` keeps ended jobs for the cluster's MinJobAge (300 s by
        default) with their final state.
        """

        def update(self) -> None:
            command = self._make_command()
            if command is None:
                return
            self._num_calls += 1
            output = None
            for attempt in (command, _squeue_command(command)):
                try:
                    output = subprocess.run(
                        attempt, capture_output=True, check=True, timeout=60
                    ).stdout
                    break
                except (OSError, subprocess.SubprocessError):
                    continue
            if output is not None:
                self._info_dict.update(self.read_info(output))
            self._last_status_check = time.time()
            for job_id in self._registered - self._finished:
                if self.is_done(job_id, mode="cache"):
                    self._finished.add(job_id)

    return _SqueueFallbackWatcher(delay_s=60)


def _squeue_command(sacct_command: list[str]) -> list[str]:
    job_ids = [sacct_command[i + 1] for i, word in enumerate(sacct_command) if word == "-j"]
    return ["sh", "-c", 'echo "JobID|State|NodeList"; squeue -h -t all -o "%i|%T|%N" -j "$1"',
            "squeue", ",".join(job_ids)]  # fmt: skip


class SlurmLauncher(submitit_launcher.SlurmLauncher):
    """Hydra's submitit SLURM launcher that relays the jobs' progress lines while it waits."""

    def launch(
        self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int
    ) -> Sequence[JobReturn]:
        assert self.config is not None
        folder = Path(str(self.params["submitit_folder"]).split("%")[0])
        relay = _ProgressRelay(folder)
        relay.start()
        from submitit.slurm.slurm import SlurmJob

        watcher = SlurmJob.watcher
        SlurmJob.watcher = _squeue_fallback_watcher()  # for this launch's jobs only
        try:
            return super().launch(job_overrides, initial_job_idx)
        finally:
            SlurmJob.watcher = watcher
            relay.stopped.set()
            relay.join()
