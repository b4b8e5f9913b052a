"""Config folders that mirror the package; a config file read on its own (as the ROS node reads
its robot) gives what Hydra composes from it, and its errors name the file and the key."""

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
def test_a_file_read_on_its_own_gives_what_its_composed_node_gives(path):
    """`load_config` of a file (the ROS node's way, without Hydra) gives the config that the
    node Hydra composes from the same file gives: robots through `train`'s defaults list and the
    config store's schema, simulators (no store schema) from the file's node."""
    if path.parent.name == "robot":
        schema, group = RobotConfig, "robot"
        node = compose_config([f"robot={path.stem}"]).robot
        assert OmegaConf.to_object(node) == load_config(schema, path, group)
    else:
        schema, group = SimulatorConfig, "simulator"
        node = OmegaConf.load(path)
    config = load_config(schema, path, group)
    assert load_config(schema, node, group) == config
    assert config.name == path.stem


def test_a_composed_node_is_resolved_against_its_root():
    """Interpolations are Hydra's: in a node of a composed config they are resolved where the
    node sits, before the schema is applied."""
    root = OmegaConf.create({"robot": {"name": "${fleet}", "clip_m": "${clip}"}, "fleet": "scout",
                             "clip": 1.5})  # fmt: skip
    robot = load_config(RobotConfig, root.robot, "robot")
    assert (robot.name, robot.clip_m) == ("scout", 1.5)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"lidar": {"rate_hz": "fast"}}, "robot.lidar.rate_hz: Value 'fast' of type 'str'"),
        ({"lidar": {"n_beams": 1080.5}}, "robot.lidar.n_beams: Value '1080.5'"),
        ({"lidar": {"n_beams": True}}, "robot.lidar.n_beams: Value 'True' of type 'bool'"),
        ({"lidar": 3}, "robot.lidar: Merge error: int is not a subclass of LidarConfig"),
        ({"ros": {"scan_topic": "/s"}, "body": [1]}, "robot.body: Merge error: list is not a"),
        ({"lidar": {"beams": 3}}, "robot.lidar.beams: Key 'beams' not in 'LidarConfig'"),
        ({"clip_m": None}, "robot.clip_m: Incompatible value 'None' for field of type 'float'"),
        ({"class_names": "normal"}, "robot.class_names: Invalid value assigned: AnyNode is not"),
        ({"sectors_deg": [[-30, "ahead"]]}, "robot.sectors_deg[0]: must be a pair"),
        ({"balance": {"normal": {"kept": 1}}}, "robot.balance.normal.kept: Key 'kept' not in"),
        ({"name": "${oc.env:ROBOT}"}, "robot.name: '${…}' interpolation is Hydra's"),
        ({"sectors_deg": [[-30, 0], [0, "${x}"]]}, "robot.sectors_deg[1][1]: '${…}' interp"),
        ({"lidar": {"range_max_m": float("inf")}}, "robot.lidar.range_max_m: inf, expected a"),
        ({"sectors_deg": [[-30, float("nan")]]}, "robot.sectors_deg[0][1]: nan, expected a fin"),
        (["normal", "row_collision"], "expected a mapping of robot keys, got a list"),
    ],
)
def test_a_wrong_key_type_or_value_is_refused_naming_file_and_key(tmp_path, override, message):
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
