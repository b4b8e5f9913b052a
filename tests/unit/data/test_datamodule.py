import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from runlog_factory import make_dataset
from svae_lab.core.config import ConfigError
from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.robot import load_robot
from svae_lab.data.datamodule import FieldDataModule
from svae_lab.training.builders import dataset_path


@pytest.fixture(scope="module", params=["terrasentia", "orchard_scout"])
def setup_module_for_robot(request, tmp_path_factory):
    robot = load_robot(request.param)
    root, runs = make_dataset(tmp_path_factory.mktemp(request.param), robot, n_runs=10)
    dm = FieldDataModule(robot, path=root, batch_size=16)
    dm.setup()
    return robot, runs, dm


def test_batches_have_the_robot_shapes(setup_module_for_robot):
    robot, _, dm = setup_module_for_robot
    batch = next(iter(dm.train_dataloader()))
    assert batch["x_h"].shape == (16, robot.n_beams) and batch["x_h"].dtype == torch.float32
    assert batch["x_l"].shape == (16, robot.n_low_dim)
    assert batch["y"].shape == (16,) and batch["y"].dtype == torch.int64
    assert 0.0 <= batch["x_h"].min() and batch["x_h"].max() <= 1.0
    test_batch = next(iter(dm.test_dataloader()))
    assert test_batch["x_h"].shape[1] == robot.n_beams
    assert len(dm.train_dataloader()) == dm.n_train_batches


def test_splits_are_by_run_and_test_has_every_class(setup_module_for_robot):
    robot, runs, dm = setup_module_for_robot
    train, val, test = map(set, (dm.run_split.train, dm.run_split.val, dm.run_split.test))
    assert not (train & val or train & test or val & test)
    assert train | val | test == {run.run_id for run in runs}
    assert set(np.unique(dm.test_split.y)) == set(range(robot.n_classes))
    share = len(dm.test_split) / sum(run.n_steps for run in runs)
    assert 0.1 < share < 0.35


def test_balancing_follows_the_rules(setup_module_for_robot):
    robot, _, dm = setup_module_for_robot
    counts = dm.train_class_counts()
    raw = np.bincount(dm.train_split.y, minlength=robot.n_classes)
    assert dm.settings.undersampling == "stride"  # the default: every k-th step, k = 1 / keep
    for label, name in enumerate(robot.class_names):
        rule = robot.balance[name]
        kept = -(-raw[label] // round(1 / rule.keep)) if rule.keep < 1 else raw[label]  # ceil
        assert counts[name] == kept * rule.copies
    assert dm.n_train == sum(counts.values())
    # the test set is never balanced: every labelled step of the test runs, once
    assert sum(len(b["y"]) for b in dm.test_dataloader()) == len(dm.test_split)


def test_standardisation_uses_training_statistics(setup_module_for_robot):
    _, _, dm = setup_module_for_robot
    np.testing.assert_allclose(dm.stats.mean, dm.train_split.x_l.mean(axis=0), rtol=1e-5)
    x_l = torch.cat([b["x_l"] for b in dm.test_dataloader()])  # held-out runs, training stats
    expected = dm.stats.apply(dm.test_split.x_l)
    np.testing.assert_allclose(x_l.numpy(), expected, rtol=1e-6)


def test_fresh_augmentation_redraws_each_epoch_and_fixed_does_not(tmp_path):
    robot = load_robot("terrasentia")
    root, _ = make_dataset(tmp_path, robot, n_runs=6)
    fresh = FieldDataModule(robot, path=root, augmentation="fresh")
    fresh.setup()
    loader = fresh.train_dataloader()
    epochs = [torch.cat([b["x_h"] for b in loader]) for _ in range(2)]
    assert epochs[0].sum() != pytest.approx(epochs[1].sum().item(), rel=1e-9)
    fixed = FieldDataModule(robot, path=root, augmentation="fixed")
    fixed.setup()
    loader = fixed.train_dataloader()
    sums = [torch.cat([b["x_h"] for b in loader]).sum().item() for _ in range(2)]
    assert sums[0] == pytest.approx(sums[1], rel=1e-6)  # same rows, other order


def test_same_seeds_give_the_same_batches(tmp_path):
    robot = load_robot("terrasentia")
    root, _ = make_dataset(tmp_path, robot, n_runs=6)
    batches = []
    for _ in range(2):
        dm = FieldDataModule(robot, path=root, seed=3)
        dm.setup()
        batches.append(next(iter(dm.train_dataloader()))["x_h"])
    torch.testing.assert_close(batches[0], batches[1])


def test_bad_data_config_names_the_key(tmp_path):
    robot = load_robot("terrasentia")
    with pytest.raises(ConfigError, match=r"data.augmentation"):
        FieldDataModule(robot, path=tmp_path, augmentation="sometimes")
    with pytest.raises(ConfigError, match=r"data.balance: class\(es\) \['crash'\]"):
        FieldDataModule(robot, path=tmp_path, balance={"crash": {"keep": 1.0, "copies": 2}})
    with pytest.raises(ConfigError, match=r"data.balance.normal.copies"):
        FieldDataModule(robot, path=tmp_path, balance={"normal": {"keep": 1.0, "copies": 0}})
    with pytest.raises(ConfigError, match=r"data.batch_size"):
        FieldDataModule(robot, path=tmp_path, batch_size=0)


def test_without_a_path_the_simulated_benchmark_is_generated_and_reused(tmp_path):
    robot = load_robot("terrasentia")
    data = OmegaConf.create({"path": None, "simulator": "tiny", "cache_dir": str(tmp_path)})
    dm = FieldDataModule(robot, dataset_path(data, robot))
    dm.setup()
    (generated,) = tmp_path.iterdir()
    assert dm.dataset.root == generated and dm.dataset.info.source
    again = FieldDataModule(robot, dataset_path(data, robot))
    again.setup()
    assert list(tmp_path.iterdir()) == [generated]
    assert again.fingerprint() == dm.fingerprint()


def test_feature_stats_saved_with_a_model_load_back_exactly(setup_module_for_robot, tmp_path):
    _, _, dm = setup_module_for_robot
    dm.stats.save(tmp_path / "feature_stats.json")
    loaded = FeatureStats.load(tmp_path / "feature_stats.json")
    np.testing.assert_array_equal(
        loaded.apply(dm.test_split.x_l), dm.stats.apply(dm.test_split.x_l)
    )
