"""Checks of a composed training config that its schemas cannot express, naming the key.

    check_config(cfg)        # first thing `train` does: before any data, model or MLflow run

Every number in the config must be finite (`nan` and `inf` are refused at any key, the robot's
too), and each key of the training config in its range (`RANGES`); the robot's and the
simulator's ranges are checked by their schemas (`svae_lab.core.config.load_config`). A value that
would otherwise fail late (a negative learning rate at the first step, with a FAILED run left
behind;
`data.eval_batch_size=0` as a ZeroDivisionError; `model.loss.alpha_factor=inf` inside
scikit-learn after an epoch; a misspelt `select_metric` as a KeyError after training; `seed=abc`
as a bare ValueError) fails here with the key and what is expected.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterator
from typing import Any

from omegaconf import DictConfig, OmegaConf

from svae_lab.core.config import ConfigError
from svae_lab.deploy.decision import DecisionSettings

SELECTABLE_METRICS = ("val/avg_acc", "val/kappa")
"""Validation metrics that model selection can maximise (both logged by every method)."""
SEED_LIMIT = 2**32
"""Seeds are what NumPy takes: integers in [0, 2**32)."""


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _positive_int(value: Any) -> bool:
    return _is_int(value) and value > 0


def _at_least(low: float, above: bool = False) -> Callable[[Any], bool]:
    return lambda value: _is_number(value) and (value > low if above else value >= low)


def _optional(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda value: value is None or check(value)


def _fraction(value: Any) -> bool:
    return _is_number(value) and 0 < value < 1


def _batches_limit(value: Any) -> bool:
    """Lightning's `limit_*_batches`: a number of batches, or a fraction of them."""
    return _is_int(value) and value >= 0 or _is_number(value) and 0 <= value <= 1


def _seed(value: Any) -> bool:
    return _is_int(value) and 0 <= value < SEED_LIMIT


POSITIVE = "expected a positive integer"
RANGES: list[tuple[str, Callable[[Any], bool], str]] = [
    (r"seed|data\.split_seed", _seed, "expected a seed in [0, 2**32)"),
    (r"threads", _optional(_positive_int), "expected a positive integer or null"),
    (r"data\.(eval_)?batch_size", _positive_int, POSITIVE),
    (r"data\.test_fraction", _fraction, "expected a fraction strictly between 0 and 1"),
    (
        r"data\.val_fraction",
        lambda v: _is_number(v) and 0 <= v < 1,
        "expected a fraction in [0, 1)",
    ),
    (r"data\.(range|sector)_noise", _at_least(0), "expected a noise scale >= 0"),
    (r"data\.mmap_threshold_gb", _at_least(0, above=True), "expected a size in GB > 0"),
    (r"data\.balance\.\w+\.keep", lambda v: _is_number(v) and 0 < v <= 1, "expected (0, 1]"),
    (r"data\.balance\.\w+\.copies", _positive_int, "expected a number of copies >= 1"),
    (r"evaluation\.tolerance_s", _at_least(0), "expected seconds >= 0"),
    (r"epochs_by_method\.\w+", _positive_int, POSITIVE),
    (r"model\.(latent_dim|n_components|max_iter)", _positive_int, POSITIVE),
    (
        r"model\.(vae|classifier)_epochs",
        _optional(_positive_int),
        "expected null or a positive integer",
    ),
    (r"model\.(\w+_)?hidden\[\d+\]", _positive_int, "expected a layer width >= 1"),
    (r"model\.(.+\.)?lr", _at_least(0, above=True), "expected a positive learning rate"),
    (r"model\.loss\.sigma2", _at_least(0, above=True), "expected a variance > 0"),
    (r"model\.loss\.alpha_factor", _at_least(0), "expected a weight >= 0"),
    (r"trainer\.max_epochs", _optional(_positive_int), POSITIVE),
    (r"trainer\.devices", lambda v: not _is_number(v) or _positive_int(v), "expected >= 1"),
    (r"trainer\.log_every_n_steps", _positive_int, POSITIVE),
    (r"trainer\.num_sanity_val_steps", lambda v: _is_int(v) and v >= -1, "expected -1 or >= 0"),
    (
        r"trainer\.limit_(train|val)_batches",
        _optional(_batches_limit),
        "expected a number of batches >= 0 or a fraction in [0, 1]",
    ),
]
"""(dotted keys of the composed config, whether a value is in range, what is expected); a key
a config does not have (a method without `latent_dim`) is not checked. The robot's and the
simulator's keys are their schemas' (`RobotConfig`, `SimulatorConfig`)."""


def _leaves(node: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """Every value under `node` that is not a dict or a list, with its dotted key."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _leaves(value, f"{prefix}[{index}]")
    else:
        yield prefix, node


def _non_finite(value: Any) -> bool:
    return isinstance(value, float) and not math.isfinite(value)


def check_config(cfg: DictConfig) -> None:
    """Raise `ConfigError` naming every key whose value cannot train."""
    problems = list(config_problems(cfg))
    if problems:
        raise ConfigError("; ".join(problems))


def config_problems(cfg: DictConfig) -> Iterator[str]:
    """`key: what is wrong` for each value of `cfg` that cannot train."""
    values = OmegaConf.to_container(cfg, resolve=True)
    for key, value in _leaves(values):
        if _non_finite(value):
            yield f"{key}: {value}, expected a finite number"
            continue
        rule = next((rule for rule in RANGES if re.fullmatch(rule[0], key)), None)
        if rule is None or rule[1](value):
            continue
        if key.endswith("seed") and not _is_int(value):
            yield f"{key}: {value!r} is not an integer"
        else:
            yield f"{key}: {value!r}, {rule[2]}"
    if cfg.select_metric is not None and cfg.select_metric not in SELECTABLE_METRICS:
        yield (
            f"select_metric: {cfg.select_metric!r} is not a validation metric to maximise; "
            f"expected one of {', '.join(SELECTABLE_METRICS)}, or null to test the last epoch"
        )
    if cfg.data.val_fraction == 0 and cfg.select_metric is not None:
        yield (
            f"select_metric: {cfg.select_metric!r} selects on validation runs, but "
            f"data.val_fraction is 0; set select_metric=null (test the last epoch) or a fraction"
        )
    if cfg.data.val_fraction == 0 and cfg.model.get("calibrate") == "temperature":
        yield (
            "model.calibrate: 'temperature' is fitted on validation runs, but data.val_fraction "
            "is 0; set a fraction (e.g. data.val_fraction=0.1)"
        )
    decision = values.get("evaluation", {}).get("decision") or {}
    if not any(_non_finite(value) for value in decision.values()):
        try:  # the ranges and how debounce_k and debounce_n relate, as the decision checks them
            DecisionSettings(**decision)
        except (TypeError, ValueError) as error:
            yield f"evaluation.decision.{error}"
