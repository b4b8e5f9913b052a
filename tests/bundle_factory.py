"""Small detector bundles with seeded random weights, for tests that need no training."""

from __future__ import annotations

from pathlib import Path

import torch

from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.robot import RobotConfig
from svae_lab.deploy.decision import DecisionSettings
from svae_lab.deploy.spec import Source
from svae_lab.export.bundle_writer import write_bundle
from svae_lab.export.graph import DetectorGraph
from svae_lab.export.preprocessing import Preprocessing
from svae_lab.models.svae.torch_model import SVAENetwork


def toy_graph(robot: RobotConfig, seed: int = 0, mean: float = 0.2) -> DetectorGraph:
    """A small SVAE network (seeded weights) behind the robot's preprocessing."""
    torch.manual_seed(seed)
    network = SVAENetwork(
        robot.n_beams, robot.n_low_dim, robot.n_classes,
        encoder_hidden=[16], decoder_hidden=[16], classifier_hidden=[8],
    )  # fmt: skip
    stats = FeatureStats(mean=[mean] * robot.n_low_dim, std=[0.5] * robot.n_low_dim)
    return DetectorGraph(Preprocessing.for_robot(robot, stats), network.eval()).eval()


def make_toy_bundle(
    out: Path,
    robot: RobotConfig,
    seed: int = 0,
    decision: DecisionSettings | None = None,
    mean: float = 0.2,
) -> DetectorGraph:
    """Write the bundle of `toy_graph(robot, seed, mean)` into `out`; returns the graph."""
    graph = toy_graph(robot, seed, mean)
    source = Source(run_id=None, git_commit="test", dataset_fingerprint=None)
    write_bundle(graph, out, method="toy", robot=robot, source=source, decision=decision)
    return graph
