"""Fragmented scans (a Pilz PSENscan's 6 LaserScan messages per revolution) and LiDAR-only robots:
assembly, the importer on a bag written like the scanner's, and svae_uni trained on it."""

from __future__ import annotations

import numpy as np
import pytest

from svae_lab.data.bag_writer import BAG_START_NS, FRAME_ID, write_messages
from svae_lab.data.features import x_l_names
from svae_lab.data.importers.rosbag import import_bags
from svae_lab.data.ros_messages import LABEL_TYPE, SCAN_TYPE, BagError
from svae_lab.data.runlog import read_dataset
from svae_lab.data.scan_fragments import ScanAssembler
from svae_lab.robot import load_robot

ROBOT = load_robot("psenscan_rover")
STARTS_DEG = (-137.5, -87.5, -37.5, 12.5, 62.5, 112.5)  # the PSENscan's fragments
SIZES = (500, 500, 500, 500, 500, 250)
REVOLUTION_NS = 30_000_000
TIME_INCREMENT_S = 8.3e-6


def revolution_ranges(r: int) -> np.ndarray:
    """(2750,) ranges of revolution `r`: distinct per beam and per revolution."""
    return (0.5 + 0.001 * np.arange(sum(SIZES)) + 0.01 * (r % 50)).astype(np.float32)


def fragments(n_revolutions: int, skip: frozenset = frozenset()):
    """(stamp_ns, angle_min, increment, ranges) of each fragment, less the (revolution, k)
    in `skip`."""
    increment = float(np.float32(np.deg2rad(0.1)))
    for r in range(n_revolutions):
        ranges, first = revolution_ranges(r), 0
        for k, (start, size) in enumerate(zip(STARTS_DEG, SIZES)):
            stamp = BAG_START_NS + r * REVOLUTION_NS + round(first * TIME_INCREMENT_S * 1e9)
            if (r, k) not in skip:
                angle = float(np.float32(np.deg2rad(start)))
                yield stamp, angle, increment, ranges[first : first + size]
            first += size


def write_psenscan_bag(path, n_revolutions, labels=(), skip=frozenset(), gap_after=None):
    """A bag as a PSENscan driver records it: fragments on /laser_1/scan, labels; no wheels."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    types = store.types
    messages = []
    for seq, (stamp, angle, increment, ranges) in enumerate(fragments(n_revolutions, skip)):
        if gap_after is not None and stamp >= BAG_START_NS + gap_after * REVOLUTION_NS:
            stamp += 10 * REVOLUTION_NS
        time = types["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9)
        header = types["std_msgs/msg/Header"](seq=seq, stamp=time, frame_id=FRAME_ID)
        scan = types[SCAN_TYPE](
            header=header, angle_min=angle,
            angle_max=angle + (len(ranges) - 1) * increment, angle_increment=increment,
            time_increment=TIME_INCREMENT_S, scan_time=0.03, range_min=0.1, range_max=5.5,
            ranges=ranges, intensities=np.zeros(0, dtype=np.float32),
        )  # fmt: skip
        messages.append((stamp + len(ranges) * 8300, ROBOT.ros.scan_topic, SCAN_TYPE, scan))
    for at_s, name in labels:
        message = types[LABEL_TYPE](data=name)
        messages.append((BAG_START_NS + round(at_s * 1e9), ROBOT.ros.label_topic, LABEL_TYPE,
                         message))  # fmt: skip
    return write_messages(path, messages, store)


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


def test_an_overlapping_fragment_is_an_error():
    stream = list(fragments(1))
    stamp, angle, increment, ranges = stream[2]
    stream[2] = (stamp, angle - 10 * increment, increment, ranges)
    with pytest.raises(BagError, match=r"fragment 2: .* overlapping .* \(10 beams\)"):
        assemble(stream)


def test_a_lidar_only_bag_of_fragments_imports_without_wheel_speeds(tmp_path):
    bag = write_psenscan_bag(tmp_path / "run_a.bag", 40, [(0.0, "normal")], {(0, 0)})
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
    bag = write_psenscan_bag(tmp_path / "run_a.bag", 8)
    ros = {"scan_topic": "/laser_1/scan", "scan_fragments": "assemble", "wheel_units": "m/s"}
    wheeled = load_robot({**_as_dict("psenscan_rover"), "ros": ros})
    with pytest.raises(BagError, match="no topic /wheel_states"):
        import_bags([bag], tmp_path / "d", wheeled)


def _as_dict(name):
    import yaml

    from svae_lab.paths import CONF_DIR

    data = yaml.safe_load((CONF_DIR / "robot" / f"{name}.yaml").read_text())
    data.pop("defaults")
    return data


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
        bags.append(write_psenscan_bag(tmp_path / f"run_{k}.bag", 112, labels))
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
