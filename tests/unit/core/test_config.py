"""Config folders that mirror the package; configs read with plain YAML as OmegaConf reads them."""

import pytest
import yaml
from omegaconf import OmegaConf

from svae_lab.core.config import ConfigError, load_config
from svae_lab.core.paths import CONF_DIR
from svae_lab.core.robot import RobotConfig
from svae_lab.simulate.simulator_config import SimulatorConfig, load_simulator
from svae_lab.train import compose_config


def test_simulator_configs_live_in_conf_simulate_like_the_package():
    assert (CONF_DIR / "simulate" / "tiny.yaml").is_file()
    assert not (CONF_DIR / "simulator").exists()
    assert load_simulator("tiny").name == "tiny"
    with pytest.raises(ConfigError, match=r"simulate/absent.yaml: no such simulator config"):
        load_simulator("absent")


def test_the_tracking_group_lives_in_conf_tracking_like_the_module():
    assert (CONF_DIR / "tracking" / "mlflow.yaml").is_file()
    assert not (CONF_DIR / "logger").exists()
    assert compose_config(["tracking.log_artifacts=false"]).tracking.log_artifacts is False


@pytest.mark.parametrize(
    "path",
    sorted((CONF_DIR / "robot").glob("*.yaml")) + sorted((CONF_DIR / "simulate").glob("*.yaml")),
    ids=lambda path: f"{path.parent.name}/{path.stem}",
)
def test_plain_yaml_reading_builds_what_omegaconf_builds(path):
    """`load_config` reads files without OmegaConf (so the ROS node needs no Hydra); on every
    shipped config it must give the config OmegaConf's structured merge gives."""
    schema = RobotConfig if path.parent.name == "robot" else SimulatorConfig
    yaml_node = OmegaConf.load(path)
    yaml_node.pop("defaults", None)
    expected = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), yaml_node))
    group = "robot" if schema is RobotConfig else "simulator"
    assert load_config(schema, path, group) == expected
    assert (
        load_config(schema, OmegaConf.create(OmegaConf.to_container(yaml_node)), group) == expected
    )


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"lidar": {"rate_hz": "fast"}}, "robot.lidar.rate_hz: Value 'fast' of type 'str'"),
        ({"lidar": {"n_beams": 1080.5}}, "robot.lidar.n_beams: Value '1080.5'"),
        ({"lidar": {"n_beams": True}}, "robot.lidar.n_beams: Value 'True' of type 'bool'"),
        ({"lidar": 3}, "robot.lidar: Merge error: int is not a LidarConfig"),
        ({"lidar": {"beams": 3}}, "robot.lidar.beams: Key 'beams' not in 'LidarConfig'"),
        ({"clip_m": None}, "robot.clip_m: field 'clip_m' is not Optional"),
        ({"class_names": "normal"}, "robot.class_names: Invalid value assigned: str"),
        ({"sectors_deg": [[-30, "ahead"]]}, "robot.sectors_deg[0]: must be a pair"),
        ({"balance": {"normal": {"kept": 1}}}, "robot.balance.normal.kept: Key 'kept' not in"),
        ({"name": "${oc.env:ROBOT}"}, "robot.name: '${…}' interpolation is Hydra's"),
        ({"sectors_deg": [[-30, 0], [0, "${x}"]]}, "robot.sectors_deg[1][1]: '${…}' interp"),
    ],
)
def test_plain_reading_refuses_a_wrong_key_or_type_naming_it(tmp_path, override, message):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(override))
    with pytest.raises(ConfigError) as error:
        load_config(RobotConfig, path, "robot")
    assert str(error.value).startswith(f"{path}: {message}")


def test_dicts_merge_onto_their_defaults_and_lists_replace_them():
    robot = load_config(RobotConfig, {"event_classes": {"row_collision": "row_collision"},
                                      "sectors_deg": [[-10, 10]]}, "robot")  # fmt: skip
    assert robot.event_classes == RobotConfig().event_classes
    assert robot.sectors_deg == [[-10.0, 10.0]]
    assert (
        load_config(RobotConfig, {"ros": {"scan_first_beam": "2"}}, "robot").ros.scan_first_beam
        == 2
    )
