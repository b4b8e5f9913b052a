"""The one way importers and the simulator write a dataset: validated, into a temporary sibling,
renamed into place.

    with DatasetWriter(destination, info, overwrite=False) as writer:
        writer.add(run, locate)        # validated with the reader's checks, then written

Nothing is written at `destination` until every run has been added and checked: the runs go to
a hidden sibling folder (`.<name>.partial-<random>`), and only a complete dataset is renamed into
place (`swap.move_into_place`). A failure (bad data, a full disk, Ctrl-C) removes the sibling (and
the parent folders the writer made) and leaves `destination` as it was. `destination` must be
missing or empty; with `overwrite=True` an existing run-log dataset (a folder with a
`dataset.json`) is replaced, and nothing else ever is (else `svae_lab.core.outputs.OutputError`); an
`OSError` while writing (a full disk) becomes a `WriteError` that names `destination`.
A process killed with SIGKILL can leave hidden siblings behind, never a half-written
`destination`; each names its owner (host, boot and process), and the next writer (or reader) of
the same destination removes those whose owner is gone, finishing or undoing a swap that was
cut between its two renames (`swap.recover_interrupted`).
"""

from __future__ import annotations

import json
import shutil
import threading
from collections.abc import Callable
from pathlib import Path
from types import TracebackType

from svae_lab.core.outputs import KEPT, OutputError, writing
from svae_lab.core.swap import (
    CONTENT,
    move_into_place,
    new_sibling,
    recover_interrupted,
)
from svae_lab.data.runlog import (
    DatasetInfo,
    RunLog,
    RunLogError,
    RunProblem,
    check_run_id,
    find_problem,
    write_run,
)

Locate = Callable[[RunProblem], str]
"""Where a problem is in the source (file, line, column, field), for the error message."""


def check_destination(destination: Path, overwrite: bool) -> None:
    """Refuse a destination that holds anything but, with `overwrite`, a run-log dataset."""
    if not destination.exists():
        return
    if not destination.is_dir():
        raise OutputError(f"{destination}: exists and is not a folder; a dataset is a folder")
    if not any(destination.iterdir()):
        return
    if not overwrite:
        raise OutputError(
            f"{destination}: not empty; writing into it would mix old and new files. "
            "Choose a new folder, or pass --overwrite to replace the dataset there"
        )
    if not (destination / "dataset.json").is_file():
        raise OutputError(
            f"{destination}: not empty and not a run-log dataset (no dataset.json); "
            "--overwrite only replaces a dataset, never other files"
        )


class DatasetWriter:
    """Collects validated runs in a temporary sibling of `destination`; commits on a clean exit.

    `add` may be called from several threads at once. The dataset lists its runs in run-id order.
    """

    def __init__(self, destination: str | Path, info: DatasetInfo, overwrite: bool = False):
        self.destination = Path(destination).absolute()
        self.info = info
        self.overwrite = overwrite
        recover_interrupted(self.destination)  # first: a swap cut short may have left no dataset
        check_destination(self.destination, overwrite)
        self._runs: dict[str, int] = {}
        self._lock = threading.Lock()
        self._partial: Path | None = None
        self._made: list[Path] = []  # parent folders this writer created, deepest first

    def __enter__(self) -> DatasetWriter:
        with writing(self.destination, "the dataset", KEPT):
            parent = self.destination.parent
            self._made = [folder for folder in (parent, *parent.parents) if not folder.exists()]
            parent.mkdir(parents=True, exist_ok=True)
            self._partial = new_sibling(self.destination, "partial")
            try:
                (self._partial / CONTENT / "runs").mkdir(parents=True)
            except OSError:  # `__exit__` does not run when `__enter__` fails
                shutil.rmtree(self._partial, ignore_errors=True)
                raise
        return self

    def add(self, run: RunLog, locate: Locate | None = None) -> None:
        """Check `run` as the reader would (naming the source through `locate`), then write it."""
        assert self._partial is not None, "DatasetWriter.add outside its `with` block"
        check_run_id(run.run_id, f"run {run.run_id!r}")
        if run.ranges.ndim != 2 or run.ranges.shape[1] != self.info.n_beams:
            raise RunLogError(
                f"run {run.run_id!r}: ranges of shape {run.ranges.shape}, "
                f"the robot has {self.info.n_beams} beams"
            )
        if run.n_steps == 0:
            raise RunLogError(f"run {run.run_id!r}: no time steps")
        problem = find_problem(run, len(self.info.class_names), self.info.wheel_speeds)
        if problem is not None:
            where = locate(problem) if locate else f"run {run.run_id!r}: row {problem.row}"
            raise RunLogError(f"{where}, field '{problem.field}': {problem.message}")
        with self._lock:
            if run.run_id in self._runs:
                raise RunLogError(f"run {run.run_id!r}: two runs have this id")
            self._runs[run.run_id] = run.n_steps
        with writing(self.destination, f"run {run.run_id!r} of the dataset", KEPT):
            write_run(
                self._partial / CONTENT / "runs" / f"{run.run_id}.parquet", run, self.info.n_beams
            )

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        assert self._partial is not None
        committed = False
        try:
            if kind is None:
                self._commit(self._partial)
                committed = True
        finally:
            shutil.rmtree(self._partial, ignore_errors=True)
            if not committed:
                self._remove_made_folders()

    def _remove_made_folders(self) -> None:
        """A failed write leaves no trace: the parent folders it made go again, if still empty
        (another process may have put something there meanwhile)."""
        for folder in self._made:
            try:
                folder.rmdir()
            except OSError:
                return

    def _commit(self, partial: Path) -> None:
        if not self._runs:
            raise RunLogError(f"{self.destination}: nothing to write, no run was imported")
        self.info.runs = dict(sorted(self._runs.items()))
        # written last: a `dataset.json` marks the new dataset complete (`recover_interrupted`)
        text = json.dumps(self.info.model_dump(), indent=2) + "\n"
        with writing(self.destination, "the dataset", KEPT):
            (partial / CONTENT / "dataset.json").write_text(text)
            check_destination(self.destination, self.overwrite)  # again: time has passed
            move_into_place(partial, self.destination)
