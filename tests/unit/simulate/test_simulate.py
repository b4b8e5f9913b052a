"""The field simulator: determinism, sensors, physical sanity, the cached benchmark."""

import errno
import json
import math
import os
import re

import numpy as np
import pytest

from svae_lab.core.config import ConfigError
from svae_lab.core.robot import load_robot
from svae_lab.core.swap import OWNER_FILE
from svae_lab.data.features import (
    authors_clearance_flags,
    low_dim_features,
    scan_features,
    sector_columns,
    sector_means,
)
from svae_lab.data.runlog import RunLog, read_dataset
from svae_lab.simulate import benchmark
from svae_lab.simulate.anomalies import Untraversable
from svae_lab.simulate.benchmark import ensure_benchmark
from svae_lab.simulate.drive import simulate_run
from svae_lab.simulate.field import Primitives
from svae_lab.simulate.motion import Robot, encoder_quantum
from svae_lab.simulate.obstacles import path_gap, sample_points
from svae_lab.simulate.raycast import BeamGeometry, cast_scan
from svae_lab.simulate.simulator_config import load_simulator

TERRASENTIA = load_robot("terrasentia")


@pytest.fixture(scope="module")
def tiny(tiny_dataset):
    return read_dataset(tiny_dataset, TERRASENTIA)


def degrees(robot):
    return np.rad2deg(robot.beam_angles_rad)


def test_tiny_dataset_round_trips_with_every_class_in_three_runs(tiny):
    assert tiny.info.source["simulator"] == "tiny"
    assert tiny.runs[0].ranges.shape[1] == 1080
    for c, name in enumerate(TERRASENTIA.class_names):
        runs_with = sum(bool((run.label == c).any()) for run in tiny.runs)
        assert runs_with >= 3, name
    assert sum(int(run.reset.sum()) for run in tiny.runs) > 0


def test_encoder_speeds_are_whole_ticks_per_period(tiny):
    quantum = 2 * math.pi * 0.085 / (64 * 0.2)
    assert encoder_quantum(TERRASENTIA) == pytest.approx(quantum)
    speeds = np.concatenate([np.r_[run.v_left, run.v_right] for run in tiny.runs]) / quantum
    assert np.abs(speeds - np.round(speeds)).max() < 1e-4
    assert len(np.unique(np.round(speeds))) > 3  # not all stopped or all one speed


def test_sector_means_of_a_wall_ahead():
    # A wall across the lane 1 m ahead: beam θ reads 1 / cos θ.
    beams = BeamGeometry.for_robot(TERRASENTIA)
    ranges = cast_scan(np.zeros((0, 3)), np.array([[1.0, -5.0, 1.0, 5.0]]), beams)
    means = sector_means(scan_features(ranges[None], TERRASENTIA), TERRASENTIA)[0]
    angle = degrees(TERRASENTIA)
    for (lo, hi), mean in zip(TERRASENTIA.sectors_deg, means, strict=True):
        inside = np.deg2rad(angle[(angle >= lo - 1e-9) & (angle <= hi + 1e-9)])
        expected = np.mean(np.minimum(1.0 / np.cos(inside), 1.8) / 1.8)
        assert mean == pytest.approx(expected, abs=1e-6)


def test_same_seed_same_log_other_seed_other_log():
    sim = load_simulator("tiny")
    first, again = simulate_run(TERRASENTIA, sim, 3), simulate_run(TERRASENTIA, sim, 3)
    for name in ("t", "ranges", "v_left", "v_right", "label", "reset"):
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
    other = simulate_run(TERRASENTIA, load_simulator({"name": "tiny", "seed": 6}), 3)
    n = min(first.n_steps, other.n_steps)
    assert not np.array_equal(first.ranges[:n], other.ranges[:n])


def _per_step(dataset):
    """Labels, authors' clearance flags (T, 4), mean wheel speed and the corridor's asymmetry."""
    ranges = np.concatenate([run.ranges for run in dataset.runs])
    labels = np.concatenate([run.label for run in dataset.runs])
    speed = np.concatenate([0.5 * (run.v_left + run.v_right) for run in dataset.runs])
    clipped = np.minimum(ranges, 1.8)
    angle = degrees(TERRASENTIA)
    left = np.percentile(clipped[:, (angle > 30) & (angle < 120)], 10, axis=1)
    right = np.percentile(clipped[:, (angle < -30) & (angle > -120)], 10, axis=1)
    asymmetry = np.abs(np.log(left / right))
    return labels, authors_clearance_flags(ranges, TERRASENTIA), speed, asymmetry


CRUISE = TERRASENTIA.body.cruise_speed_mps


def test_normal_driving_cruises_with_a_clear_front(tiny):
    labels, flags, speed, _ = _per_step(tiny)
    normal = labels == 0
    assert (speed[normal] >= 0.7 * CRUISE).mean() > 0.8
    assert (flags[normal].sum(axis=1) == 4).mean() > 0.9  # nothing within 25 cm ahead


def test_untraversable_robot_stands_against_the_obstacle(tiny):
    # The obstacle fills the four front sectors within 25 cm (the authors' clearance test).
    labels, flags, speed, _ = _per_step(tiny)
    untraversable = labels == TERRASENTIA.class_index("untraversable_obstacle")
    assert (flags[untraversable].sum(axis=1) == 0).mean() > 0.5
    assert (flags[untraversable].sum(axis=1) < 4).mean() > 0.9  # something within 25 cm
    assert (speed[untraversable] < 0.5 * CRUISE).mean() > 0.5


def _robot_at(x, y=0.0, heading=0.0):
    robot = Robot(TERRASENTIA, load_simulator("tiny").motion, np.random.default_rng(0))
    robot.place(x, y, heading)
    return robot


def test_a_slanting_obstacle_is_met_where_it_crosses_the_robots_path():
    # A lodged stem from the left row (y = +0.38 at x = 2) slanting forward to the right at 45°:
    # it crosses the body's band (|y| < 0.155) from x = 2.225 on, not at its base.
    stem = Primitives(np.zeros((0, 3)), np.array([[2.0, 0.38, 2.6, -0.22]]))
    front = 0.5 * TERRASENTIA.body.length_m
    gap, behind = path_gap(sample_points(stem), _robot_at(1.0))
    assert gap == pytest.approx(2.0 + (0.38 - 0.155) - 1.0 - front, abs=0.02)
    assert not behind
    # Beside the path (the robot 0.3 m to the right of a stem that ends at y = 0): no contact.
    short = Primitives(np.zeros((0, 3)), np.array([[2.0, 0.38, 2.38, 0.0]]))
    assert path_gap(sample_points(short), _robot_at(1.0, y=-0.3))[0] == math.inf
    assert path_gap(sample_points(short), _robot_at(4.0, y=-0.3))[1]  # all of it behind


def test_a_robot_that_steers_past_the_obstacle_untouched_has_no_episode():
    short = Primitives(np.zeros((0, 3)), np.array([[2.0, 0.38, 2.38, 0.0]]))
    episode = Untraversable("untraversable_obstacle", 10, obstacle=short, face_x=2.0)
    robot = _robot_at(1.0, y=-0.3)
    episode.command(0, robot, 0.76, 0.35)
    assert episode.onset is None and not episode.done
    robot.place(4.0, -0.3, 0.0)
    episode.command(1, robot, 0.76, 0.35)
    assert episode.done and episode.onset is None and not episode.reset_after


def test_traversable_label_is_the_stop_or_crawl_before_and_on_the_obstacle(tiny):
    # Not the driving after it: the wheels are slow in the labelled steps, the front is clear.
    labels, flags, speed, _ = _per_step(tiny)
    traversable = labels == TERRASENTIA.class_index("traversable_obstacle")
    assert (speed[traversable] < 0.5 * CRUISE).mean() > 0.8
    assert (flags[traversable].sum(axis=1) == 4).mean() > 0.8


def test_row_collision_is_a_tilted_corridor_plants_close_and_wheels_not_cruising(tiny):
    labels, flags, speed, asymmetry = _per_step(tiny)
    collision = labels == TERRASENTIA.class_index("row_collision")
    assert asymmetry[collision].mean() > 1.5 * asymmetry[labels == 0].mean()
    assert (flags[collision].sum(axis=1) < 4).mean() > 0.6  # plants within 25 cm ahead
    assert (speed[collision] >= 0.7 * CRUISE).mean() < 0.2


def test_authors_flags_follow_their_formula_on_a_hand_made_scan():
    # The authors' detect_obstacles: clip at 250 mm, / 250, mean over beams 420:480, 480:540,
    # 540:600, 600:660, truncated to int; x_l = [flags, v_left, v_right].
    ranges = np.full(1080, 1.0)
    ranges[420:480] = 0.3  # beyond 25 cm ...
    ranges[479] = 0.249  # ... but for its last beam (-15.25°): one beam blocks a sector
    ranges[480:540] = np.inf  # no return counts as clear
    ranges[540:600] = 0.26
    ranges[600:660] = 0.2
    ranges[660] = 0.01  # outside every sector (+30°)
    millimetres = np.where(np.isfinite(ranges), ranges * 1000, 30000)
    expected = [
        int((np.clip(millimetres, 0, 250) / 250)[lo : lo + 60].mean())
        for lo in (420, 480, 540, 600)
    ]
    assert expected == [0, 1, 1, 0]
    assert authors_clearance_flags(ranges[None], TERRASENTIA)[0].tolist() == expected
    run = RunLog(
        run_id="hand",
        t=np.zeros(1),
        ranges=ranges[None].astype(np.float32),
        v_left=np.array([0.3], np.float32),
        v_right=np.array([0.1], np.float32),
        label=np.zeros(1, np.int8),
        reset=np.zeros(1, bool),
    )
    x_h = scan_features(run.ranges, TERRASENTIA)
    x_l = low_dim_features(run, x_h, TERRASENTIA, "authors_flags")[0]
    np.testing.assert_allclose(x_l, [0, 1, 1, 0, 0.3, 0.1], rtol=1e-6)
    assert sector_columns(TERRASENTIA, "authors_flags") == slice(0, 4)
    mean = low_dim_features(run, x_h, TERRASENTIA, "mean")[0]
    np.testing.assert_allclose(mean[:2], [0.3, 0.1], rtol=1e-6)
    assert sector_columns(TERRASENTIA, "mean") == slice(2, 6)
    with pytest.raises(ConfigError, match=r"data\.sector_features"):
        low_dim_features(run, x_h, TERRASENTIA, "flags")


def test_orchard_scout_simulates_its_own_beams_and_classes(tiny_dataset_orchard):
    robot = load_robot("orchard_scout")
    dataset = read_dataset(tiny_dataset_orchard, robot)
    assert dataset.runs[0].ranges.shape[1] == 720
    labels = np.concatenate([run.label for run in dataset.runs])
    assert set(np.unique(labels)) == {0, 1, 2}
    behind = np.abs(np.rad2deg(robot.beam_angles_rad)) > 150
    assert np.isfinite(dataset.runs[0].ranges[:, behind]).any()  # a 360° scanner sees behind


def test_cache_is_reused_and_keyed_by_config(tmp_path, monkeypatch):
    sim = load_simulator({"name": "tiny3", "n_runs": 3, "run_steps": [5, 8]})
    root = ensure_benchmark(TERRASENTIA, sim, cache_dir=tmp_path)
    stamp = (root / "dataset.json").stat().st_mtime_ns

    def fail(*args, **kwargs):
        raise AssertionError("regenerated a cached dataset")

    monkeypatch.setattr(benchmark, "write_benchmark", fail)
    assert ensure_benchmark(TERRASENTIA, sim, cache_dir=tmp_path) == root
    assert (root / "dataset.json").stat().st_mtime_ns == stamp
    monkeypatch.undo()
    changed = load_simulator({"name": "tiny3", "n_runs": 3, "run_steps": [5, 8], "seed": 9})
    other = ensure_benchmark(TERRASENTIA, changed, cache_dir=tmp_path)
    assert other != root and (other / "dataset.json").is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


def test_cache_root_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(benchmark.CACHE_ENV, str(tmp_path))
    assert benchmark.default_cache_dir() == tmp_path


def test_bad_simulator_config_names_the_key():
    with pytest.raises(ConfigError, match=r"simulator\.field\.plant_spacing_m"):
        load_simulator({"field": {"plant_spacing_m": [0.3, 0.1]}})
    with pytest.raises(ConfigError, match=r"simulator\.events\.weights\.crash"):
        load_simulator({"events": {"weights": {"crash": 1.0}}})


def test_simulate_out_writes_as_the_importers_do(tmp_path, capsys):
    from svae_lab.simulate.__main__ import main
    from swap_factory import dead_owner

    config = tmp_path / "tiny3.yaml"
    config.write_text("name: tiny3\nn_runs: 3\nrun_steps: [5, 8]\n")
    out = tmp_path / "data"
    killed = tmp_path / ".data.partial-killed"  # what a run killed while writing leaves
    (killed / "dataset" / "runs").mkdir(parents=True)
    (killed / OWNER_FILE).write_text(json.dumps(dead_owner()))
    main([f"simulator={config}", "--out", str(out)])
    assert len(read_dataset(out, TERRASENTIA).runs) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "tiny3.yaml"]
    # A second run refuses the dataset there, unless --overwrite; other files are never replaced.
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_status:
        main([f"simulator={config}", "--out", str(out)])
    assert exit_status.value.code == 2
    assert re.fullmatch(
        r"svae_lab.simulate: .*data: not empty.*pass --overwrite[^\n]*\n", capsys.readouterr().err
    )
    config.write_text("name: tiny3\nn_runs: 4\nrun_steps: [5, 8]\n")
    main([f"simulator={config}", "--out", str(out), "--overwrite"])
    assert len(read_dataset(out, TERRASENTIA).runs) == 4
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(SystemExit) as exit_status:
        main([f"simulator={config}", "--out", str(mine), "--overwrite"])
    assert exit_status.value.code == 2
    assert "mine: not empty and not a run-log dataset" in capsys.readouterr().err
    assert (mine / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "mine", "tiny3.yaml"]


@pytest.mark.parametrize(
    ("arguments", "why"),
    [
        (["--out", "{tmp}/file"], r"file: exists and is not a folder; a dataset is a folder"),
        (["--out", "{tmp}/data", "--bag", "{tmp}/folder"], r"folder: is a folder; give the path"),
        (["--out", "{tmp}/data", "--bag", "{tmp}/data/x.bag"], r"x.bag: lies inside the input"),
    ],
    ids=["--out a file", "--bag a folder", "--bag in the dataset"],
)
def test_an_output_of_the_wrong_kind_is_refused_before_anything_is_simulated(
    tmp_path, capsys, arguments, why
):
    """`python -m svae_lab.simulate` refuses a file, or a folder that is not a dataset, as its
    output."""
    from svae_lab.simulate.__main__ import main

    (tmp_path / "file").write_text("mine")
    (tmp_path / "folder").mkdir()
    with pytest.raises(SystemExit) as exit_status:
        main(["simulator=tiny", *(a.format(tmp=tmp_path) for a in arguments)])
    assert exit_status.value.code == 2
    error = capsys.readouterr().err
    assert len(error.splitlines()) == 1 and re.search(why, error), error
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder"]


def test_a_full_disk_is_one_line_naming_the_dataset_and_nothing_is_left(
    tmp_path, capsys, monkeypatch
):
    """Not a raw `OSError: [Errno 28]` traceback naming no path. A full disk is simulated: the
    lowest write of a run, `pq.write_table`, raises OSError(ENOSPC)."""
    import svae_lab.data.runlog as runlog
    from svae_lab.simulate.__main__ import main

    def disk_full(table, path, **_):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(runlog.pq, "write_table", disk_full)
    out = tmp_path / "data"
    with pytest.raises(SystemExit) as exit_status:
        main(["simulator=tiny", "--out", str(out)])
    assert exit_status.value.code == 1
    *_, line = capsys.readouterr().err.rstrip("\n").split("\n")  # after the progress bar
    assert re.fullmatch(
        rf"svae_lab.simulate: {re.escape(str(out))}: could not write run 'run_\d+' of the "
        r"dataset: No space left on device; what was there before is unchanged",
        line,
    )
    assert list(tmp_path.iterdir()) == []
