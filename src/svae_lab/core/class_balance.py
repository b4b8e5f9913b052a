"""How the training set treats each class (paper §4.2): the `balance` rules that a robot config
names per class and `data.balance` overrides; `svae_lab.data.balance` applies them.

    rule = ClassBalance(keep=1 / 7)          # normal driving: keep 1 in 7, no copies
    check_balance(rule, "robot.balance.normal")
"""

from __future__ import annotations

from dataclasses import dataclass

from svae_lab.core.config_error import ConfigError


@dataclass
class ClassBalance:
    """How the training set treats one class: keep a fraction, then add noisy copies.

    The final count is about `keep × copies × n`: the kept originals plus `copies − 1`
    noisy copies of each (paper §4.2: normal keep 1/7; authors' code: copies 3/2/2).
    """

    keep: float = 1.0
    copies: int = 1


def check_balance(rule: ClassBalance, key: str) -> None:
    """Raise a `ConfigError` naming `key` unless 0 < keep ≤ 1 and copies ≥ 1."""
    if not 0 < rule.keep <= 1:
        raise ConfigError(f"{key}.keep: must be in (0, 1], got {rule.keep}")
    if rule.copies < 1:
        raise ConfigError(f"{key}.copies: must be >= 1, got {rule.copies}")
