"""Loading named configs: the folder that mirrors the package, and its old name for one release."""

import shutil

import pytest

import svae_lab.config
from svae_lab.config import ConfigError
from svae_lab.paths import CONF_DIR
from svae_lab.simulate.config import load_simulator


def test_simulator_configs_live_in_conf_simulate_like_the_package():
    assert (CONF_DIR / "simulate" / "tiny.yaml").is_file()
    assert not (CONF_DIR / "simulator").exists()
    assert load_simulator("tiny").name == "tiny"


def test_the_old_folder_is_still_read_with_a_warning_naming_the_new_one(tmp_path, monkeypatch):
    (tmp_path / "simulator").mkdir(parents=True)
    shutil.copy(CONF_DIR / "simulate" / "tiny.yaml", tmp_path / "simulator" / "mine.yaml")
    monkeypatch.setattr(svae_lab.config, "CONF_DIR", tmp_path)
    with pytest.warns(FutureWarning, match=r"conf/simulator/ is now conf/simulate/"):
        assert (
            load_simulator("mine").n_runs
            == load_simulator(CONF_DIR / "simulate" / "tiny.yaml").n_runs
        )
    with pytest.raises(ConfigError, match="no such simulator config"):
        load_simulator("absent")
