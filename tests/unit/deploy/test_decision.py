"""The reset hold (appendix B) and the k-of-n debounce: known answers, batch == streaming."""

import numpy as np
import pytest

from svae_lab.deploy.decision import (
    DecisionSettings,
    DecisionState,
    debounce,
    decide,
    discontinuities,
    hold,
)
from svae_lab.figures.timeline import hold_over_resets


def stream(classes, t, reset, settings, period_s=1.0):
    state = DecisionState(settings, period_s=period_s)
    times = [None] * len(classes) if t is None else t
    return np.array([state.step(c, ti, r) for c, ti, r in zip(classes, times, reset)])


def both(classes, t, reset, settings, period_s=None):
    batch = decide(np.array(classes), None if t is None else np.array(t), np.array(reset),
                   settings, period_s=period_s)  # fmt: skip
    streamed = stream(classes, t, reset, settings, period_s or 1.0)
    np.testing.assert_array_equal(batch, streamed)
    return batch.tolist()


T10 = [0.2 * i for i in range(10)]
NO_RESET = [False] * 10


def test_default_holds_only_the_reset_step_like_the_figures():
    classes = [0, 1, 1, 2, 2, 0, 0, 3, 3, 0]
    reset = [False, False, False, True, False, True, True, False, False, False]
    assert both(classes, T10, reset, DecisionSettings()) == [0, 1, 1, 1, 2, 2, 2, 3, 3, 0]
    expected, _ = hold_over_resets(np.array(classes), np.eye(4)[classes], np.array(reset))
    assert both(classes, T10, reset, DecisionSettings()) == expected.tolist()


def test_hold_lasts_hold_s_seconds_and_a_reset_inside_extends_it():
    classes = [1, 1, 0, 0, 0, 0, 0, 0, 0, 2]
    reset = [False, False, True, False, False, True, False, False, False, False]
    # reset at t=0.4 holds class 1 while t < 0.4 + 0.5 (steps 2-4); the reset at t=1.0 extends
    # it to t < 1.5 (steps 5-7), still class 1; then the detector's own decisions again.
    settings = DecisionSettings(hold_s=0.5)
    assert both(classes, T10, reset, settings) == [1, 1, 1, 1, 1, 1, 1, 1, 0, 2]


def test_time_gap_is_a_discontinuity():
    classes = [3, 3, 0, 0, 0]
    t = [0.0, 0.2, 5.0, 5.2, 5.4]
    assert both(classes, t, [False] * 5, DecisionSettings(max_gap_s=1.0)) == [3, 3, 3, 0, 0]
    assert both(classes, t, [False] * 5, DecisionSettings(max_gap_s=None)) == [3, 3, 0, 0, 0]
    jumps = discontinuities(np.array(t), np.zeros(5, bool), max_gap_s=1.0)
    assert jumps.tolist() == [False, False, True, False, False]


def test_reset_at_the_first_step_holds_nothing():
    assert both([2, 0, 1], [0.0, 0.2, 0.4], [True, False, False], DecisionSettings(hold_s=1.0)) == [
        2, 0, 1
    ]  # fmt: skip


def test_no_hold():
    classes = [1, 2, 3]
    assert both(classes, [0, 1, 2], [False, True, True], DecisionSettings(hold_s=None)) == classes


def test_debounce_two_of_three():
    classes = [0, 1, 0, 1, 1, 2, 1, 2, 2, 0]
    settings = DecisionSettings(hold_s=None, debounce_k=2, debounce_n=3)
    # switches at the 2nd vote within 3 steps: 1 at step 3, 2 at step 7 (steps 5 and 7)
    assert both(classes, T10, NO_RESET, settings) == [0, 0, 0, 1, 1, 1, 1, 2, 2, 2]
    assert debounce(np.array(classes), 2, 3).tolist() == [0, 0, 0, 1, 1, 1, 1, 2, 2, 2]


def test_debounce_window_empties_at_a_reset():
    classes = [1, 0, 1, 1]
    settings = DecisionSettings(hold_s=None, debounce_k=2, debounce_n=3)
    assert both(classes, [0, 1, 2, 3], [False] * 4, settings) == [0, 0, 1, 1]
    # the reset before step 2 throws away step 0's vote: step 2's is the first, step 3 switches
    assert both(classes, [0, 1, 2, 3], [False, False, True, False], settings) == [0, 0, 0, 1]


def test_debounce_then_hold():
    classes = [1, 1, 1, 0, 0, 0]
    settings = DecisionSettings(hold_s=0.0, debounce_k=3, debounce_n=3)
    # debounced: 0 0 1 1 1 1 (needs three fresh votes for 0 after the reset at step 3);
    # the reset step itself holds 1 from step 2
    assert both(classes, [0, 1, 2, 3, 4, 5], [False, False, False, True, False, False],
                settings) == [0, 0, 1, 1, 1, 0]  # fmt: skip


def test_steps_without_times_use_the_period():
    classes = [2, 0, 0, 0, 0]
    reset = [False, True, False, False, False]
    settings = DecisionSettings(hold_s=0.3)
    assert both(classes, None, reset, settings, period_s=0.1) == [2, 2, 2, 2, 0]


@pytest.mark.parametrize("seed", range(30))
def test_batch_equals_streaming_on_random_runs(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 120))
    classes = rng.choice(4, size=n, p=[0.6, 0.2, 0.1, 0.1])
    t = np.cumsum(rng.choice([0.2, 0.2, 0.2, 0.4, 2.0], size=n))
    reset = rng.random(n) < 0.08
    k = int(rng.integers(1, 5))
    settings = DecisionSettings(
        hold_s=[None, 0.0, 0.2, 0.5, 1.3][seed % 5],
        max_gap_s=[None, 1.0][seed % 2],
        debounce_k=k,
        debounce_n=k + int(rng.integers(0, 3)),
    )
    both(classes.tolist(), t.tolist(), reset.tolist(), settings)


def test_hold_alone_matches_the_paper_rule():
    decisions = np.array([0, 1, 2, 3])
    jumps = np.array([False, True, True, False])
    assert hold(decisions, np.arange(4.0), jumps, 0.0).tolist() == [0, 0, 0, 3]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"hold_s": -1.0}, "hold_s"),
        ({"max_gap_s": 0.0}, "max_gap_s"),
        ({"debounce_k": 0}, "debounce_k"),
        ({"debounce_k": 3, "debounce_n": 2}, "debounce_k"),
        ({"debounce_n": 1.5}, "debounce_n"),
    ],
)
def test_bad_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DecisionSettings(**kwargs)


def test_bad_runs():
    with pytest.raises(ValueError, match=r"t\[2\]"):
        decide(np.array([0, 1, 1]), np.array([0.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="reset"):
        decide(np.array([0, 1, 1]), np.arange(3.0), np.array([True]))
    with pytest.raises(ValueError, match=r"classes\[1\]"):
        decide(np.array([0, -1]), np.arange(2.0))
    state = DecisionState()
    state.step(0, t=1.0)
    with pytest.raises(ValueError, match="reset=True"):
        state.step(0, t=0.5)
    assert state.step(1, t=0.5, reset=True) == 0  # a clock jump with a reset is a discontinuity
    assert state.holding
