"""The progress of a sweep: its training runs, a line per run with the count done and the time
left, and the summary per method when it ends.

    print(progress_line(record, client, "svae seed=3: training, 30 epochs"))
    # [4/50] svae seed=3: training, 30 epochs · elapsed 2m10s · left ≈ 41m05s

The summary's std is the report's (`svae_lab.evaluation.seeds.mean_std`, sample std over seeds),
so a sweep prints the same spread as its report.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from mlflow.tracking import MlflowClient

from svae_lab.evaluation.seeds import mean_std


def children(client: MlflowClient, record: dict[str, Any]) -> list:
    """The sweep's training jobs (not the robustness runs `svae_lab.evaluate` nests there)."""
    runs = client.search_runs(
        [record["experiment_id"]],
        filter_string=f"tags.mlflow.parentRunId = '{record['run_id']}'",
        max_results=50000,
    )
    return [run for run in runs if run.data.tags.get("svae_lab.role") != "robustness"]


def progress_line(record: dict[str, Any], client: MlflowClient, line: str) -> str:
    """`line` with how many runs of the sweep are done and an estimate of the time left."""
    runs = children(client, record)
    finished = [run for run in runs if run.info.status == "FINISHED" and run.info.end_time]
    eta = time_left(record, runs, time.time())
    elapsed = time.time() - record["started"]
    total = sum(record["jobs"].values())
    return f"[{len(finished)}/{total}] {line} · elapsed {_clock(elapsed)} · left ≈ {_clock(eta)}"


def time_left(record: dict[str, Any], runs: list, now_s: float) -> float:
    """Seconds until the sweep ends, shared among its parallel jobs.

    A method's run takes the mean wall time of its finished runs; a method with none yet takes
    a + b × work (`method_work`), with a and b fitted to the methods that have finished runs (a = 0
    while only one has), so the first svae_uni runs do not make the small methods look long. A
    running job counts only the part of its expected time still ahead of it.
    """
    durations: dict[str, list[float]] = {}
    running: dict[str, list[float]] = {}
    for run in runs:
        method = run.data.tags.get("method", "?")
        if run.info.status == "FINISHED" and run.info.end_time:
            duration = (run.info.end_time - run.info.start_time) / 1000
            durations.setdefault(method, []).append(duration)
        elif run.info.status == "RUNNING":
            running.setdefault(method, []).append(now_s - run.info.start_time / 1000)
    means = {method: float(np.mean(times)) for method, times in durations.items()}
    expected = _expected_times(means, record.get("work") or {}, record["jobs"])
    left = 0.0
    for method, n_jobs in record["jobs"].items():
        active = running.get(method, [])
        n_waiting = max(n_jobs - len(durations.get(method, [])) - len(active), 0)
        left += n_waiting * expected[method]
        left += sum(max(expected[method] - elapsed, 0.0) for elapsed in active)
    return left / record["parallel"]


def _expected_times(
    means: dict[str, float], work: dict[str, float], jobs: dict[str, int]
) -> dict[str, float]:
    """Expected wall time of one run of each method (NaN while nothing is known)."""
    seen = [(work[m], t) for m, t in means.items() if m in work]
    a, b = 0.0, None
    if len({w for w, _ in seen}) >= 2:
        b, a = np.polyfit([w for w, _ in seen], [t for _, t in seen], 1)
        a, b = max(float(a), 0.0), max(float(b), 0.0)
    elif seen and seen[0][0] > 0:
        b = seen[0][1] / seen[0][0]
    fallback = float(np.mean(list(means.values()))) if means else float("nan")
    expected = {}
    for method in jobs:
        if method in means:
            expected[method] = means[method]
        elif b is not None and method in work:
            expected[method] = a + b * work[method]
        else:
            expected[method] = fallback
    return expected


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    minutes, secs = divmod(int(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{secs:02d}s"


def summary(runs: list, wall_s: float) -> str:
    """Per method: runs finished / failed, test kappa and average accuracy, time per run."""
    lines = [f"[svae_lab] sweep finished in {_clock(wall_s)}", ""]
    lines.append(f"{'method':10s} {'done':>5s} {'failed':>6s}  {'kappa':>13s}  {'avg acc':>13s}  "
                 f"{'time/run':>8s}")  # fmt: skip
    methods = sorted({run.data.tags.get("method", "?") for run in runs})
    for method in methods:
        mine = [run for run in runs if run.data.tags.get("method") == method]
        ok = [run for run in mine if run.info.status == "FINISHED"]
        failed = sum(run.info.status == "FAILED" for run in mine)

        def stat(key: str, runs=ok) -> str:
            values = [run.data.metrics[key] for run in runs if key in run.data.metrics]
            if not values:
                return "-"
            mean, std = mean_std(np.array(values), ddof=1)  # the report's std: none for one seed
            return f"{mean:.3f} ± {std:.3f}" if np.isfinite(std) else f"{mean:.3f}"

        times = [run.data.metrics.get("time/train_s", np.nan) for run in ok]
        mean_time = f"{np.nanmean(times):.0f} s" if ok else "-"
        lines.append(
            f"{method:10s} {len(ok):5d} {failed:6d}  {stat('test/kappa'):>13s}  "
            f"{stat('test/avg_acc'):>13s}  {mean_time:>8s}"
        )
    return "\n".join(lines)
