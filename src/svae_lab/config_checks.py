"""Checks of a composed training config that its schemas cannot express, naming the key.

    check_config(cfg)        # first thing `train` does: before any data, model or MLflow run

A value that would otherwise fail late (a negative learning rate at the first step, with a FAILED
run left behind; `data.eval_batch_size=0` as a ZeroDivisionError; a misspelt `select_metric`
as a KeyError after training; `seed=abc` as a bare ValueError) fails here with the key and what
is expected.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from omegaconf import DictConfig, OmegaConf

from svae_lab.config import ConfigError

SELECTABLE_METRICS = ("val/avg_acc", "val/kappa")
"""Validation metrics that model selection can maximise (both logged by every method)."""


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _learning_rates(node: Any, prefix: str) -> Iterator[tuple[str, Any]]:
    """Every `lr` key under `node` (a model may have several optimisers), with its full key."""
    if isinstance(node, dict):
        for key, value in node.items():
            name = f"{prefix}.{key}"
            if key == "lr":
                yield name, value
            else:
                yield from _learning_rates(value, name)
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _learning_rates(value, f"{prefix}[{index}]")


def check_config(cfg: DictConfig) -> None:
    """Raise `ConfigError` naming the first key whose value cannot train."""
    problems = list(config_problems(cfg))
    if problems:
        raise ConfigError("; ".join(problems))


def config_problems(cfg: DictConfig) -> Iterator[str]:
    """`key: what is wrong` for each value of `cfg` that cannot train."""
    if not _is_int(cfg.seed):
        yield f"seed: {cfg.seed!r} is not an integer"
    if cfg.get("threads") is not None and not (_is_int(cfg.threads) and cfg.threads > 0):
        yield f"threads: {cfg.threads!r}, expected a positive integer or null"
    if cfg.select_metric is not None and cfg.select_metric not in SELECTABLE_METRICS:
        yield (
            f"select_metric: {cfg.select_metric!r} is not a validation metric to maximise; "
            f"expected one of {', '.join(SELECTABLE_METRICS)}, or null to test the last epoch"
        )
    for key in ("batch_size", "eval_batch_size"):
        value = cfg.data[key]
        if not (_is_int(value) and value > 0):
            yield f"data.{key}: {value!r}, expected a positive integer"
    test_fraction, val_fraction = cfg.data.test_fraction, cfg.data.val_fraction
    if not (_is_number(test_fraction) and 0 < test_fraction < 1):
        yield f"data.test_fraction: {test_fraction!r}, expected a fraction strictly between 0 and 1"
    if not (_is_number(val_fraction) and 0 <= val_fraction < 1):
        yield f"data.val_fraction: {val_fraction!r}, expected a fraction in [0, 1)"
    if cfg.model.get("calibrate") == "temperature" and val_fraction == 0:
        yield (
            "model.calibrate: 'temperature' is fitted on validation runs, but data.val_fraction "
            "is 0; set a fraction (e.g. data.val_fraction=0.1)"
        )
    if cfg.select_metric is not None and val_fraction == 0:
        yield (
            f"select_metric: {cfg.select_metric!r} selects on validation runs, but "
            f"data.val_fraction is 0; set select_metric=null (test the last epoch) or a fraction"
        )
    max_epochs = cfg.trainer.get("max_epochs")
    if max_epochs is not None and not (_is_int(max_epochs) and max_epochs > 0):
        yield f"trainer.max_epochs: {max_epochs!r}, expected a positive integer"
    for method, epochs in (cfg.get("epochs_by_method") or {}).items():
        if not (_is_int(epochs) and epochs > 0):
            yield f"epochs_by_method.{method}: {epochs!r}, expected a positive integer"
    model = OmegaConf.to_container(cfg.model, resolve=True)
    for key, value in _learning_rates(model, "model"):
        if not (_is_number(value) and value > 0):
            yield f"{key}: {value!r}, expected a positive learning rate"
