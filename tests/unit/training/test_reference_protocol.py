"""`experiment=reference` yields the training samples of the authors' published code.

The authors' reading (their `custom_dataset.py`, described in docs/results/parity.md) is written
out here independently from their description: one sample per system line, the LiDAR line 8·i,
x_h = clip(r, 0, 1850 mm) / 1850 over r_0 … r_1079, four 25 cm clearance flags over beams
420:480 … 600:660 (mean of clip(r, 0, 250) / 250 truncated to an int), then the wheel speeds as
read; every 7th normal step kept (a counter over all files), untraversable ×3, traversable and
crash ×2, the copies with multiplicative noise. The platform reads the same files through its
importer and data module; originals must match value for value, copies in count and kind.
"""

import numpy as np
import pytest

from authors_factory import write_authors_run
from svae_lab.core.robot import load_robot
from svae_lab.data.importers.authors import AUTHORS_TO_PAPER_LABEL, import_authors_csv
from svae_lab.train import compose_config
from svae_lab.training.builders import build_datamodule

AUTHORS_COPIES = {0: 1, 1: 3, 2: 2, 3: 2}  # by the authors' label: normal, untrav., trav., crash


def authors_samples(lidar_path, system_path, normal_count: list[int]):
    """The authors' samples of one run: (x_h, flags, speeds, authors' label, copies) per kept
    step; `normal_count` is their counter of normal steps, shared across files."""
    lidar = [line.split(",") for line in lidar_path.read_text().splitlines()]
    samples = []
    for i, line in enumerate(system_path.read_text().splitlines()):
        system = line.split(",")
        dist = np.array([float(v) for v in lidar[8 * i]])[1:-1]  # r_0 … r_1079
        x_h = np.clip(dist, 0, 1850) / 1850
        local = np.clip(dist, 0, 250) / 250
        flags = np.array([int(local[lo : lo + 60].mean()) for lo in (420, 480, 540, 600)])
        speeds = np.array([float(system[40]), float(system[41])])
        label = int(system[-1])
        if label == 0:
            normal_count[0] += 1
            if (normal_count[0] - 1) % 7:
                continue
        samples.append((x_h, flags, speeds, label, AUTHORS_COPIES[label]))
    return samples


def write_runs(root, rng) -> None:
    """Six runs, each with every class, and ranges that put obstacles within 25 cm of some
    sectors and beyond the 1.85 m clip elsewhere."""
    for run in range(6):
        labels = rng.permutation([0] * 30 + [1] * 4 + [2] * 5 + [3] * 6).tolist()
        ranges = rng.integers(260, 3000, size=(len(labels), 1081))
        close = rng.random(len(labels)) < 0.5
        ranges[close, rng.integers(420, 660, size=close.sum())] = 150
        write_authors_run(root, f"run_{run}", labels, ranges_mm=ranges)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    root = tmp_path_factory.mktemp("authors")
    write_runs(root / "csv", np.random.default_rng(3))
    dataset = import_authors_csv(root / "csv", root / "runs", "terrasentia")
    cfg = compose_config(["experiment=reference", f"data.path={dataset}"])
    datamodule = build_datamodule(cfg, load_robot(cfg.robot))
    datamodule.setup()
    normal_count = [0]
    samples = []
    for run_id in datamodule.run_split.train:  # the authors' training folder: these runs
        csv = root / "csv"
        samples += authors_samples(
            csv / "lidar" / f"{run_id}.csv", csv / "system" / f"{run_id}.csv", normal_count
        )
    return datamodule, samples


def test_reference_trains_on_every_run_it_does_not_test(reference):
    datamodule, _ = reference
    split = datamodule.run_split
    assert split.val == () and len(split.train) + len(split.test) == 6


def test_reference_counts_per_class_are_the_authors(reference):
    datamodule, samples = reference
    expected = {}
    for *_, label, copies in samples:
        name = datamodule.robot.class_names[AUTHORS_TO_PAPER_LABEL[label]]
        expected[name] = expected.get(name, 0) + copies
    assert datamodule.train_class_counts() == expected
    assert datamodule.n_train == sum(copies for *_, copies in samples)


def test_reference_originals_are_the_authors_values(reference):
    datamodule, samples = reference
    x_h, x_l, y = datamodule._train_epoch(0)  # originals first, class by class, then copies
    n_originals = len(samples)
    for paper_label in range(4):
        ours = np.flatnonzero(y[:n_originals].numpy() == paper_label)
        theirs = [s for s in samples if AUTHORS_TO_PAPER_LABEL[s[3]] == paper_label]
        assert len(ours) == len(theirs)
        np.testing.assert_allclose(x_h[ours].numpy(), [s[0] for s in theirs], atol=1e-6)
        # x_l as read, not standardised: [flag_1 … flag_4, v_left, v_right]
        authors_x_l = [np.r_[s[1], s[2]] for s in theirs]
        np.testing.assert_allclose(x_l[ours].numpy(), authors_x_l, atol=1e-6)
    assert {0, 1} >= set(np.unique(x_l[:n_originals, :4].numpy()))
    assert 0 < x_l[:n_originals, :4].numpy().mean() < 1  # both flags occur


def test_reference_copies_are_noisy_copies_drawn_once(reference):
    datamodule, samples = reference
    first, again = datamodule._train_epoch(0), datamodule._train_epoch(7)
    x_h, x_l, _ = first
    n_originals = len(samples)
    copies_x_h, copies_x_l = x_h[n_originals:].numpy(), x_l[n_originals:].numpy()
    assert len(copies_x_h) == sum(copies - 1 for *_, copies in samples)
    assert (copies_x_h >= 0).all() and (copies_x_h <= 1).all()
    # fixed copies: the same noise in every epoch
    np.testing.assert_array_equal(again[0][n_originals:].numpy(), copies_x_h)
    sources = datamodule.train_split.x_h[datamodule._copy_rows]
    ratio = copies_x_h[sources < 0.8] / sources[sources < 0.8] - 1
    assert ratio.std() == pytest.approx(0.1, rel=0.1)  # ranges × (1 + 0.1 ε)
    source_x_l = datamodule.train_split.x_l[datamodule._copy_rows]
    np.testing.assert_array_equal(copies_x_l[:, 4:], source_x_l[:, 4:])  # speeds unchanged
    closed = source_x_l[:, :4] == 0
    assert (copies_x_l[:, :4][closed] == 0).all()  # a 0 flag stays 0 under ×(1 + 0.4 ε)
