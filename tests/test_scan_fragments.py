"""Fragmented scans (a Pilz PSENscan's 6 LaserScan messages per revolution) and LiDAR-only robots:
assembly, the importer on a bag written like the scanner's, and svae_uni trained on it."""

from __future__ import annotations

import numpy as np
import pytest

from psenscan_factory import (
    REVOLUTION_NS,
    fragments,
    revolution_ranges,
    robot_dict,
    write_psenscan_bag,
)
from svae_lab.data.bag_writer import BAG_START_NS
from svae_lab.data.importers.rosbag import import_bags
from svae_lab.data.ros_messages import BagError
from svae_lab.data.runlog import read_dataset
from svae_lab.data.scan_fragments import ScanAssembler
from svae_lab.feature_layout import x_l_names
from svae_lab.robot import load_robot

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


@pytest.mark.slow
def test_a_lidar_only_robot_trains_svae_uni_for_an_epoch_on_assembled_scans(tmp_path, new_store):
    """The issue's "done when": PSENscan-shaped bags → a dataset → svae_uni trains an epoch."""
    from mlflow.tracking import MlflowClient

    from svae_lab.export import ExportError, export_run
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
    with pytest.raises(ExportError, match=r"'psenscan_rover' is LiDAR-only .* wheel_speeds"):
        export_run(client, run.info.run_id, tmp_path / "bundle")
    assert not (tmp_path / "bundle").exists()
