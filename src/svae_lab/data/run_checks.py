"""The checks of a run's values that every reader and writer applies
(docs/how-to/formats.md#run-logs).

    problem = find_problem(run, n_classes=4)     # None, or the first bad row, field and value

Readers and importers turn a `RunProblem` into an error that names their own file and line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from svae_lab.data.schema import UNLABELLED, RunLog


def first_row(mask: np.ndarray) -> int | None:
    """The first row where `mask` holds, or None."""
    rows = np.flatnonzero(mask)
    return int(rows[0]) if rows.size else None


@dataclass(frozen=True)
class RunProblem:
    """What is wrong with one run: the row (time step), the field and what was found."""

    row: int
    field: str
    message: str


def find_problem(run: RunLog, n_classes: int, wheel_speeds: bool = True) -> RunProblem | None:
    """The first problem of a run, or None: the checks every reader and writer applies
    (`wheel_speeds` false: the dataset has none, and its speed columns must be NaN throughout)."""
    nan_rows = np.isnan(run.ranges).any(axis=1)
    if (row := first_row(nan_rows)) is not None:
        beam = int(np.flatnonzero(np.isnan(run.ranges[row]))[0])
        return RunProblem(row, "ranges", f"NaN at beam {beam}")
    negative = (run.ranges < 0).any(axis=1)
    if (row := first_row(negative)) is not None:
        beam = int(np.flatnonzero(run.ranges[row] < 0)[0])
        return RunProblem(row, "ranges", f"negative range {run.ranges[row, beam]:g} at beam {beam}")
    for name in ("t", "v_left", "v_right") if wheel_speeds else ("t",):
        if (row := first_row(~np.isfinite(getattr(run, name)))) is not None:
            return RunProblem(row, name, "not a finite number")
    for name in () if wheel_speeds else ("v_left", "v_right"):
        if (row := first_row(~np.isnan(getattr(run, name)))) is not None:
            return RunProblem(
                row,
                name,
                f"{getattr(run, name)[row]:g}, expected NaN (the dataset has no wheel "
                "speeds: dataset.json wheel_speeds is false)",
            )
    if (row := first_row(np.diff(run.t) <= 0)) is not None:
        return RunProblem(
            row + 1,
            "t",
            f"time {run.t[row + 1]} does not increase (previous row: {run.t[row]})",
        )
    bad_label = (run.label < UNLABELLED) | (run.label >= n_classes)
    if (row := first_row(bad_label)) is not None:
        return RunProblem(
            row,
            "label",
            f"{run.label[row]} is outside the class list "
            f"(0..{n_classes - 1}, or -1 for unlabelled)",
        )
    return None
