"""A small detector graph with seeded random weights, for bundle tests that need no training."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import Tensor, nn

from svae_lab.data.features import FeatureStats
from svae_lab.deploy.bundle import Source
from svae_lab.deploy.decision import DecisionSettings
from svae_lab.deploy.preprocessing import Preprocessing
from svae_lab.deploy.writer import write_bundle
from svae_lab.models.components import GaussianEncoder, build_mlp
from svae_lab.robot import RobotConfig


class ToyGraph(nn.Module):
    """Preprocessing, a Gaussian encoder of x_h and a classifier on [mu, log_var, x_l]."""

    def __init__(self, robot: RobotConfig, stats: FeatureStats, latent_dim: int = 2) -> None:
        super().__init__()
        self.preprocessing = Preprocessing.for_robot(robot, stats)
        self.encoder = GaussianEncoder(robot.n_beams, [16], latent_dim)
        self.classifier = build_mlp(2 * latent_dim + robot.n_low_dim, [8], robot.n_classes)

    def forward(self, ranges: Tensor, wheel_speeds: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        x_h, x_l = self.preprocessing(ranges, wheel_speeds)
        mu, log_var = self.encoder(x_h)
        logits = self.classifier(torch.cat([mu, log_var, x_l], dim=1))
        return torch.softmax(logits, dim=1), mu, log_var


def toy_stats(robot: RobotConfig, mean: float = 0.2) -> FeatureStats:
    return FeatureStats(mean=[mean] * robot.n_low_dim, std=[0.5] * robot.n_low_dim)


def make_toy_bundle(
    out: Path,
    robot: RobotConfig,
    seed: int = 0,
    decision: DecisionSettings | None = None,
    mean: float = 0.2,
) -> ToyGraph:
    """Write a bundle of a `ToyGraph` (seeded weights, x_l means `mean`) into `out`."""
    torch.manual_seed(seed)
    graph = ToyGraph(robot, toy_stats(robot, mean)).eval()
    write_bundle(
        graph,
        out,
        method="toy",
        generative=True,
        latent_dim=2,
        robot=robot,
        stats=toy_stats(robot, mean),
        source=Source(run_id=None, git_commit="test", dataset_fingerprint=None),
        decision=decision,
    )
    return graph
