"""Calibration, the anomaly precision–recall curve and the sensor faults, on known answers."""

import dataclasses

import numpy as np
import pytest
import torch
from sklearn.metrics import average_precision_score

from svae_lab.core.robot import load_robot
from svae_lab.data.runlog import RunLog
from svae_lab.evaluation.anomaly_pr import anomaly_pr_curve
from svae_lab.evaluation.calibration import brier_score, expected_calibration_error, fit_temperature
from svae_lab.evaluation.corruptions import CORRUPTIONS, MUD_RANGE_M, corrupt
from svae_lab.evaluation.reliability import reliability_bins


def test_ece_by_hand_and_from_the_bins():
    # Four steps at confidence 0.9 of which 3 right, two at 0.6 of which 0 right:
    # |0.75 - 0.9| * 4/6 + |0 - 0.6| * 2/6 = 0.1 + 0.2.
    probs = np.array([[0.9, 0.1]] * 4 + [[0.6, 0.4]] * 2)
    y = np.array([0, 0, 0, 1, 1, 1])
    assert expected_calibration_error(probs, y) == pytest.approx(0.3)
    bins = reliability_bins(probs, y)
    assert bins.ece() == pytest.approx(0.3)
    assert bins.count.sum() == 6 and np.nansum(bins.correct) == 3
    full = bins.count > 0
    np.testing.assert_allclose(bins.confidence[full], [0.6, 0.9])
    np.testing.assert_allclose(bins.accuracy[full], [0.0, 0.75])
    assert (bins + bins).ece() == pytest.approx(0.3)


def test_ece_matches_the_bins_on_random_outputs():
    rng = np.random.default_rng(0)
    probs = torch.softmax(torch.from_numpy(rng.normal(size=(500, 4)) * 2), 1).numpy()
    y = rng.integers(0, 4, 500)
    assert reliability_bins(probs, y).ece() == pytest.approx(expected_calibration_error(probs, y))


def test_brier_score_by_hand():
    probs = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    y = np.array([0, 0, 0])
    assert brier_score(probs, y) == pytest.approx((0 + 0.5 + 2) / 3)
    with pytest.raises(ValueError, match="y_true must hold labels"):
        brier_score(probs, np.array([0, 1, 2]))


def test_temperature_recovers_the_temperature_that_made_the_labels():
    # Labels drawn from softmax(z / 2): the NLL-optimal temperature of logits z is near 2.
    rng = np.random.default_rng(1)
    logits = rng.normal(size=(5000, 4)) * 3
    probs = torch.softmax(torch.from_numpy(logits) / 2.0, 1).numpy()
    y = (rng.random((len(probs), 1)) > probs.cumsum(axis=1)).sum(axis=1)
    assert fit_temperature(logits, y) == pytest.approx(2.0, rel=0.1)


def test_anomaly_curve_matches_scikit_learn_and_its_extremes():
    probs = np.array([[0.9, 0.1], [0.2, 0.8], [0.6, 0.4], [0.1, 0.9], [0.7, 0.3]])
    y = np.array([0, 1, 0, 2, 1])  # anomalies at steps 1, 3, 4
    curve = anomaly_pr_curve(np.c_[probs, np.zeros(5)], y)
    assert curve.average_precision == pytest.approx(average_precision_score(y > 0, 1 - probs[:, 0]))
    # Ranked by 1 − p(normal): 3, 1, 2 (normal), 4 → AP = (1 + 1 + 3/4) / 3.
    assert curve.average_precision == pytest.approx((1 + 1 + 0.75) / 3)
    assert curve.prevalence == pytest.approx(0.6)
    assert curve.recall[0] == 1.0 and curve.recall[-1] == 0.0
    with pytest.raises(ValueError, match="both normal and anomalous"):
        anomaly_pr_curve(probs[:1], y[:1])


ROBOT = load_robot("terrasentia")


def _run(n_steps=20) -> RunLog:
    rng = np.random.default_rng(2)
    ranges = rng.uniform(0.2, 3.0, (n_steps, ROBOT.n_beams)).astype(np.float32)
    ranges[:, ::50] = np.inf
    return RunLog(
        run_id="run_a",
        t=np.arange(n_steps) * 0.2,
        ranges=ranges,
        v_left=np.linspace(0.1, 0.5, n_steps).astype(np.float32),
        v_right=np.full(n_steps, 0.3, np.float32),
        label=np.zeros(n_steps, np.int8),
        reset=np.zeros(n_steps, bool),
    )


@pytest.mark.parametrize("name", sorted(CORRUPTIONS))
def test_severity_zero_changes_nothing_and_labels_never_change(name):
    run = _run()
    same = corrupt(run, name, 0.0, ROBOT)
    for field in dataclasses.fields(RunLog):
        np.testing.assert_array_equal(getattr(same, field.name), getattr(run, field.name))
    faulty = corrupt(run, name, 1.0 if name != "range_noise" else 0.1, ROBOT)
    np.testing.assert_array_equal(faulty.label, run.label)
    np.testing.assert_array_equal(faulty.t, run.t)
    assert run.ranges[0, 1] == _run().ranges[0, 1]  # the input is not modified


def test_each_fault_does_what_it_says():
    run = _run()
    dropped = corrupt(run, "beam_dropout", 0.3, ROBOT)
    newly_inf = np.isinf(dropped.ranges) & ~np.isinf(run.ranges)
    assert newly_inf.sum() / np.isfinite(run.ranges).sum() == pytest.approx(0.3, abs=0.02)

    blocked = corrupt(run, "blocked_sector", 0.1, ROBOT).ranges
    angles = np.degrees(ROBOT.beam_angles_rad)
    arc = np.abs(angles) < 0.1 * 270 / 2  # 27° centred straight ahead
    assert (blocked[:, arc] == MUD_RANGE_M).all()
    np.testing.assert_array_equal(blocked[:, ~arc], run.ranges[:, ~arc])

    noisy = corrupt(run, "range_noise", 0.05, ROBOT).ranges
    finite = np.isfinite(run.ranges)
    assert np.std(noisy[finite] - run.ranges[finite]) == pytest.approx(0.05, rel=0.05)
    assert np.isinf(noisy[~finite]).all() and (noisy >= 0).all()

    biased = corrupt(run, "encoder_bias", 0.2, ROBOT)
    np.testing.assert_allclose(biased.v_left, run.v_left + 0.2, rtol=1e-6)
    np.testing.assert_array_equal(biased.v_right, run.v_right)

    frozen = corrupt(run, "frozen_encoder", 0.25, ROBOT).v_left  # the last 5 of 20 steps
    np.testing.assert_array_equal(frozen[:15], run.v_left[:15])
    assert (frozen[15:] == run.v_left[14]).all()

    delayed = corrupt(run, "scan_delay", 3, ROBOT).ranges
    np.testing.assert_array_equal(delayed[3:], run.ranges[:-3])
    np.testing.assert_array_equal(delayed[:3], run.ranges[[0, 0, 0]])


def test_random_faults_are_seeded_and_bad_severities_named():
    run = _run()
    a = corrupt(run, "beam_dropout", 0.3, ROBOT, seed=4).ranges
    np.testing.assert_array_equal(a, corrupt(run, "beam_dropout", 0.3, ROBOT, seed=4).ranges)
    assert not np.array_equal(a, corrupt(run, "beam_dropout", 0.3, ROBOT, seed=5).ranges)
    for steps in (1.5, -1, float("inf")):
        with pytest.raises(ValueError, match="scan_delay: severity is a whole number >= 0"):
            corrupt(run, "scan_delay", steps, ROBOT)
    with pytest.raises(ValueError, match=r"range_noise: severity is a std in m >= 0, got nan"):
        corrupt(run, "range_noise", float("nan"), ROBOT)
    with pytest.raises(ValueError, match=r"share in \[0, 1\]"):
        corrupt(run, "beam_dropout", 2.0, ROBOT)
    with pytest.raises(ValueError, match="unknown corruption 'mud'; known: beam_dropout"):
        corrupt(run, "mud", 0.1, ROBOT)


def test_a_fault_reaches_the_detector_through_the_features(tiny_dataset):
    from svae_lab.core.feature_layout import FeatureStats
    from svae_lab.data.runlog import read_dataset
    from svae_lab.evaluation.fault_scores import faulty_outputs, score_faulty_outputs
    from svae_lab.evaluation.scoring import EvaluationSettings

    runs = read_dataset(tiny_dataset, ROBOT).runs[:4]
    stats = FeatureStats(mean=[0.0] * ROBOT.n_low_dim, std=[1.0] * ROBOT.n_low_dim)
    names = list(ROBOT.class_names)

    def logits_of(x_h, x_l):  # "untraversable" whenever the front sectors are close
        front = x_l[:, 2:].mean(axis=1)
        return np.where(front[:, None] < 0.1, np.eye(4)[2], np.eye(4)[0]) * 4.0

    calls = []
    clean = faulty_outputs(lambda x_h, x_l: calls.append(x_h.shape) or logits_of(x_h, x_l),
                           iter(runs), ROBOT, stats, "blocked_sector", 0.0)  # fmt: skip
    labelled = [int((run.label >= 0).sum()) for run in runs]
    assert calls == [(n, ROBOT.n_beams) for n in labelled]  # one run at a time
    assert clean.logits.shape == (sum(labelled), 4)
    assert clean.run_index[0] == 0 and clean.run_index[-1] == 3
    settings = EvaluationSettings()
    before = score_faulty_outputs(clean, names, settings)
    # Mud over the whole window: every sector reads 0.05 m, so every step says "untraversable".
    muddy = faulty_outputs(logits_of, iter(runs), ROBOT, stats, "blocked_sector", 1.0)
    after = score_faulty_outputs(muddy, names, settings)
    assert after["acc/normal"] == 0.0 and after["acc/untraversable_obstacle"] == 1.0
    assert after["event/raw/alarm_share_normal"] == 1.0
    assert before["acc/normal"] > 0.5 and after["kappa"] == pytest.approx(0.0)


def test_evaluation_figures_draw_one_line_per_method():
    from svae_lab.figures.curves import plot_pr_curves, plot_reliability, plot_robustness

    curve = (np.array([0.5, 1.0]), np.array([1.0, 0.0]), "AP 0.75")
    figure = plot_pr_curves({"svae": curve, "mlp": curve}, prevalence=0.1)
    assert len(figure.axes[0].get_lines()) == 3  # two methods and the guessing line
    bins = reliability_bins(np.array([[0.9, 0.1], [0.6, 0.4]]), np.array([0, 1]))
    figure = plot_reliability({m: (bins.confidence, bins.accuracy, bins.count) for m in "abcd"})
    assert sum(ax.get_visible() for ax in figure.axes) == 4
    assert "ECE 0.350" in figure.axes[0].get_title()
    series = (np.array([0.0, 0.1]), np.array([0.5, 0.3]), np.array([0.01, 0.02]))
    figure = plot_robustness(
        {"kappa": {"svae": {"beam_dropout": series, "scan_delay": series}}},
        {"beam_dropout": "share of beams"},
    )
    assert len(figure.axes) == 2 and "share of beams" in figure.axes[0].get_xlabel()


def test_a_runs_test_scores_and_temperature_files(tmp_path):
    import json
    from types import SimpleNamespace

    from svae_lab.evaluation.reliability import ReliabilityBins
    from svae_lab.evaluation.run_scores import test_scores
    from svae_lab.evaluation.scoring import EvaluationSettings

    rng = np.random.default_rng(3)
    y = rng.choice(4, 400, p=[0.7, 0.1, 0.1, 0.1])
    logits = np.eye(4)[y] * 6.0 + rng.normal(size=(400, 4)) * 3.0  # over-confident, often right
    split = SimpleNamespace(y=y, t=np.arange(400) * 0.2, run_index=np.zeros(400, int),
                            reset=np.zeros(400, bool))  # fmt: skip
    names = ["normal", "row_collision", "untraversable_obstacle", "traversable_obstacle"]
    metrics = test_scores(logits, split, names, EvaluationSettings(), tmp_path, "temperature",
                          val_logits=logits, val_y=y)  # fmt: skip
    assert metrics["test/calibrated/temperature"] > 1.0  # softens the over-confident logits
    assert metrics["test/calibrated/ece"] < metrics["test/calibration/ece"]
    assert metrics["test/calibrated/brier"] < metrics["test/calibration/brier"]
    assert metrics["test/event/raw/episodes/all"] > 0 and 0 < metrics["test/anomaly/ap"] <= 1
    saved = json.loads((tmp_path / "model" / "calibration.json").read_text())
    assert saved["temperature"] == metrics["test/calibrated/temperature"]
    bins = ReliabilityBins.from_dict(json.loads((tmp_path / "reliability.json").read_text()))
    assert bins.ece() == pytest.approx(metrics["test/calibration/ece"], abs=1e-6)
    with np.load(tmp_path / "pr_curve.npz") as npz:
        assert float(npz["average_precision"]) == metrics["test/anomaly/ap"]
    with pytest.raises(ValueError, match="model.calibrate: must be one of none, temperature"):
        test_scores(logits, split, names, EvaluationSettings(), None, "platt")
