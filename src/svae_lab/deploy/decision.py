"""Decisions from per-step classes: the reset hold of the paper's appendix B and a k-of-n debounce.

    from svae_lab.deploy.decision import DecisionSettings, decide, DecisionState
    held = decide(probs.argmax(axis=1), run.t, run.reset, DecisionSettings(hold_s=1.0))
    state = DecisionState(DecisionSettings(hold_s=1.0))          # the same, one step at a time
    held_t = state.step(raw_class, t=t, reset=reset)

The raw decision of a step is its most probable class. The held decision, what a robot acts on:
1. **Debounce** (k-of-n, optional): the decision switches to the step's raw class only when at
   least `debounce_k` of the last `debounce_n` raw classes (this step included) are that class;
   otherwise it stays. It starts at class 0 (normal). A discontinuity (below) empties the window:
   votes cast before the robot was moved say nothing about where it is now (k = n = 1: none).
2. **Hold** (appendix B): at a discontinuity, the operator's `reset` flag or a time gap to the
   previous step larger than `max_gap_s`, the output keeps the decision of the step before it, for
   that step and every later step with `t < t_discontinuity + hold_s` (`hold_s = 0`: the
   discontinuity step only, as the paper does for its Fig. 5b). A discontinuity inside a hold
   extends it and keeps the same decision. At a run's first step there is nothing to hold.
   `hold_s = None` turns the hold off.

`decide` (whole runs, vectorised) and `DecisionState` (streaming) are two implementations of the
same rule; tests/unit/deploy/test_decision.py checks them equal step for step.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

import numpy as np
from pydantic import ConfigDict, StrictFloat, StrictInt

from svae_lab.core.json_file import FieldProblem


@dataclass(frozen=True)
class DecisionSettings:
    """How raw classes become held decisions (saved in a bundle's `detector.json`)."""

    # pydantic reads this part of detector.json (`DetectorSpec.decision`); it builds a dataclass
    # from a JSON object only outside strict mode, so the fields carry the strictness themselves.
    __pydantic_config__ = ConfigDict(strict=False, extra="forbid", allow_inf_nan=False)

    hold_s: StrictFloat | None = 0.0  # keep the previous decision this long after a discontinuity
    max_gap_s: StrictFloat | None = None  # a longer gap between steps is a discontinuity
    debounce_k: StrictInt = 1  # switch to a class only when k of the last n raw classes are it
    debounce_n: StrictInt = 1

    def __post_init__(self) -> None:
        if self.hold_s is not None and not (math.isfinite(self.hold_s) and self.hold_s >= 0):
            raise FieldProblem("hold_s", f"must be a finite number >= 0 or None, got {self.hold_s}")
        if self.max_gap_s is not None and not self.max_gap_s > 0:
            raise FieldProblem("max_gap_s", f"must be > 0 or None, got {self.max_gap_s}")
        for key in ("debounce_k", "debounce_n"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise FieldProblem(key, f"must be an integer >= 1, got {value!r}")
        if self.debounce_k > self.debounce_n:
            raise FieldProblem(
                "debounce_k", f"must be <= debounce_n={self.debounce_n}, got {self.debounce_k}"
            )

    def to_dict(self) -> dict:
        return asdict(self)


INITIAL_DECISION = 0
"""The decision before any vote is cast: class 0, normal operation."""


def _check_run(
    classes: np.ndarray, t: np.ndarray | None, reset: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    classes = np.asarray(classes)
    if classes.ndim != 1 or not np.issubdtype(classes.dtype, np.integer):
        raise ValueError(
            f"classes: expected a (T,) integer array, got {classes.dtype} {classes.shape}"
        )
    if (classes < 0).any():
        step = int(np.flatnonzero(classes < 0)[0])
        raise ValueError(f"classes[{step}]: must be a class index >= 0, got {classes[step]}")
    n_steps = classes.shape[0]
    if t is not None:
        t = np.asarray(t, dtype=np.float64)
        if t.shape != (n_steps,):
            raise ValueError(f"t: expected shape ({n_steps},), got {t.shape}")
        if not np.isfinite(t).all():
            raise ValueError(f"t[{int(np.flatnonzero(~np.isfinite(t))[0])}]: must be finite")
        if (np.diff(t) <= 0).any():
            step = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
            raise ValueError(f"t[{step}] = {t[step]} does not increase from t[{step - 1}]")
    reset = np.zeros(n_steps, bool) if reset is None else np.asarray(reset, dtype=bool)
    if reset.shape != (n_steps,):
        raise ValueError(f"reset: expected shape ({n_steps},), got {reset.shape}")
    return classes, t, reset


def discontinuities(
    t: np.ndarray | None, reset: np.ndarray, max_gap_s: float | None = None
) -> np.ndarray:
    """(T,) True where a step follows a reset or a gap larger than `max_gap_s` (never step 0)."""
    jumps = np.asarray(reset, dtype=bool).copy()
    if max_gap_s is not None and t is not None:
        jumps[1:] |= np.diff(np.asarray(t, dtype=np.float64)) > max_gap_s
    jumps[:1] = False  # nothing comes before the first step: nothing to hold, no window to empty
    return jumps


def debounce(classes: np.ndarray, k: int, n: int, restart: np.ndarray | None = None) -> np.ndarray:
    """k-of-n debounce of (T,) raw classes; the window empties where `restart` is True.

    Returns:
        (T,) int64 debounced decisions, starting from `INITIAL_DECISION`.
    """
    classes, _, restart = _check_run(classes, None, restart)
    n_steps = classes.shape[0]
    if n_steps == 0:
        return np.zeros(0, np.int64)
    steps = np.arange(n_steps)
    # The window of step j is [max(j - n + 1, start of j's segment), j].
    segment_start = np.maximum.accumulate(np.where(restart, steps, 0))  # (T,)
    window_start = np.maximum(steps - n + 1, segment_start)  # (T,)
    one_hot = np.zeros((n_steps + 1, int(classes.max()) + 1), np.int64)  # row 0: nothing yet
    one_hot[steps + 1, classes] = 1
    votes = np.cumsum(one_hot, axis=0)  # (T + 1, C): votes[j] counts steps < j
    own_votes = votes[steps + 1, classes] - votes[window_start, classes]  # (T,)
    switch = own_votes >= k
    last_switch = np.maximum.accumulate(np.where(switch, steps, -1))  # (T,) -1: none yet
    return np.where(last_switch >= 0, classes[last_switch], INITIAL_DECISION).astype(np.int64)


def hold(
    decisions: np.ndarray, t: np.ndarray, jumps: np.ndarray, hold_s: float | None
) -> np.ndarray:
    """Keep the decision from before each discontinuity (`jumps`) for `hold_s` seconds.

    Args:
        decisions: (T,) decisions before the hold.
        t: (T,) strictly increasing times in seconds.
        jumps: (T,) True at discontinuities (see `discontinuities`); step 0 is never held.
        hold_s: the hold after each discontinuity (0: that step only; None: no hold).

    Returns:
        (T,) int64 held decisions.
    """
    decisions, t, jumps = _check_run(decisions, t, jumps)
    decisions = decisions.astype(np.int64)
    if hold_s is None or decisions.shape[0] == 0:
        return decisions
    steps = np.arange(decisions.shape[0])
    starts = np.flatnonzero(jumps[1:]) + 1  # (D,) never step 0
    # A hold covers its own step and all later ones with t < t_start + hold_s (same test as the
    # streaming state, so both agree to the last float).
    ends = np.maximum(np.searchsorted(t, t[starts] + hold_s, side="left"), starts + 1)  # (D,)
    reach = np.full(decisions.shape[0], -1, np.int64)
    reach[starts] = ends
    held = np.maximum.accumulate(reach) > steps  # (T,) inside some hold
    source = np.maximum.accumulate(np.where(held, 0, steps))  # (T,) last step not held
    return decisions[source]


def decide(
    classes: np.ndarray,
    t: np.ndarray | None = None,
    reset: np.ndarray | None = None,
    settings: DecisionSettings | None = None,
    period_s: float | None = None,
) -> np.ndarray:
    """Held decisions of one run: debounce, then the appendix-B hold (see the module docstring).

    Args:
        classes: (T,) raw classes, usually `probs.argmax(axis=1)`.
        t: (T,) strictly increasing step times in seconds; None: steps `period_s` apart.
        reset: (T,) True where the operator repositioned the robot before the step.
        settings: hold and debounce; the default holds the reset steps only, as the paper.
        period_s: the nominal step period, needed only when `t` is None and a hold is set.

    Returns:
        (T,) int64 held decisions.
    """
    settings = settings or DecisionSettings()
    classes, t, reset = _check_run(classes, t, reset)
    if t is None:
        if period_s is None and settings.hold_s is not None:
            raise ValueError("decide: pass t, or period_s to time the hold by step count")
        t = np.arange(classes.shape[0]) * float(period_s or 1.0)
    jumps = discontinuities(t, reset, settings.max_gap_s)
    debounced = debounce(classes, settings.debounce_k, settings.debounce_n, restart=jumps)
    return hold(debounced, t, jumps, settings.hold_s)


class DecisionState:
    """`decide`, one step at a time (what the streaming detector keeps between scans).

    Args:
        settings: hold and debounce.
        period_s: the nominal step period, used for steps given without a time.
    """

    def __init__(self, settings: DecisionSettings | None = None, period_s: float = 1.0) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s: must be > 0, got {period_s}")
        self.settings = settings or DecisionSettings()
        self.period_s = float(period_s)
        self.clear()

    def clear(self) -> None:
        """Forget everything: the next step is the first of a run."""
        self._window: deque[int] = deque(maxlen=self.settings.debounce_n)
        self._debounced = INITIAL_DECISION
        self._output: int | None = None  # the last held decision; None before the first step
        self._last_t: float | None = None
        self._anchor_t, self._untimed = 0.0, -1  # steps without a time: anchor + untimed × period
        self._held: int | None = None  # the decision being held, None outside a hold
        self._hold_until = -math.inf

    @property
    def holding(self) -> bool:
        """Whether the last step's decision was held from before a discontinuity."""
        return self._held is not None

    def step(self, raw_class: int, t: float | None = None, reset: bool = False) -> int:
        """The held decision of one step given its raw class, time (s) and reset flag."""
        raw_class = int(raw_class)
        if raw_class < 0:
            raise ValueError(f"raw_class: must be a class index >= 0, got {raw_class}")
        first = self._output is None
        if t is None:
            # Counted from the last given time (not summed), to match `decide`'s t = k × period.
            untimed = self._untimed + 1
            anchor_t = self._anchor_t
            t = anchor_t + untimed * self.period_s
        else:
            t, anchor_t, untimed = float(t), float(t), 0
            if not math.isfinite(t):
                raise ValueError(f"t: must be finite, got {t}")
        if not first and t <= self._last_t and not reset:
            raise ValueError(
                f"t = {t} does not increase from the previous step's {self._last_t}; "
                "pass reset=True after a clock jump"
            )
        self._anchor_t, self._untimed = anchor_t, untimed
        gap = self.settings.max_gap_s
        jump = not first and (bool(reset) or (gap is not None and t - self._last_t > gap))
        self._last_t = t

        if jump:
            self._window.clear()
        self._window.append(raw_class)
        if self._window.count(raw_class) >= self.settings.debounce_k:
            self._debounced = raw_class

        if jump and self.settings.hold_s is not None:
            if self._held is None:
                self._held = self._output
            self._hold_until = max(self._hold_until, t + self.settings.hold_s)
            self._output = self._held
        elif self._held is not None and t < self._hold_until:
            self._output = self._held
        else:
            self._held, self._hold_until = None, -math.inf
            self._output = self._debounced
        return self._output
