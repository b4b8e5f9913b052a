"""Score the trained runs of a sweep again under test-time sensor faults, without retraining.

    python -m svae_lab.evaluate --sweep quick corruption=blocked_sector severity=0.05,0.1,0.2
    python -m svae_lab.evaluate --sweep quick corruption=scan_delay severity=1,2,4

Always a Hydra multirun: one job per corruption × severity, each scoring every counted run of
the sweep (FINISHED, with its test metrics) on its own test runs with the fault applied to the
raw logs (`svae_lab.evaluation.corruptions`). Each (run, fault, severity) becomes a child run of
the sweep's parent run, tagged `svae_lab.role=robustness` with the trained run's method and seed,
holding the `test/…` metrics under the fault; `python -m svae_lab.report` turns them into the
robustness table and figure. A restarted evaluation skips what already finished.
"""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import hydra
import numpy as np
import torch
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from mlflow.entities import Param
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.paths import CONF_DIR
from svae_lab.core.robot import RobotConfig, load_robot
from svae_lab.data.runlog import RunLog
from svae_lab.evaluation.corruptions import check_fault
from svae_lab.evaluation.fault_scores import faulty_outputs, score_faulty_outputs
from svae_lab.evaluation.scoring import EvaluationSettings
from svae_lab.models.networks import read_network
from svae_lab.report.robustness import ROLE
from svae_lab.report.runs import RunRecord, group_runs, load_sweep, sweep_class_names
from svae_lab.tracking import store as tracking
from svae_lab.training.builders import build_datamodule, limit_threads, thread_count


def _download(client: MlflowClient, run_id: str, name: str, scratch: Path) -> Path:
    target = scratch / run_id
    target.mkdir(parents=True, exist_ok=True)
    return Path(client.download_artifacts(run_id, name, str(target)))


@dataclass
class TestData:
    """What scoring a trained run under a fault needs of its data config."""

    robot: RobotConfig
    sector_features: str  # the x_l reading the runs were trained with
    logs: Callable[[], Iterable[RunLog]]  # the raw test runs, for one pass


class TestRuns:
    """The raw test runs of each distinct data config, found once per job.

    Where the data module holds its data in memory (`data.storage`), the test runs are read
    once and kept; with memory-mapped storage every pass reads them one at a time from the scan
    cache, so a job holds the scans of one test run at a time.
    """

    def __init__(self) -> None:
        self._cache: dict[str, TestData] = {}

    def of(self, trained: DictConfig) -> TestData:
        key = OmegaConf.to_yaml({"robot": trained.robot, "data": trained.data}, resolve=True)
        if key not in self._cache:
            robot = load_robot(trained.robot)
            datamodule = build_datamodule(trained, robot)
            datamodule.setup()
            logs: Callable[[], Iterable[RunLog]] = datamodule.test_logs
            if datamodule.storage_used == "memory":  # keep the runs, let the data module go
                kept = list(datamodule.test_logs())
                logs = kept.copy
            sector_features = datamodule.settings.sector_features
            self._cache[key] = TestData(robot, sector_features, logs)
        return self._cache[key]


def _done(client, experiment_id: str, parent_id: str, source: str, cfg: DictConfig) -> bool:
    query = (
        f"tags.`mlflow.parentRunId` = '{parent_id}' and tags.`svae_lab.role` = '{ROLE}' "
        f"and tags.`svae_lab.source_run` = '{source}' and tags.corruption = '{cfg.corruption}' "
        f"and tags.severity = '{float(cfg.severity):g}' and tags.fault_seed = '{cfg.fault_seed}' "
        "and attributes.status = 'FINISHED'"
    )
    return bool(client.search_runs([experiment_id], query, max_results=1))


def evaluate_run(client, sweep, run: RunRecord, cfg: DictConfig, test_runs: TestRuns) -> str:
    """Score one trained run under the job's fault; log and return the child run's id."""
    with tempfile.TemporaryDirectory(prefix="svae_lab-evaluate-") as scratch:
        scratch = Path(scratch)
        trained = OmegaConf.load(_download(client, run.run_id, "config.yaml", scratch))
        data = test_runs.of(trained)
        stats = FeatureStats.load(_download(client, run.run_id, "model/feature_stats.json",
                                            scratch))  # fmt: skip
        network = read_network(_download(client, run.run_id, "model", scratch)).cpu()

    @torch.no_grad()
    def logits_of(x_h: np.ndarray, x_l: np.ndarray) -> np.ndarray:
        chunks = [
            network(torch.from_numpy(x_h[i : i + 4096]), torch.from_numpy(x_l[i : i + 4096]))
            for i in range(0, len(x_h), 4096)
        ]
        return torch.cat(chunks).double().numpy()

    settings = EvaluationSettings(**OmegaConf.to_container(trained.evaluation))
    outputs = faulty_outputs(
        logits_of, data.logs(), data.robot, stats, cfg.corruption, cfg.severity,
        seed=cfg.fault_seed, sector_features=data.sector_features,
    )  # fmt: skip
    metrics = score_faulty_outputs(outputs, list(data.robot.class_names), settings)
    severity = f"{float(cfg.severity):g}"
    tags = {
        "mlflow.parentRunId": sweep.parent.run_id,
        "svae_lab.role": ROLE,
        "svae_lab.source_run": run.run_id,
        "svae_lab.sweep_id": sweep.sweep_id,
        "method": run.method,
        "seed": run.seed,
        "corruption": cfg.corruption,
        "severity": severity,
        "fault_seed": str(cfg.fault_seed),
        "git_commit": tracking.git_commit(),
    }
    child = tracking.retry(
        lambda: client.create_run(
            sweep.experiment_id, run_name=f"{run.name}-{cfg.corruption}-{severity}", tags=tags
        )
    )
    child_id = child.info.run_id
    values = {"corruption": cfg.corruption, "severity": severity, "fault_seed": cfg.fault_seed,
              "source_run": run.run_id, "method": run.method, "seed": run.seed}  # fmt: skip
    params = [Param(key, str(value)) for key, value in values.items()]
    tracking.retry(lambda: client.log_batch(child_id, params=params))
    tracking.log_metrics(client, child_id, {f"test/{k}": v for k, v in metrics.items()})
    tracking.retry(lambda: client.set_terminated(child_id, "FINISHED"))
    return child_id


def evaluate(cfg: DictConfig) -> dict[str, dict[str, float]]:
    """Score every counted run of `cfg.sweep` under `cfg.corruption` at `cfg.severity`.

    Returns:
        Trained run id → kappa and average accuracy under the fault (skipped runs left out).
    """
    check_fault(cfg.corruption, float(cfg.severity))  # before a job reads anything
    limit_threads(thread_count(cfg))
    client = MlflowClient(tracking.tracking_uri(cfg.tracking_uri))
    sweep = load_sweep(client, cfg.experiment, str(cfg.sweep))
    class_names = sweep_class_names(sweep.runs)
    counted = [run for group in group_runs(sweep.runs, "method", class_names)
               for run in group.counted]  # fmt: skip
    if not counted:
        raise ValueError(f"sweep {sweep.sweep_id!r} has no finished run to evaluate")
    test_runs, results = TestRuns(), {}
    label = f"{cfg.corruption}={float(cfg.severity):g}"
    for run in tqdm(counted, desc=f"[svae_lab] {label}", unit="run"):
        parent_id, experiment_id = sweep.parent.run_id, sweep.experiment_id
        if cfg.skip_finished and _done(client, experiment_id, parent_id, run.run_id, cfg):
            print(f"[svae_lab] {label} {run.name}: already evaluated, skipped", flush=True)
            continue
        child = evaluate_run(client, sweep, run, cfg, test_runs)
        metrics = client.get_run(child).data.metrics
        results[run.run_id] = {k: metrics[f"test/{k}"] for k in ("kappa", "avg_acc")}
        print(f"[svae_lab] {label} {run.name}: kappa {metrics['test/kappa']:.3f} "
              f"(clean {run.metrics['test/kappa']:.3f}), run {child}", flush=True)  # fmt: skip
    return results


def command_line(argv: list[str]) -> list[str]:
    """`--sweep KEY` → the override `sweep=KEY`, and `--multirun` unless given."""
    out = []
    args = iter(argv)
    for arg in args:
        if arg == "--sweep":
            out.append(f"sweep={next(args, '')}")
        elif arg.startswith("--sweep="):
            out.append(f"sweep={arg.removeprefix('--sweep=')}")
        else:
            out.append(arg)
    if not {"-m", "--multirun"} & set(out):
        out.insert(0, "--multirun")
    return out


def check_swept_faults(overrides: list[str]) -> None:
    """Check every corruption × severity of the command line before Hydra starts a job: the
    overrides are read by Hydra's own parser, so values, comma lists, `range(…)` and
    `choice(…)` are all listed; what it cannot list (`interval(…)`) or parse is left to Hydra
    and to each job's own check."""
    try:
        parsed = OverridesParser.create().parse_overrides(
            [override for override in overrides if not override.startswith("-")]
        )
        swept = {
            override.key_or_group: (
                list(override.sweep_string_iterator())
                if override.is_sweep_override()
                else [str(override.value())]
            )
            for override in parsed
            if override.key_or_group in ("corruption", "severity")
        }
    except HydraException:
        return
    for corruption in swept.get("corruption", []):
        for severity in swept.get("severity", []):
            try:
                number = float(severity)
            except ValueError:
                raise ValueError(f"severity={severity}: not a number") from None
            check_fault(corruption, number)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="evaluate")
def _main(cfg: DictConfig) -> None:
    evaluate(cfg)


def main() -> None:
    # One progress bar per downloaded artefact would bury the evaluation's own lines.
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    sys.argv[1:] = command_line(sys.argv[1:])
    try:
        check_swept_faults(sys.argv[1:])
    except ValueError as error:  # bad input: exit status 2, as the other commands give it
        print(f"svae_lab.evaluate: {error}", file=sys.stderr)
        sys.exit(2)
    _main()


if __name__ == "__main__":
    main()
