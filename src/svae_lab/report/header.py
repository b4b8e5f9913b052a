"""The report's opening: its profile line, the sweep's facts (commit, robot, data, runs), how
values are summarised, and the report's name.

    doc.add(*header_lines(sweep, groups, report_name(sweep), group_by="method", ddof=1))
"""

from __future__ import annotations

import re
from datetime import UTC, datetime

from svae_lab.report import figure_files as figures
from svae_lab.report.runs import Group, Sweep

STD_NOTE = {
    0: "the population standard deviation over seeds (ddof=0)",
    1: "the sample standard deviation over seeds (ddof=1; undefined, so left out, for one seed)",
}


def report_name(sweep: Sweep) -> str:
    """The sweep's experiment config name (`experiment=…`) where recorded, else its sweep id."""
    parent = sweep.parent
    overrides = re.search(r"(?:^|\s)\+?experiment=(\S+)", parent.tags.get("svae_lab.overrides", ""))
    child_names = {run.params.get("experiment_name") for run in sweep.runs} - {None, "", "None"}
    candidates = [
        parent.tags.get("svae_lab.experiment"),
        parent.params.get("experiment_name"),
        overrides.group(1) if overrides else None,
        child_names.pop() if len(child_names) == 1 else None,
    ]
    names = [figures.slug(c) for c in (*candidates, sweep.sweep_id) if c and c != "None"]
    return next((name for name in names if name), figures.slug(sweep.parent.run_id))


SECTOR_READINGS = {
    "mean": "mean distance per sector (the paper's text)",
    "authors_flags": "25 cm clearance flags per sector (the authors' code)",
}


def _sector_reading(runs: list) -> str:
    """Which reading of x_l's sector features the runs used (runs from before the option: mean)."""
    used = sorted({run.params.get("data.sector_features", "mean") for run in runs})
    return "x_l sector features: " + ", ".join(SECTOR_READINGS.get(u, u) for u in used)


def header_lines(
    sweep: Sweep, groups: list[Group], name: str, group_by: str, ddof: int
) -> list[str]:
    """The lines that open report.md: profile, the sweep's facts, how values are summarised."""
    runs = sweep.runs
    commits = {run.tags.get("git_commit") for run in [sweep.parent, *runs]} - {None}
    counted = sum(len(group.counted) for group in groups)
    statuses = {}
    for run in runs:
        statuses[run.status] = statuses.get(run.status, 0) + 1
    started = datetime.fromtimestamp(sweep.parent.start_time / 1000, UTC)
    lines = []
    profile = sweep.parent.tags.get("svae_lab.profile")
    lines += [f"Profile: {'; '.join(filter(None, [profile, _sector_reading(runs)]))}", ""]
    lines += [
        f"# svae_lab report: {name}",
        "",
        "| | |",
        "|---|---|",
        f"| sweep | `{sweep.sweep_id}` (parent run `{sweep.parent.run_id}`, "
        f"experiment `{sweep.experiment}`) |",
        f"| date | report {datetime.now(UTC):%Y-%m-%d %H:%M} UTC; "
        f"sweep started {started:%Y-%m-%d %H:%M} UTC |",
        f"| git commit | {', '.join(sorted(commits)) or 'unknown'} |",
        f"| robot | {', '.join(sorted({r.tags.get('robot', '?') for r in runs}))} |",
        f"| dataset fingerprint | "
        f"{', '.join(sorted({r.tags.get('dataset_fingerprint', '?') for r in runs}))} |",
        f"| runs | {len(runs)} ({', '.join(f'{n} {s}' for s, n in sorted(statuses.items()))}); "
        f"{counted} counted |",
        f"| rows | grouped by `{group_by}` |",
        "",
        f"Values are mean ± std over seeds, where std is {STD_NOTE[ddof]}. "
        "Accuracy per class is the recall of the actual class, in %; average is their mean. "
        "Only FINISHED runs with every test metric count; n is the number of seeds in a row.",
    ]
    return lines
