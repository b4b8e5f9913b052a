"""The runs of one sweep, read from MLflow and grouped into the rows of the report.

    sweep = load_sweep(client, "svae_lab", sweep_id=None)      # None: the latest sweep
    groups = group_runs(sweep.runs, "method")     # or a param key: "model.loss.alpha_factor"

A sweep is a parent run tagged `svae_lab.role=sweep` with its jobs nested under it
(`mlflow.parentRunId`). A run counts only when it FINISHED with every test metric; every other
run, and every seed a group lacks, is kept so the report can say so.
"""

from __future__ import annotations

import ast
import json
from collections.abc import Iterator
from dataclasses import dataclass, field

from mlflow.entities import Run
from mlflow.tracking import MlflowClient

from svae_lab.core.robot import OBSTACLE_EVENTS

PAPER_ORDER = ("mlp", "pca_mlr", "vae_mlp", "svae_uni", "svae")
"""Table 1's row order; methods the paper does not have follow, by name."""

EVALUATION_ROLE = "robustness"
"""The `svae_lab.role` of the robustness runs nested under a sweep (not training jobs)."""

MISSING = "missing"
"""The status of a seed that the sweep ran for other groups but not for this one."""


class SweepNotFoundError(LookupError):
    """No experiment, or no sweep parent run, matches what was asked for."""


@dataclass
class RunRecord:
    """One job of the sweep: what the report needs of an MLflow run."""

    run_id: str
    name: str
    status: str
    start_time: int
    tags: dict[str, str]
    params: dict[str, str]
    metrics: dict[str, float]

    @classmethod
    def from_mlflow(cls, run: Run) -> RunRecord:
        return cls(
            run_id=run.info.run_id,
            name=run.info.run_name or run.info.run_id,
            status=run.info.status,
            start_time=run.info.start_time or 0,
            tags=dict(run.data.tags),
            params=dict(run.data.params),
            metrics=dict(run.data.metrics),
        )

    @property
    def method(self) -> str:
        return self.tags.get("method", "unknown")

    @property
    def seed(self) -> str:
        return self.tags.get("seed") or self.params.get("seed") or f"run {self.run_id[:8]}"

    def class_names(self) -> list[str] | None:
        """The robot's classes, from the resolved config's `robot.class_names` param."""
        value = self.params.get("robot.class_names")
        return list(ast.literal_eval(value)) if value else None

    def counts(self, class_names: list[str]) -> bool:
        """Whether the run goes into the tables: FINISHED, with every test metric."""
        wanted = ["test/avg_acc", "test/kappa", *(f"test/acc/{name}" for name in class_names)]
        return self.status == "FINISHED" and all(key in self.metrics for key in wanted)


@dataclass
class Sweep:
    experiment: str
    experiment_id: str
    parent: RunRecord
    runs: list[RunRecord]  # the training jobs
    evaluations: list[RunRecord] = field(default_factory=list)  # robustness scores of them

    @property
    def sweep_id(self) -> str:
        return self.parent.tags.get("svae_lab.sweep_id", self.parent.run_id)

    @property
    def planned_methods(self) -> list[str]:
        """The methods the sweep was launched with (its `svae_lab.jobs` tag), run or not."""
        try:
            jobs = json.loads(self.parent.tags.get("svae_lab.jobs") or "{}")
        except json.JSONDecodeError:
            return []
        return [str(method) for method in jobs] if isinstance(jobs, dict) else []


@dataclass
class Group:
    """One row of Table 1: the runs sharing a method (or a swept param value), one per seed."""

    label: str
    expected_seeds: list[str]
    by_seed: dict[str, RunRecord] = field(default_factory=dict)
    counted: list[RunRecord] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def status_line(self) -> str:
        """E.g. "svae_uni: 8 of 10 seeds finished; seed 3 FAILED, seed 7 RUNNING"."""
        line = f"{self.label}: {len(self.counted)} of {len(self.expected_seeds)} seeds finished"
        problems = [
            f"seed {seed} {self.seed_status(seed)}"
            for seed in self.expected_seeds
            if self.by_seed.get(seed) not in self.counted
        ]
        parts = [line, ", ".join(problems)] if problems else [line]
        return "; ".join(parts + self.notes)

    def seed_status(self, seed: str) -> str:
        run = self.by_seed.get(seed)
        if run is None:
            return MISSING
        return run.status if run.status != "FINISHED" else "FINISHED without test metrics"

    def median_kappa_run(self) -> RunRecord | None:
        """The counted run of median test kappa (the lower median for an even count)."""
        if not self.counted:
            return None
        ranked = sorted(self.counted, key=lambda run: (run.metrics["test/kappa"], run.seed))
        return ranked[(len(ranked) - 1) // 2]


def _search(client: MlflowClient, experiment_id: str, filter_string: str) -> Iterator[Run]:
    token = None
    while True:
        page = client.search_runs(
            [experiment_id], filter_string, page_token=token, max_results=1000
        )
        yield from page
        token = page.token
        if not token:
            return


def load_sweep(client: MlflowClient, experiment: str, sweep_id: str | None = None) -> Sweep:
    """The sweep `sweep_id` (the parent's `svae_lab.sweep_id` tag), or the latest one."""
    found = client.get_experiment_by_name(experiment)
    if found is None:
        names = sorted(e.name for e in client.search_experiments())
        raise SweepNotFoundError(
            f"no MLflow experiment {experiment!r} at {client.tracking_uri}; "
            f"experiments there: {', '.join(names) or 'none'}"
        )
    is_sweep = "tags.`svae_lab.role` = 'sweep'"
    if sweep_id is None:
        parents = client.search_runs(
            [found.experiment_id], is_sweep, max_results=1, order_by=["attributes.start_time DESC"]
        )
        if not parents:
            raise SweepNotFoundError(
                f"experiment {experiment!r} has no sweep (no run tagged svae_lab.role=sweep); "
                "start one with `python -m svae_lab.train -m …`"
            )
    else:
        wanted = f"{is_sweep} and tags.`svae_lab.sweep_id` = '{sweep_id}'"
        parents = client.search_runs([found.experiment_id], wanted, max_results=1)
        if not parents:
            parents = _search(client, found.experiment_id, is_sweep)
            known = [run.data.tags.get("svae_lab.sweep_id", "?") for run in parents]
            raise SweepNotFoundError(
                f"no sweep {sweep_id!r} in experiment {experiment!r}; "
                f"sweeps there: {', '.join(known) or 'none'}"
            )
    parent = RunRecord.from_mlflow(parents[0])
    children = _search(
        client, found.experiment_id, f"tags.`mlflow.parentRunId` = '{parent.run_id}'"
    )
    records = sorted((RunRecord.from_mlflow(run) for run in children), key=lambda r: r.start_time)
    # `python -m svae_lab.evaluate` nests its scores of the trained runs here too.
    evaluations = [run for run in records if run.tags.get("svae_lab.role") == EVALUATION_ROLE]
    runs = [run for run in records if run.tags.get("svae_lab.role") != EVALUATION_ROLE]
    return Sweep(experiment, found.experiment_id, parent, runs, evaluations)


def sweep_class_names(runs: list[RunRecord]) -> list[str]:
    """The class list all runs share; differing lists cannot go into one table."""
    lists = {tuple(names) for run in runs if (names := run.class_names()) is not None}
    if len(lists) != 1:
        raise ValueError(
            "the runs of this sweep do not share one `robot.class_names` param: "
            f"found {[list(names) for names in lists] or 'none'}"
        )
    return list(lists.pop())


def sweep_obstacle_classes(runs: list[RunRecord]) -> list[str]:
    """The classes the robot labels its obstacle situations as (`robot.event_classes.<situation>`
    params), shared by all runs; empty if the runs do not record them or do not agree."""
    found = {
        tuple(run.params.get(f"robot.event_classes.{event}") for event in OBSTACLE_EVENTS)
        for run in runs
    }
    if len(found) != 1:
        return []
    return sorted(set(found.pop()) - {None})


def _natural_order(value: str) -> tuple[int, float, str]:
    """Numbers by value, before other strings by name: seeds 2 < 10, alpha 0.01 < 0.1."""
    try:
        return (0, float(value), value)
    except ValueError:
        return (1, 0.0, value)


def _method_order(method: str) -> tuple[int, str]:
    return (PAPER_ORDER.index(method), "") if method in PAPER_ORDER else (len(PAPER_ORDER), method)


def group_runs(
    runs: list[RunRecord],
    group_by: str,
    class_names: list[str],
    planned_methods: list[str] | tuple[str, ...] = (),
) -> list[Group]:
    """Rows of Table 1, in the paper's order; `group_by` is "method" or a param key.

    Grouping by a param keeps the method in the key when the sweep has several methods. Every
    group expects every seed seen anywhere in the sweep. Where a seed ran more than once, its
    latest complete run counts (else its latest run is reported). By method, a planned method
    with no run at all (a sweep killed before it started) is a row whose seeds are all missing.
    """
    if group_by != "method" and not any(group_by in run.params for run in runs):
        leaf = group_by.rsplit(".", 1)[-1]
        near = sorted({key for run in runs for key in run.params if leaf in key})
        raise ValueError(
            f"no run of this sweep has the param {group_by!r}"
            + (f"; params with {leaf!r} in their name: {', '.join(near)}" if near else "")
        )
    several_methods = len({run.method for run in runs}) > 1
    keyed: dict[tuple, list[RunRecord]] = {}
    for run in runs:
        if group_by == "method":
            key: tuple = (_method_order(run.method), run.method)
        else:
            value = run.params.get(group_by, "(unset)")
            method_key = _method_order(run.method) if several_methods else (0, "")
            key = (method_key, run.method if several_methods else "", _natural_order(value), value)
        keyed.setdefault(key, []).append(run)
    if group_by == "method":
        for method in planned_methods:
            keyed.setdefault((_method_order(method), method), [])

    seeds = sorted({run.seed for run in runs}, key=_natural_order)
    groups = []
    for key in sorted(keyed):
        members = keyed[key]
        if group_by == "method":
            label = key[1]
        else:
            label = f"{group_by}={key[3]}" + (f" ({key[1]})" if several_methods else "")
        group = Group(label=label, expected_seeds=seeds)
        for seed in seeds:
            tries = [run for run in members if run.seed == seed]
            complete = [r for r in tries if r.counts(class_names)]
            if complete:
                group.by_seed[seed] = complete[-1]
                group.counted.append(complete[-1])
            elif tries:
                group.by_seed[seed] = tries[-1]
            if len(tries) > 1:
                used = "latest complete run" if complete else "latest run"
                group.notes.append(f"seed {seed} ran {len(tries)} times, its {used} is used")
        groups.append(group)
    return groups
