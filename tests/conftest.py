"""Shared fixtures: small simulated datasets, built once per test session."""

from pathlib import Path

import pytest

from svae_lab.robot import load_robot
from svae_lab.simulate.benchmark import ensure_benchmark
from svae_lab.simulate.config import load_simulator


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The directory of the tiny TerraSentia benchmark (`conf/simulator/tiny.yaml`)."""
    cache = tmp_path_factory.mktemp("datasets")
    return ensure_benchmark(load_robot("terrasentia"), load_simulator("tiny"), cache_dir=cache)


@pytest.fixture(scope="session")
def tiny_dataset_orchard(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny benchmark for the orchard_scout robot (720 beams over 360°, 3 classes)."""
    cache = tmp_path_factory.mktemp("datasets_orchard")
    return ensure_benchmark(load_robot("orchard_scout"), load_simulator("tiny"), cache_dir=cache)
