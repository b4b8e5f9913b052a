"""Event-level scores of a detector on test runs: episodes, recall, delay, false alarms.

    scores = event_metrics(y_true, y_pred, t, run_index, class_names, reset=reset)
    scores["episode_recall/row_collision"], scores["false_alarms_per_h"]

The paper scores each time step; an operator asks how many anomalies were caught at all, how
soon, and how often the detector cries wolf. Definitions (docs/how-to/evaluation.md):

- an **episode** is a maximal span of consecutive steps of one anomaly class within one run;
- its **detection window** runs from its onset to the later of its last step and onset +
  `tolerance_s`, and ends early at the next episode's onset or the next operator reset of the
  run (after either, outputs are about something else); NAB scores streams with such windows;
- an episode is **recalled** (as its class) when a step of its window is predicted as its class,
  and recalled **as any anomaly** when a step of its window is predicted as any anomaly;
- its **detection delay** is the time from the onset to the first such step (the quickest-
  detection literature's delay); missed episodes have none and are counted apart;
- a **false alarm** is a maximal run of consecutive anomaly predictions (any anomaly classes)
  that starts on a normal step outside every detection window, counted once however long it
  lasts (a late detection inside the tolerance is a detection, not also a false alarm, as in
  NAB); false alarms per hour divide their count by the hours of normal driving (normal steps
  × the run's step interval);
- the **share of normal time in alarm** is the share of normal steps predicted as an anomaly.

All functions are pure, on per-step arrays of all test runs concatenated; `run_index` says
which run each step belongs to, and no episode, window or alarm crosses from one run to another.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

NORMAL = 0
"""The label of normal operation (docs/concepts.md#the-task)."""


@dataclass(frozen=True)
class Episode:
    """One maximal span of one anomaly class: steps `start` … `stop - 1` of the arrays."""

    label: int
    start: int
    stop: int


def _check(y_true, y_pred, t, run_index, reset=None) -> tuple[np.ndarray, ...]:
    y_true = np.asarray(y_true)
    shape = y_true.shape
    arrays = {"y_pred": y_pred, "t": t, "run_index": run_index}
    if reset is not None:
        arrays["reset"] = reset
    if y_true.ndim != 1:
        raise ValueError(f"event metrics: y_true must be 1-D (T,), got shape {shape}")
    for name, array in arrays.items():
        if np.shape(array) != shape:
            raise ValueError(
                f"event metrics: {name} has shape {np.shape(array)}, expected {shape} like y_true"
            )
    t = np.asarray(t, dtype=np.float64)
    run_index = np.asarray(run_index)
    same_run = run_index[1:] == run_index[:-1]
    if (np.diff(t)[same_run] <= 0).any():
        i = int(np.flatnonzero(same_run & (np.diff(t) <= 0))[0]) + 1
        raise ValueError(
            f"event metrics: t[{i}] = {t[i]} does not increase from t[{i - 1}] = {t[i - 1]} "
            f"within run {run_index[i]}"
        )
    reset = np.zeros(shape, bool) if reset is None else np.asarray(reset, dtype=bool)
    return y_true.astype(np.int64), np.asarray(y_pred).astype(np.int64), t, run_index, reset


def _spans(flags: np.ndarray, run_index: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True in `flags` (T,) that stay within one run: [(start, stop), …]."""
    flags = np.asarray(flags, dtype=bool)
    if not flags.size:
        return []
    new_run = np.concatenate([[True], run_index[1:] != run_index[:-1]])
    starts = flags & (new_run | ~np.concatenate([[False], flags[:-1]]))
    ends = flags & (np.concatenate([new_run[1:], [True]]) | ~np.concatenate([flags[1:], [False]]))
    return list(zip(np.flatnonzero(starts).tolist(), (np.flatnonzero(ends) + 1).tolist()))


def find_episodes(y_true, run_index, normal: int = NORMAL) -> list[Episode]:
    """The episodes of the actual labels, in order: maximal spans of one anomaly class per run.

    Two anomaly classes back to back are two episodes; unlabelled steps (< 0) are none.
    """
    y_true, run_index = np.asarray(y_true), np.asarray(run_index)
    changes = np.concatenate(
        [[True], (y_true[1:] != y_true[:-1]) | (run_index[1:] != run_index[:-1])]
    )
    episodes = []
    for start, stop in _spans(np.ones(len(y_true), bool), changes.cumsum()):
        label = int(y_true[start])
        if label >= 0 and label != normal:
            episodes.append(Episode(label, start, stop))
    return episodes


def find_alarms(y_pred, run_index, normal: int = NORMAL) -> list[tuple[int, int]]:
    """Maximal runs of anomaly predictions (any anomaly class) within each run: [(start, stop)]."""
    return _spans(np.asarray(y_pred) != normal, np.asarray(run_index))


def step_seconds(t, run_index) -> np.ndarray:
    """(T,) the time each step stands for: the median step interval of its run.

    The median, not each step's own interval, so the unlabelled steps left out of a test run
    do not lengthen their neighbours. A run of one step takes the median over all runs.
    """
    t, run_index = np.asarray(t, dtype=np.float64), np.asarray(run_index)
    same_run = run_index[1:] == run_index[:-1]
    intervals = np.diff(t)
    overall = float(np.median(intervals[same_run])) if same_run.any() else 0.0
    seconds = np.empty(len(t))
    for run in np.unique(run_index):
        rows = np.flatnonzero(run_index == run)
        gaps = np.diff(t[rows])
        seconds[rows] = np.median(gaps) if gaps.size else overall
    return seconds


def detection_windows(
    episodes: Sequence[Episode], t, run_index, reset, tolerance_s: float
) -> list[tuple[int, int]]:
    """(start, stop) step range of each episode's detection window (see the module docstring)."""
    t, run_index, reset = np.asarray(t, dtype=np.float64), np.asarray(run_index), np.asarray(reset)
    run_stop = np.empty(len(t), np.int64)  # (T,) one past the last step of each step's run
    for start, stop in _spans(np.ones(len(t), bool), run_index):
        run_stop[start:stop] = stop
    windows = []
    for i, episode in enumerate(episodes):
        limit = int(run_stop[episode.start])
        if i + 1 < len(episodes) and episodes[i + 1].start < limit:
            limit = episodes[i + 1].start
        later_resets = np.flatnonzero(reset[episode.stop : limit])
        if later_resets.size:
            limit = episode.stop + int(later_resets[0])
        horizon = t[episode.start] + tolerance_s
        stop = episode.start + int(np.searchsorted(t[episode.start : limit], horizon, "right"))
        windows.append((episode.start, max(stop, episode.stop)))
    return windows


def _first_hits(episodes, windows, hit: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(E,) delay in s from each onset to the first hit in its window; NaN where none."""
    delays = np.full(len(episodes), np.nan)
    for i, (episode, (start, stop)) in enumerate(zip(episodes, windows)):
        hits = np.flatnonzero(hit[start:stop] if hit.ndim == 1 else hit[episode.label, start:stop])
        if hits.size:
            delays[i] = t[start + hits[0]] - t[episode.start]
    return delays


def _episode_scores(delays: np.ndarray, suffix: str) -> dict[str, float]:
    """Recall, misses and delay quantiles of one set of episodes; undefined values left out."""
    found = delays[~np.isnan(delays)]
    scores = {f"episodes/{suffix}": float(len(delays))}
    if len(delays):
        scores[f"episode_recall/{suffix}"] = len(found) / len(delays)
        scores[f"missed/{suffix}"] = float(len(delays) - len(found))
    if len(found):
        scores[f"delay_median_s/{suffix}"] = float(np.median(found))
        scores[f"delay_p90_s/{suffix}"] = float(np.percentile(found, 90))
    return scores


def event_metrics(
    y_true,
    y_pred,
    t,
    run_index,
    class_names: Sequence[str],
    reset=None,
    tolerance_s: float = 1.0,
    normal: int = NORMAL,
) -> dict[str, float]:
    """Every event-level score of one detector's decisions on the test runs.

    Args:
        y_true: (T,) actual class per step (-1 unlabelled), all test runs concatenated.
        y_pred: (T,) the decision per step (raw argmax, or held / debounced).
        t: (T,) time stamps in s, increasing within each run.
        run_index: (T,) the run of each step; each run's steps contiguous and in time order.
        class_names: the C class names, in label order.
        reset: (T,) True where the operator reset the robot before the step; None for none.
        tolerance_s: how long after an episode's onset a detection still counts.
        normal: the label of normal operation.

    Returns:
        Flat names → values. Per anomaly class `<c>` and pooled over all classes (`all`):
        `episodes/<c>`, `episode_recall/<c>` (as that class), `missed/<c>`,
        `delay_median_s/<c>`, `delay_p90_s/<c>`; the same with `any_anomaly/` in front for
        recall and delay as any anomaly; and `false_alarms`, `normal_h`,
        `false_alarms_per_h`, `alarm_share_normal`. A value that is undefined (no episode,
        nothing detected, no normal time) is left out rather than logged as NaN.
    """
    if tolerance_s < 0:
        raise ValueError(f"event metrics: tolerance_s must be >= 0, got {tolerance_s}")
    y_true, y_pred, t, run_index, reset = _check(y_true, y_pred, t, run_index, reset)
    if len(run_index) and len(np.unique(run_index)) != 1 + int((np.diff(run_index) != 0).sum()):
        raise ValueError("event metrics: the steps of each run must be contiguous in run_index")
    n_classes = len(class_names)
    episodes = find_episodes(y_true, run_index, normal)
    windows = detection_windows(episodes, t, run_index, reset, tolerance_s)
    predicted_as = np.stack([y_pred == c for c in range(n_classes)])  # (C, T)
    as_class = _first_hits(episodes, windows, predicted_as, t)
    as_any = _first_hits(episodes, windows, y_pred != normal, t)
    labels = np.array([episode.label for episode in episodes], dtype=np.int64)

    scores: dict[str, float] = {}
    for suffix, chosen in [
        *((name, labels == c) for c, name in enumerate(class_names) if c != normal),
        ("all", np.ones(len(labels), bool)),
    ]:
        scores |= _episode_scores(as_class[chosen], suffix)
        any_scores = _episode_scores(as_any[chosen], suffix)
        scores |= {
            f"any_anomaly/{key}": value
            for key, value in any_scores.items()
            if not key.startswith("episodes/")
        }

    is_normal = y_true == normal
    alarms = find_alarms(y_pred, run_index, normal)
    in_window = np.zeros(len(y_true), bool)
    for start, stop in windows:
        in_window[start:stop] = True
    false_alarms = sum(1 for start, _ in alarms if is_normal[start] and not in_window[start])
    normal_h = float(step_seconds(t, run_index)[is_normal].sum()) / 3600.0
    scores["false_alarms"] = float(false_alarms)
    scores["normal_h"] = normal_h
    if normal_h > 0:
        scores["false_alarms_per_h"] = false_alarms / normal_h
    if is_normal.any():
        scores["alarm_share_normal"] = float((y_pred[is_normal] != normal).mean())
    return scores
