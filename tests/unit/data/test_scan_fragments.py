"""Fragmented scans (a Pilz PSENscan's 6 LaserScan messages per revolution) and LiDAR-only robots:
assembly, the importer on a bag written like the scanner's, svae_uni trained on it, and its bundle,
which takes the ranges alone."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from bundle_factory import make_toy_bundle
from psenscan_factory import (
    REVOLUTION_NS,
    fragments,
    revolution_ranges,
    robot_dict,
    write_psenscan_bag,
)
from svae_lab.core.feature_layout import x_l_names
from svae_lab.core.robot import load_robot
from svae_lab.data.bag_writer import BAG_START_NS
from svae_lab.data.importers.rosbag import import_bags
from svae_lab.data.ros_messages import BagError
from svae_lab.data.runlog import read_dataset
from svae_lab.data.scan_fragments import ScanAssembler
from svae_lab.deploy import Detector

ROBOT = load_robot("psenscan_rover")


def assemble(stream):
    assembler, scans = ScanAssembler(ROBOT), []
    for i, (stamp, angle, increment, ranges) in enumerate(stream):
        scans += assembler.push(stamp, angle, increment, ranges, 0.1, 5.5, f"fragment {i}", i)
    return assembler, scans


def test_six_fragments_make_one_revolution():
    assembler, scans = assemble(fragments(3))
    assert len(scans) == 3 and assembler.dropped == 0
    for r, scan in enumerate(scans):
        np.testing.assert_array_equal(scan.ranges, revolution_ranges(r))
        assert scan.stamp_ns == BAG_START_NS + r * REVOLUTION_NS
        assert scan.origin == 6 * r  # the first fragment's
        assert np.isclose(np.rad2deg(scan.angle_min), -137.5)


def test_a_revolution_begun_before_the_recording_is_dropped_and_counted():
    stream = list(fragments(3))[2:]  # the recording starts at -37.5°
    assembler, scans = assemble(stream)
    assert len(scans) == 2 and assembler.dropped == 1
    np.testing.assert_array_equal(scans[0].ranges, revolution_ranges(1))


def test_a_gap_drops_the_revolution_it_cuts():
    stream = list(fragments(4))
    late = [(stamp + 10 * REVOLUTION_NS, *rest) for stamp, *rest in stream[9:]]
    assembler, scans = assemble(stream[:9] + late)  # revolution 1 cut after 3 fragments
    assert [scan.origin for scan in scans] == [0, 12, 18] and assembler.dropped == 2


def test_a_missing_fragment_is_an_error_naming_the_beams():
    stream = [f for i, f in enumerate(fragments(2)) if i != 2]
    with pytest.raises(BagError, match=r"fragment 2: .* starts at 12.5° .* 500 beams missing"):
        assemble(stream)


def test_after_an_error_assembly_resumes_at_the_next_revolution_start():
    stream = [f for i, f in enumerate(fragments(3)) if i != 2]  # revolution 0 loses its third
    assembler, scans = ScanAssembler(ROBOT), []
    for i, (stamp, angle, increment, ranges) in enumerate(stream):
        try:
            scans += assembler.push(stamp, angle, increment, ranges, 0.1, 5.5, f"fragment {i}")
        except BagError as error:
            assert i == 2 and "500 beams missing" in str(error)
    np.testing.assert_array_equal(
        [s.stamp_ns for s in scans], BAG_START_NS + np.array([1, 2]) * REVOLUTION_NS
    )
    assert assembler.dropped == 0  # the abandoned revolution was the error's, not a drop


def test_an_overlapping_fragment_is_an_error():
    stream = list(fragments(1))
    stamp, angle, increment, ranges = stream[2]
    stream[2] = (stamp, angle - 10 * increment, increment, ranges)
    with pytest.raises(BagError, match=r"fragment 2: .* overlapping .* \(10 beams\)"):
        assemble(stream)


def test_a_lidar_only_bag_of_fragments_imports_without_wheel_speeds(tmp_path):
    bag = write_psenscan_bag(tmp_path / "run_a.bag", ROBOT, 40, [(0.0, "normal")], {(0, 0)})
    dataset = read_dataset(import_bags([bag], tmp_path / "d", "psenscan_rover"), ROBOT)
    (run,) = dataset.runs
    assert dataset.info.wheel_speeds is False
    assert x_l_names(ROBOT) == [f"sector_mean[{lo:g},{hi:g}]deg" for lo, hi in ROBOT.sectors_deg]
    assert dataset.info.source["bags"]["run_a"]["dropped_revolutions"] == 1
    # revolutions 1, 8, 15, … : one step per 7 revolutions (210 ms) at the 5 Hz system rate
    np.testing.assert_allclose(run.t, np.arange(6) * 0.21)
    np.testing.assert_array_equal(run.ranges[1], revolution_ranges(8))
    assert np.isnan(run.v_left).all() and np.isnan(run.v_right).all()


def test_a_wheeled_robot_still_needs_its_wheel_topic(tmp_path):
    bag = write_psenscan_bag(tmp_path / "run_a.bag", ROBOT, 8)
    ros = {"scan_topic": "/laser_1/scan", "scan_fragments": "assemble", "wheel_units": "m/s"}
    wheeled = load_robot({**robot_dict("psenscan_rover"), "ros": ros})
    with pytest.raises(BagError, match="no topic /wheel_states"):
        import_bags([bag], tmp_path / "d", wheeled)


def test_a_bundle_takes_wheel_speeds_exactly_when_its_robot_has_them(tmp_path):
    lidar_only = tmp_path / "lidar_only"
    make_toy_bundle(lidar_only, ROBOT)
    wheeled = tmp_path / "wheeled"
    make_toy_bundle(wheeled, load_robot("terrasentia"))
    detector = Detector(lidar_only, robot=ROBOT)
    assert detector.spec.model.inputs == {"ranges": [None, ROBOT.n_beams]}
    scan = revolution_ranges(0)
    np.testing.assert_allclose(
        detector.step(scan).probs, detector.predict_proba(scan[None])["probs"][0], atol=1e-6
    )
    with pytest.raises(ValueError, match=r"is LiDAR-only: its graph takes no wheel_speeds"):
        detector.step(scan, 0.3, 0.3)
    with pytest.raises(ValueError, match=r"predict_proba got wheel_speeds shape \(1, 2\)"):
        detector.predict_proba(scan[None], np.zeros((1, 2)))
    beams = np.full(load_robot("terrasentia").n_beams, 2.0)
    with pytest.raises(ValueError, match=r"takes the wheel speeds; step got v_left=None"):
        Detector(wheeled).step(beams)
    with pytest.raises(ValueError, match=r"takes the wheel speeds; predict_proba got .* none"):
        Detector(wheeled).predict_proba(beams[None])


@pytest.mark.slow
def test_a_lidar_only_robot_trained_on_assembled_scans_exports_and_predicts(tmp_path, new_store):
    """End to end, exported: PSENscan-shaped bags → a dataset → svae_uni trains an
    epoch → a bundle whose graph takes the ranges alone → predict equals the platform's own
    test predictions of the run."""
    from mlflow.tracking import MlflowClient

    from svae_lab.export.__main__ import export_run
    from svae_lab.export.parity import verify_parity
    from svae_lab.predict import predict
    from svae_lab.train import compose_config, train

    classes = list(ROBOT.class_names)
    bags = []
    for k in range(8):  # every class in every run, in turn, 0.42 s (two steps) each
        labels = [(0.42 * i, classes[(i + k) % len(classes)]) for i in range(8)]
        bags.append(write_psenscan_bag(tmp_path / f"run_{k}.bag", ROBOT, 112, labels))
    dataset = import_bags(bags, tmp_path / "dataset", "psenscan_rover")
    uri = new_store(tmp_path / "mlflow.db")
    cfg = compose_config(
        ["robot=psenscan_rover", "model=svae_uni", f"data.path={dataset}",
         f"tracking.tracking_uri={uri}", "tracking.log_figures=false",
         "trainer.max_epochs=1", "trainer.enable_progress_bar=false",
         "model.encoder_hidden=[16]", "model.decoder_hidden=[16]",
         "model.classifier_hidden=[8]", "model.latent_dim=2"]
    )  # fmt: skip
    metrics = train(cfg)
    assert 0.0 <= metrics["test/avg_acc"] <= 1.0
    client = MlflowClient(uri)
    (run,) = client.search_runs([client.get_experiment_by_name("svae_lab").experiment_id])
    spec = export_run(client, run.info.run_id, tmp_path / "bundle")
    assert spec.model.inputs == {"ranges": [None, ROBOT.n_beams]} and not spec.wheel_speeds
    assert spec.x_l == x_l_names(ROBOT)
    parity = verify_parity(client, run.info.run_id, tmp_path / "bundle")
    assert parity["n_steps"] > 0 and parity["argmax_agreement"] == 1.0
    assert parity["max_abs_diff"] < 1e-5
    assert parity["kappa"] == pytest.approx(parity["logged_kappa"], abs=1e-6)
    summary = predict(tmp_path / "bundle", dataset, tmp_path / "preds.parquet", progress=False)
    table = pq.read_table(tmp_path / "preds.parquet")
    probs = np.stack(table.column("probs").to_numpy(zero_copy_only=False))
    detector = Detector(tmp_path / "bundle")
    for one in read_dataset(dataset, ROBOT).runs:  # predict's rows are the bundle's, speeds unread
        rows = table.column("run_id").to_numpy(zero_copy_only=False) == one.run_id
        np.testing.assert_allclose(
            probs[rows], detector.predict_proba(one.ranges)["probs"], atol=1e-6
        )
    assert summary["raw"]["n_steps"] == int((table.column("label").to_numpy() >= 0).sum())
