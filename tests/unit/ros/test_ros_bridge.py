"""The path bridge from the system's rospy into the venv: what it links and what it refuses."""

import sys

import pytest

from svae_lab.ros.bridge import BridgeError, package_paths


def test_links_only_what_the_venv_lacks():
    found = {
        "version": list(sys.version_info[:2]),
        "modules": {
            "numpy": "/usr/lib/python3/dist-packages/numpy",  # the venv has its own
            "pytest": "/usr/lib/python3/dist-packages/pytest",
            "rospy_stand_in_nobody_has": "/usr/lib/python3/dist-packages/rospy_stand_in",
            "single_file_module_nobody_has": "/usr/lib/python3/dist-packages/em.py",
        },
    }
    links = package_paths(found)
    assert sorted(links) == ["rospy_stand_in_nobody_has", "single_file_module_nobody_has"]
    assert links["single_file_module_nobody_has"].name == "em.py"


def test_refuses_another_python_version():
    found = {"version": [sys.version_info[0], sys.version_info[1] + 1], "modules": {}}
    with pytest.raises(BridgeError, match="rospy's compiled dependencies need the same version"):
        package_paths(found)


def test_judging_what_to_link_leaves_the_import_path_as_it_was():
    before = sys.path[:]
    package_paths({"version": list(sys.version_info[:2]), "modules": {}})
    assert sys.path == before
