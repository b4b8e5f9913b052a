import pytest

from svae_lab.core.config import ConfigError
from svae_lab.core.paths import CONF_DIR
from svae_lab.core.robot import load_robot


@pytest.mark.parametrize("name", ["terrasentia", "orchard_scout"])
def test_robot_configs_load_and_derive_sizes(name):
    robot = load_robot(name)
    assert robot.n_low_dim == 2 + len(robot.sectors_deg)
    assert len(robot.beam_angles_rad) == robot.n_beams
    for beams in robot.sector_beam_slices:
        assert beams.stop > beams.start


def test_terrasentia_matches_the_paper():
    robot = load_robot("terrasentia")
    assert robot.n_beams == 1080 and robot.n_classes == 4 and robot.n_low_dim == 6
    assert robot.class_names[1] == "row_collision"
    # beam 540 is straight ahead; the first front sector is [-30°, -15°]
    assert robot.beam_angles_rad[540] == pytest.approx(0.0)
    assert robot.sector_beam_slices[0] == slice(420, 481)


def test_second_robot_differs():
    robot = load_robot("orchard_scout")
    assert robot.n_beams == 720 and robot.n_classes == 3
    assert robot.event_classes["traversable_obstacle"] == "obstacle"


def test_load_from_path():
    assert load_robot(CONF_DIR / "robot" / "terrasentia.yaml").name == "terrasentia"


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"lidar": {"n_beams": "many"}}, "robot.lidar.n_beams"),
        ({"lidar": {"n_beams": -5}}, "robot.lidar.n_beams: must be a positive beam count"),
        ({"sectors_deg": [[100, 170]]}, "robot.sectors_deg[0]: [100.0, 170.0]° lies outside"),
        ({"sectors_deg": [[10, 5]]}, "robot.sectors_deg[0]: must be [lo, hi] with lo < hi"),
        ({"clip_m": -1.0}, "robot.clip_m"),
        ({"class_names": ["normal", "normal"]}, "robot.class_names: has duplicates"),
        ({"event_classes": {"row_collision": "crash"}}, "robot.event_classes.row_collision"),
        ({"balance": {"normal": {"keep": 2.0}}}, "robot.balance.normal.keep"),
        ({"wheels": 4}, "robot.wheels"),
    ],
)
def test_bad_robot_config_names_the_key(override, message):
    with pytest.raises(ConfigError) as error:
        load_robot(override)
    assert message in str(error.value)


def test_bad_file_is_named(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("lidar:\n  n_beams: 0\n")
    with pytest.raises(ConfigError, match="broken.yaml: robot.lidar.n_beams"):
        load_robot(path)
    with pytest.raises(ConfigError, match="no such robot config"):
        load_robot("no_such_robot")
