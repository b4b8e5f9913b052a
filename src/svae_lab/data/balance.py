"""Class balance of the training set (paper §4.2): keep a fraction of each class, then add copies
with multiplicative noise.

    rules = balance_rules(robot.balance, robot.class_names, "robot 'terrasentia'")
    originals, rows = balance_plan(y, rules, seed=0)
    x_h_copies, x_l_copies = noisy_copies(x_h[rows], x_l[rows], rng, 0.1, 0.4, SECTORS)

Authors' code: normal keeps 1 in 7; untraversable obstacles get 3 copies in all, row collisions
and traversable obstacles 2 (`copies` counts the original). The noise is ranges ×(1 + 0.1ε) and
sector means ×(1 + 0.4ε), clipped to [0, 1]; the wheel speeds are copied unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from svae_lab.core.class_balance import ClassBalance, check_balance
from svae_lab.core.config_error import ConfigError

UNDERSAMPLING_MODES = ("random", "stride")


def balance_rules(
    given: Mapping[str, Any], class_names: Sequence[str], owner: str, key: str = "data.balance"
) -> list[ClassBalance]:
    """One checked `ClassBalance` per class, in label order (a class not in `given` is kept
    whole); `owner` names whose classes these are in the error for an unknown class."""
    unknown = set(given) - set(class_names)
    if unknown:
        raise ConfigError(
            f"{key}: class(es) {sorted(unknown)} are not among {owner} classes {list(class_names)}"
        )
    rules = []
    for name in class_names:
        rule = given.get(name, ClassBalance())
        if not isinstance(rule, ClassBalance):
            rule = ClassBalance(**dict(rule))
        check_balance(rule, f"{key}.{name}")
        rules.append(rule)
    return rules


def balance_plan(
    y: np.ndarray, rules: Sequence[ClassBalance], seed: int, undersampling: str = "random"
) -> tuple[np.ndarray, np.ndarray]:
    """Rows of (N,) labels `y` kept as originals, and the rows to copy with noise.

    A class with keep < 1 keeps `round(keep × n)` of its rows drawn at random with `seed`
    (`undersampling="random"`), or every k-th of its rows in order, k = round(1 / keep), from
    the first (`"stride"`: the authors' `count % 7 == 0` over the normal steps of their files).
    """
    if undersampling not in UNDERSAMPLING_MODES:
        raise ValueError(f"undersampling: one of {UNDERSAMPLING_MODES}, got {undersampling!r}")
    rng = np.random.default_rng(seed)
    kept, copies = [], []
    for label, rule in enumerate(rules):
        rows = np.flatnonzero(y == label)
        if undersampling == "stride" and rule.keep < 1:
            rows = rows[:: max(1, round(1 / rule.keep))]
        else:
            n_keep = max(1, round(rule.keep * len(rows))) if len(rows) else 0
            rows = np.sort(rng.choice(rows, size=n_keep, replace=False))
        kept.append(rows)
        copies.extend([rows] * (rule.copies - 1))
    empty = np.zeros(0, np.int64)
    return np.concatenate(kept), np.concatenate(copies) if copies else empty


def noisy_copies(
    x_h: np.ndarray,
    x_l: np.ndarray,
    rng: np.random.Generator,
    range_noise: float,
    sector_noise: float,
    sectors: slice,
) -> tuple[np.ndarray, np.ndarray]:
    """(N, H) x_h and (N, L) x_l of the rows to copy → their noisy copies, clipped to [0, 1];
    `sectors` are the columns of x_l that hold sector means (`svae_lab.data.features.SECTORS`).
    The draws: the (N, H) range noise first, then the sectors' (`CopyNoise` relies on it)."""
    x_h = noisy_scans(x_h, rng.standard_normal(x_h.shape, dtype=np.float32), range_noise)
    return x_h, noisy_sectors(x_l, rng, sector_noise, sectors)


def noisy_scans(x_h: np.ndarray, epsilon: np.ndarray, range_noise: float) -> np.ndarray:
    """(N, H) x_h × (1 + range_noise · ε) for (N, H) float32 ε, clipped to [0, 1]."""
    return np.clip(x_h * (1 + range_noise * epsilon), 0.0, 1.0)


def noisy_sectors(
    x_l: np.ndarray, rng: np.random.Generator, sector_noise: float, sectors: slice
) -> np.ndarray:
    """(N, L) x_l with its sector columns × (1 + sector_noise · ε), clipped to [0, 1]."""
    x_l = x_l.copy()
    means = x_l[:, sectors]
    x_l[:, sectors] = means * (1 + sector_noise * rng.standard_normal(means.shape))
    x_l[:, sectors] = np.clip(x_l[:, sectors], 0.0, 1.0)
    return x_l


class CopyNoise:
    """The range noise of `noisy_copies`, drawn again for any copy, in any order.

    `noisy_copies` draws the (N, H) noise of all N copies in one call; a copy's H values depend
    on every draw before it (the normal sampler rejects a variable number of draws). This walks
    the same stream once, keeping the generator's state where each copy's noise begins, so a
    batch regenerates the noise of its own copies, bit for bit, without holding (N, H) floats.
    `rng` is then where `noisy_copies` would draw the sector noise.
    """

    def __init__(self, rng: np.random.Generator, n_copies: int, n_beams: int):
        self.n_beams = n_beams
        self.states = []
        for _ in range(n_copies):
            self.states.append(rng.bit_generator.state)
            rng.standard_normal(n_beams, dtype=np.float32)
        self._rng = np.random.Generator(type(rng.bit_generator)())

    def __call__(self, copies: np.ndarray) -> np.ndarray:
        """(n,) copy numbers → (n, H) float32 ε, as `noisy_copies` drew them."""
        epsilon = np.empty((len(copies), self.n_beams), np.float32)
        for row, copy in enumerate(copies):
            self._rng.bit_generator.state = self.states[copy]
            epsilon[row] = self._rng.standard_normal(self.n_beams, dtype=np.float32)
        return epsilon
