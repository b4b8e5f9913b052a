"""What a training run does besides fitting and testing: Lightning callbacks, built from
`conf/callbacks/` (`_target_`) in the order it lists them, and its MLflow logger
(`tracking.logger`).

    callbacks = instantiate_callbacks(cfg)              # cfg.callbacks, in order
    record = run_record(cfg, datamodule)                # the run's identity; nothing written yet
    if cfg.skip_finished and (done := record.finished()):
        return skipped(callbacks, record, done)         # its progress line, its metrics
    with record.running():                              # RUNNING → FINISHED | FAILED
        trainer = L.Trainer(callbacks=callbacks, logger=RunLogger(record), ...)

`BestWeights` selects the epoch to test, `ThrottledProgressBar` draws a single run's bar,
`RunScores` adds the test's scores beyond the paper, `RunRecorder` logs the run's metrics, config
and artefacts, `ProgressLines` prints a line when a run starts, is skipped or ends. The run's
final metrics gather in `RunLogger.metrics`; its files go to the trainer's `default_root_dir`.
What follows the test runs in `teardown`, once the test loop has ended: outside its inference
mode (the temperature is fitted with gradients) and with the module back on the CPU.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback, ProgressBar, TQDMProgressBar
from lightning.pytorch.loggers import MLFlowLogger
from lightning.pytorch.trainer.states import TrainerFn
from omegaconf import DictConfig, OmegaConf

from svae_lab.core.outputs import writing
from svae_lab.data.datamodule import FieldDataModule
from svae_lab.evaluation.run_scores import run_test_scores
from svae_lab.tracking.stale_runs import close_stale_runs
from svae_lab.tracking.store import RunRecord, artifact_location
from svae_lab.training.artifacts import write_artifacts
from svae_lab.training.builders import hydra_config, method_name
from svae_lab.training.sweep import sweep_record
from svae_lab.training.sweep_progress import progress_line

FAILED_NOTE = "; the MLflow run is marked FAILED"


def current_sweep() -> dict[str, Any] | None:
    """The record of the sweep this job belongs to, in a Hydra multirun."""
    hydra_cfg = hydra_config()
    if hydra_cfg is not None and hydra_cfg.mode.name == "MULTIRUN":
        return sweep_record(hydra_cfg.sweep.dir)
    return None


def run_record(cfg: DictConfig, datamodule: FieldDataModule) -> RunRecord:
    """The run's MLflow record on the set-up data (identity, tags; nothing written yet). Outside a
    sweep the runs a killed process left RUNNING are closed first (a sweep does it at its start)."""
    sweep = current_sweep()
    robot = datamodule.robot.name
    record = RunRecord(cfg, method_name(cfg), robot, datamodule.fingerprint(), sweep)
    if sweep is None:
        close_stale_runs(record.client, record.experiment_id, by="a later run")
    return record


def instantiate_callbacks(cfg: DictConfig) -> list[Callback]:
    """The callbacks of `cfg.callbacks` in order (an entry set to null is left out), their
    arguments as plain dicts and lists; a progress bar only with `trainer.enable_progress_bar`
    (Lightning refuses one without)."""
    callbacks = [instantiate(entry, _convert_="all") for entry in cfg.callbacks.values() if entry]
    if not cfg.trainer.get("enable_progress_bar", True):
        callbacks = [callback for callback in callbacks if not isinstance(callback, ProgressBar)]
    return callbacks


def skipped(callbacks: list[Callback], record: RunRecord, run: Any) -> dict[str, float]:
    """The metrics of `run`, which FINISHED with the record's identity, for `train` to return
    instead of training again; the progress lines say so."""
    for callback in callbacks:
        if isinstance(callback, ProgressLines):
            callback.say(record, f"already finished in run {run.info.run_id}, skipped")
    return dict(run.data.metrics)


class RunLogger(MLFlowLogger):
    """Lightning's MLflow logger on the run of `record` (inside `record.running()`), leaving the
    run's status to the record; `metrics` gathers the run's final metrics at the test's end.

    `MLFlowLogger.finalize` marks the run FINISHED at the end of `fit`, before the test metrics
    and the artefacts are written: a job killed in between would look finished, and a restarted
    sweep would skip it. `RunRecorder` sets FINISHED as the run's last write (and
    `RunRecord.running` FAILED on an error). Here rather than in `tracking`, so that the commands
    that read the store without training (the report, export) do not import Lightning.
    """

    def __init__(self, record: RunRecord) -> None:
        super().__init__(tracking_uri=record.client.tracking_uri, run_id=record.run_id)
        self.record = record
        self.metrics: dict[str, float] = {}

    def finalize(self, status: str = "success") -> None:
        """Leave the run open (no checkpoints are logged as models here)."""


class BestWeights(Callback):
    """Model selection (docs/concepts.md#splits-seeds-and-model-selection-43): copies of the
    module's `state_dict` at its best `monitor` value (larger is better), restored when `fit`
    ends; with a `RunLogger`, `best/<monitor>` and `best/epoch` join the run's metrics.

    The weights are copied in memory after each validation that improves on the best so far (the
    first one always): nothing is written to disk or unpickled. Without a monitor (`select_metric:
    null`, the paper's protocol) nothing is selected and the last epoch's weights are tested.

    Args:
        monitor: A metric the module logs in validation, e.g. `val/avg_acc`; or None.
    """

    def __init__(self, monitor: str | None) -> None:
        self.monitor = monitor
        self.best_score: float | None = None
        self.best_epoch: int | None = None
        self.state_dict: dict[str, torch.Tensor] | None = None

    def on_validation_end(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        if trainer.sanity_checking or self.monitor is None:
            return
        if self.monitor not in trainer.callback_metrics:
            raise ValueError(
                f"select_metric: {self.monitor!r} is not logged in validation; logged: "
                f"{sorted(k for k in trainer.callback_metrics if k.startswith('val/'))}"
            )
        score = float(trainer.callback_metrics[self.monitor])
        score = -math.inf if math.isnan(score) else score
        if self.best_score is None or score > self.best_score:
            self.best_score, self.best_epoch = score, trainer.current_epoch
            self.state_dict = {k: v.detach().clone() for k, v in module.state_dict().items()}

    def on_fit_end(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        if self.monitor is not None:
            self.restore(module)

    def teardown(self, trainer: L.Trainer, module: L.LightningModule, stage: str) -> None:
        if stage != TrainerFn.TESTING:
            return
        if self.best_score is not None and isinstance(trainer.logger, RunLogger):
            best = {f"best/{self.monitor}": self.best_score, "best/epoch": self.best_epoch}
            trainer.logger.metrics |= best

    def restore(self, module: L.LightningModule) -> float:
        """Load the selected weights into `module`; returns their `monitor` value."""
        if self.state_dict is None:
            raise RuntimeError(f"no validation ran, so nothing was selected by {self.monitor}")
        module.load_state_dict(self.state_dict)
        return self.best_score


class ThrottledProgressBar(TQDMProgressBar):
    """Lightning's tqdm bar of a single run, its training bar redrawn at most every `interval_s`
    seconds: `TQDMProgressBar` redraws it and recomputes its metrics after every batch, a
    noticeable share of a small network's step. The first and the last batch of an epoch are
    always drawn, so the bar starts at once and ends on the epoch's true count and metrics.

    Args:
        interval_s: Least time between two redraws of the training bar.
    """

    def __init__(self, interval_s: float = 0.1) -> None:
        super().__init__()
        if not interval_s >= 0:
            raise ValueError(f"interval_s must be >= 0, got {interval_s!r}")
        self.interval_s = interval_s
        self._drawn_at = float("-inf")

    def on_train_epoch_start(self, trainer: Any, *args: Any) -> None:
        super().on_train_epoch_start(trainer, *args)
        self._drawn_at = float("-inf")

    def on_train_batch_end(
        self, trainer: Any, pl_module: Any, outputs: Any, batch: Any, batch_idx: int
    ) -> None:
        now = time.monotonic()
        last = batch_idx + 1 == self.total_train_batches
        if last or now - self._drawn_at >= self.interval_s:
            self._drawn_at = now
            super().on_train_batch_end(trainer, pl_module, outputs, batch, batch_idx)


class RunScores(Callback):
    """The test's scores beyond the paper (events, AP, calibration; docs/how-to/evaluation.md),
    joining the run's metrics; their files (PR curve, reliability bins, a fitted temperature) go
    to `scores/` for `RunRecorder` to log.

    Args:
        settings: `evaluation` of the train config (`EvaluationSettings`).
        calibrate: `model.calibrate`: none | temperature.
        write_files: Write those files (`tracking.log_artifacts`).
    """

    def __init__(
        self, settings: Mapping, calibrate: str = "none", write_files: bool = True
    ) -> None:
        self.settings, self.calibrate, self.write_files = settings, calibrate, write_files

    def teardown(self, trainer: L.Trainer, module: L.LightningModule, stage: str) -> None:
        if stage != TrainerFn.TESTING:
            return
        folder, datamodule = Path(trainer.default_root_dir), trainer.datamodule
        with writing(folder, "the run's scores", FAILED_NOTE):
            trainer.logger.metrics |= run_test_scores(
                module.network, datamodule, list(datamodule.robot.class_names), self.settings,
                folder / "scores" if self.write_files else None, calibrate=self.calibrate,
            )  # fmt: skip


class RunRecorder(Callback):
    """What a run records besides Lightning's epoch metrics (docs/architecture.md#tracking): the
    training set's class counts when `fit` starts; when the test ends, its metrics (the test's
    and those the callbacks listed before this one added, and `time/train_s`), its config and,
    with `log_artifacts`, its artefacts (`svae_lab.training.artifacts`); then the run is FINISHED.

    Args:
        log_artifacts: Write and log the artefacts (`tracking.log_artifacts`).
        figures: With the PNG figures among them (`tracking.log_figures`).
    """

    def __init__(self, log_artifacts: bool = True, figures: bool = True) -> None:
        self.log_artifacts, self.figures = log_artifacts, figures
        self.started = time.perf_counter()  # built first in `train`: the data's setup counts

    def on_fit_start(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        counts = trainer.datamodule.train_class_counts()
        trainer.logger.record.log_metrics({f"data/n_train/{k}": n for k, n in counts.items()})

    def teardown(self, trainer: L.Trainer, module: L.LightningModule, stage: str) -> None:
        if stage != TrainerFn.TESTING:
            return
        logger, datamodule = trainer.logger, trainer.datamodule
        run, folder = logger.record, Path(trainer.default_root_dir)
        metrics = {key: float(value) for key, value in trainer.logged_metrics.items()}
        metrics |= logger.metrics
        metrics["time/train_s"] = time.perf_counter() - self.started
        logger.metrics = metrics
        run.log_metrics(metrics, step=trainer.global_step)
        store = artifact_location(run.client, run.run_id)
        with writing(store, "the run's config", FAILED_NOTE):
            run.log_config()
        if self.log_artifacts:
            with writing(folder, "the run's artefacts", FAILED_NOTE):
                write_artifacts(
                    module, datamodule, datamodule.robot, folder / "out", figures=self.figures
                )
            with writing(store, "the run's artefacts", FAILED_NOTE):
                run.log_artifacts(folder / "out")
                if (folder / "scores").is_dir():  # PR curve, reliability bins (`RunScores`)
                    run.log_artifacts(folder / "scores")
        run.mark_finished()


class ProgressLines(Callback):
    """`[svae_lab] svae seed=3: training, 30 epochs`: one line when a run starts, is skipped or
    ends (after `RunRecorder`: its kappa, average accuracy and time); in a sweep with the count
    of runs done and the time left (`svae_lab.training.sweep_progress`). Lines rather than a bar:
    the parallel jobs of a sweep share one terminal, or a SLURM log each."""

    def on_fit_start(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        self.say(trainer.logger.record, f"training, {trainer.max_epochs} epochs")

    def teardown(self, trainer: L.Trainer, module: L.LightningModule, stage: str) -> None:
        if stage != TrainerFn.TESTING:
            return
        metrics, record = trainer.logger.metrics, trainer.logger.record
        scores = f"kappa {metrics['test/kappa']:.3f}, avg acc {metrics['test/avg_acc']:.3f}"
        self.say(record, f"{scores}, {metrics['time/train_s']:.0f} s (run {record.run_id})")

    @staticmethod
    def say(record: RunRecord, text: str) -> None:
        """Print `svae seed=3 loss.alpha_factor=10: text`: the method, the seed and the values of
        the other keys the sweep varies."""
        cfg, swept = record.cfg, (record.sweep or {}).get("swept", [])
        values = [f"seed={cfg.seed}", *(f"{k}={OmegaConf.select(cfg, k)}" for k in swept)]
        line = f"{' '.join([record.method, *values])}: {text}"
        if record.sweep:
            line = progress_line(record.sweep, record.client, line)
        print(f"[svae_lab] {line}", flush=True)
