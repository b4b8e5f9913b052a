"""Event-level metrics on hand-made sequences whose answers are worked out by hand."""

import numpy as np
import pytest

from svae_lab.evaluation.events import (
    Episode,
    detection_windows,
    event_metrics,
    find_alarms,
    find_episodes,
    step_seconds,
)

CLASSES = ["normal", "row_collision", "untraversable_obstacle", "traversable_obstacle"]

# One run at 5 Hz (0.2 s a step). Two episodes: row collision at steps 2-4 (onset 0.4 s),
# traversable obstacle at steps 7-8 (onset 1.4 s).
Y_TRUE = np.array([0, 0, 1, 1, 1, 0, 0, 3, 3, 0, 0, 0])
Y_PRED = np.array([0, 2, 0, 1, 1, 0, 0, 0, 0, 0, 3, 0])
T = np.arange(12) * 0.2
RUN = np.zeros(12, int)


def test_episodes_are_maximal_spans_of_one_anomaly_class_within_a_run():
    y = np.array([0, 1, 1, 3, 3, 0, -1, 2, 2, 2])
    run = np.array([0, 0, 0, 0, 0, 0, 0, 0, 1, 1])
    assert find_episodes(y, run) == [
        Episode(1, 1, 3),
        Episode(3, 3, 5),  # back to back with the row collision: a second episode
        Episode(2, 7, 8),  # the run ends at step 7: the label 2 of run 1 is another episode
        Episode(2, 8, 10),
    ]


def test_alarms_are_maximal_runs_of_any_anomaly_prediction_within_a_run():
    pred = np.array([1, 3, 0, 2, 2, 2, 0, 1])
    run = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    assert find_alarms(pred, run) == [(0, 2), (3, 4), (4, 6), (7, 8)]


def test_windows_extend_to_the_tolerance_but_stop_at_the_next_episode():
    episodes = find_episodes(Y_TRUE, RUN)
    reset = np.zeros(12, bool)
    # Row collision: onset 0.4 s + 1 s = 1.4 s is step 7, where the next episode begins.
    # Traversable: onset 1.4 s + 1 s = 2.4 s is past the run's last step (2.2 s).
    assert detection_windows(episodes, T, RUN, reset, 1.0) == [(2, 7), (7, 12)]
    # Without tolerance the window is the episode itself.
    assert detection_windows(episodes, T, RUN, reset, 0.0) == [(2, 5), (7, 9)]
    # An operator reset at step 10 ends the second window there.
    reset[10] = True
    assert detection_windows(episodes, T, RUN, reset, 1.0) == [(2, 7), (7, 10)]


def test_event_metrics_of_a_hand_made_run():
    scores = event_metrics(Y_TRUE, Y_PRED, T, RUN, CLASSES, tolerance_s=1.0)
    assert scores["episodes/row_collision"] == 1 and scores["episodes/all"] == 2
    assert "episodes/normal" not in scores
    # Row collision first predicted at step 3: 0.2 s after its onset.
    assert scores["episode_recall/row_collision"] == 1.0
    assert scores["delay_median_s/row_collision"] == pytest.approx(0.2)
    # Traversable obstacle predicted at step 10, after its end but within 1 s of its onset.
    assert scores["episode_recall/traversable_obstacle"] == 1.0
    assert scores["delay_median_s/traversable_obstacle"] == pytest.approx(0.6)
    assert scores["delay_median_s/all"] == pytest.approx(0.4)
    assert scores["delay_p90_s/all"] == pytest.approx(0.2 + 0.9 * 0.4)
    assert "episode_recall/untraversable_obstacle" not in scores  # no such episode
    assert scores["episodes/untraversable_obstacle"] == 0
    # Normal time: 7 normal steps of 0.2 s. The alarm at step 1 is false; the one at step 10
    # lies in the traversable obstacle's window, so it is its detection, not a false alarm.
    assert scores["normal_h"] == pytest.approx(1.4 / 3600)
    assert scores["false_alarms"] == 1
    assert scores["false_alarms_per_h"] == pytest.approx(3600 / 1.4)
    assert scores["alarm_share_normal"] == pytest.approx(2 / 7)


def test_a_zero_tolerance_misses_the_late_detection_and_counts_it_as_a_false_alarm():
    scores = event_metrics(Y_TRUE, Y_PRED, T, RUN, CLASSES, tolerance_s=0.0)
    assert scores["episode_recall/traversable_obstacle"] == 0.0
    assert scores["missed/traversable_obstacle"] == 1
    assert "delay_median_s/traversable_obstacle" not in scores
    assert scores["episode_recall/all"] == 0.5 and scores["missed/all"] == 1
    assert scores["false_alarms"] == 2


def test_recall_as_any_anomaly_counts_the_wrong_anomaly_class():
    y_true = np.array([0, 2, 2, 2, 0, 0])
    y_pred = np.array([0, 0, 1, 2, 0, 0])  # row collision first, the right class a step later
    t = np.arange(6) * 0.5
    scores = event_metrics(y_true, y_pred, t, np.zeros(6, int), CLASSES, tolerance_s=0.0)
    assert scores["episode_recall/untraversable_obstacle"] == 1.0
    assert scores["delay_median_s/untraversable_obstacle"] == pytest.approx(1.0)
    assert scores["any_anomaly/episode_recall/untraversable_obstacle"] == 1.0
    assert scores["any_anomaly/delay_median_s/untraversable_obstacle"] == pytest.approx(0.5)
    assert scores["false_alarms"] == 0 and scores["alarm_share_normal"] == 0.0


def test_nothing_crosses_from_one_run_to_the_next():
    # Run 0 ends in a row collision that is never detected; run 1 begins with an alarm on normal
    # driving, which must neither detect run 0's episode nor be merged with it.
    y_true = np.array([0, 0, 1, 1, 0, 0, 0])
    y_pred = np.array([0, 0, 0, 0, 1, 1, 0])
    t = np.array([0.0, 0.2, 0.4, 0.6, 0.0, 0.2, 0.4])  # times restart in each run
    run = np.array([0, 0, 0, 0, 1, 1, 1])
    scores = event_metrics(y_true, y_pred, t, run, CLASSES, tolerance_s=5.0)
    assert scores["episode_recall/row_collision"] == 0.0
    assert scores["false_alarms"] == 1
    assert scores["normal_h"] == pytest.approx(5 * 0.2 / 3600)


def test_step_seconds_use_each_runs_median_interval_despite_gaps():
    t = np.array([0.0, 0.2, 0.4, 2.0, 2.2, 0.0, 0.5, 1.0])  # run 0 has unlabelled steps left out
    run = np.array([0, 0, 0, 0, 0, 1, 1, 1])
    np.testing.assert_allclose(step_seconds(t, run), [0.2] * 5 + [0.5] * 3)


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="y_pred has shape"):
        event_metrics(Y_TRUE, Y_PRED[:-1], T, RUN, CLASSES)
    with pytest.raises(ValueError, match=r"t\[3\] = 0.2 does not increase"):
        event_metrics(Y_TRUE[:4], Y_PRED[:4], [0.0, 0.2, 0.4, 0.2], RUN[:4], CLASSES)
    with pytest.raises(ValueError, match="contiguous"):
        event_metrics([0, 0, 0], [0, 0, 0], [0.0, 0.0, 1.0], [0, 1, 0], CLASSES)
    with pytest.raises(ValueError, match="tolerance_s"):
        event_metrics(Y_TRUE, Y_PRED, T, RUN, CLASSES, tolerance_s=-1)


def test_held_decisions_debounce_a_one_step_false_alarm_run_by_run():
    from types import SimpleNamespace

    from svae_lab.evaluation.scoring import EvaluationSettings, score_outputs

    # Two runs at 5 Hz. Run 0: a one-step false alarm at step 1, then a row collision at steps
    # 4-7 predicted from step 4. Run 1: normal, with an operator reset at its step 2.
    y = np.array([0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 0, 0])
    raw = np.array([0, 1, 0, 0, 1, 1, 1, 1, 0, 0, 0, 0, 0])
    split = SimpleNamespace(
        y=y,
        t=np.r_[np.arange(9) * 0.2, np.arange(4) * 0.2],
        run_index=np.r_[np.zeros(9, int), np.ones(4, int)],
        reset=np.isin(np.arange(13), [11]),
    )
    logits = np.eye(4)[raw] * 5.0
    settings = EvaluationSettings(tolerance_s=1.0, decision={"debounce_k": 2, "debounce_n": 3})
    scores = score_outputs(logits, split, CLASSES, settings)
    # 2 of 3: the single step at 1 never switches; the collision switches one step late (0.2 s),
    # and the decision goes back to normal one step after the collision ends.
    np.testing.assert_array_equal(scores.held, [0, 0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 0])
    m = scores.metrics
    assert m["event/raw/false_alarms"] == 1 and m["event/held/false_alarms"] == 0
    assert m["event/raw/delay_median_s/row_collision"] == 0.0
    assert m["event/held/delay_median_s/row_collision"] == pytest.approx(0.2)
    # The held alarm's step 8 is normal but in the collision's 1 s window: in alarm, not false.
    assert m["event/held/alarm_share_normal"] == pytest.approx(1 / 9)
    # Five steps tie at the top of 1 − p(normal), four of them anomalous: AP = 4/5.
    assert m["anomaly/ap"] == pytest.approx(0.8)
    # Every step has confidence e^5 / (e^5 + 3), and 12 of 13 are right.
    confidence = np.exp(5) / (np.exp(5) + 3)
    assert m["calibration/ece"] == pytest.approx(abs(confidence - 12 / 13), abs=1e-6)
