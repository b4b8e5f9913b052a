"""The platform's preprocessing (`data.features` + the data module's standardisation) as a torch
module, so that an exported graph takes what the robot gives.

    pre = Preprocessing.for_robot(robot, stats)             # stats: the run's FeatureStats
    x_h, x_l = pre(ranges, wheel_speeds)                    # (B, H) metres, (B, 2) m/s
    x_h, x_l = pre(ranges)                                  # a LiDAR-only robot: no speeds

- x_h: ranges clamped to [0, clip_m] and divided by clip_m. +inf (no return) becomes 1, as in
  `data.features.scan_features`; -inf (REP 117: closer than the scanner can measure) becomes 0,
  which run logs never contain (their reader refuses negative ranges). NaN stays NaN: the caller
  decides what an invalid reading means (`svae_lab.deploy.bundle` refuses it by default). In the
  exported graph the division moves into the network's first layer where only that layer reads
  x_h (`deploy.folding`).
- x_l: [v_left, v_right, sector means of x_h] (`data.sector_features=mean`) or [25 cm clearance
  flags of each sector, v_left, v_right] (`authors_flags`), standardised with the training-set
  statistics. A robot without wheel speeds (`ros.wheel_topic: null`) has x_l without them:
  [sector means] or [flags], and the module takes the ranges alone.

With sector means, the standardised x_l is one matrix product with a bias over the wheel speeds
and the clamped ranges, [v_left, v_right, r_1 … r_H] (B, 2 + H) @ (2 + H, L) + (L,): the sector
averaging, the division by clip_m and the standardisation are folded into that matrix at
export time, so the ONNX graph holds a Concat and a Gemm where it held a sector MatMul, a Concat,
a Sub and a Div (fewer operators per scan). Its sums run in another
order than numpy's, so x_l agrees with `data.features` to float32 rounding
(tests/unit/export/test_preprocessing.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from svae_lab.core.feature_layout import FeatureStats, robot_sector_beams
from svae_lab.core.robot import RobotConfig
from svae_lab.data.features import CLEARANCE_M, check_sector_features


def sector_matrix(n_beams: int, sector_beams: Sequence[tuple[int, int]]) -> Tensor:
    """(H, S) float32 matrix whose column s averages the beams [start_s, stop_s)."""
    matrix = torch.zeros(n_beams, len(sector_beams), dtype=torch.float64)
    for column, (start, stop) in enumerate(sector_beams):
        if not 0 <= start < stop <= n_beams:
            raise ValueError(f"sector {column}: beams [{start}, {stop}) outside 0..{n_beams}")
        matrix[start:stop, column] = 1.0 / (stop - start)
    return matrix.float()


class Preprocessing(nn.Module):
    """Raw ranges (B, H) in metres and wheel speeds (B, 2) → x_h (B, H), standardised x_l (B, L).

    Args:
        n_beams: H.
        clip_m: clip distance of the ranges in metres.
        sector_beams: [start, stop) beam indices of each sector.
        mean, std: the standardisation of x_l (L = 2 + S values each).
        sector_features: `mean` ([v_left, v_right, sector means of x_h]) or `authors_flags`
            ([25 cm clearance flags, v_left, v_right]), as `data.features` reads x_l.
        wheel_speeds: False for a LiDAR-only robot: x_l has no speeds (L = S) and `forward`
            takes none.
    """

    def __init__(
        self,
        n_beams: int,
        clip_m: float,
        sector_beams: Sequence[tuple[int, int]],
        mean: Sequence[float],
        std: Sequence[float],
        sector_features: str = "mean",
        wheel_speeds: bool = True,
    ) -> None:
        super().__init__()
        check_sector_features(sector_features)
        n_speeds = 2 if wheel_speeds else 0
        n_low_dim = n_speeds + len(sector_beams)
        if len(mean) != n_low_dim or len(std) != n_low_dim:
            raise ValueError(
                f"feature statistics: expected {n_low_dim} values ({n_speeds} speeds + "
                f"{len(sector_beams)} sectors), got mean {len(mean)}, std {len(std)}"
            )
        if min(std) <= 0:
            raise ValueError(f"feature statistics: std must be > 0, got {list(std)}")
        self.n_beams = int(n_beams)
        self.clip_m = float(clip_m)
        self.sector_features = sector_features
        self.wheel_speeds = bool(wheel_speeds)
        self.sector_beams = [(int(start), int(stop)) for start, stop in sector_beams]
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32))  # (L,)
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32))  # (L,)
        # x_l = [v, r] @ low_dim_matrix + low_dim_bias (sector means), computed in float64:
        # (x_l_raw - mean) / std with x_l_raw = [v, (r / clip_m) @ sectors]; without speeds,
        # r @ low_dim_matrix + low_dim_bias.
        mean64 = torch.tensor(mean, dtype=torch.float64)
        std64 = torch.tensor(std, dtype=torch.float64)
        matrix = torch.zeros(n_speeds + n_beams, n_low_dim, dtype=torch.float64)
        for speed in range(n_speeds):
            matrix[speed, speed] = 1.0 / std64[speed]
        sectors = sector_matrix(n_beams, sector_beams).double()  # (H, S)
        matrix[n_speeds:, n_speeds:] = sectors / (self.clip_m * std64[n_speeds:])
        self.register_buffer("low_dim_matrix", matrix.float())  # (2 + H, L) or (H, L)
        self.register_buffer("low_dim_bias", (-mean64 / std64).float())  # (L,)

    @classmethod
    def for_robot(
        cls, robot: RobotConfig, stats: FeatureStats, sector_features: str = "mean"
    ) -> Preprocessing:
        beams = robot_sector_beams(robot, sector_features)
        return cls(
            robot.n_beams, robot.clip_m, beams, stats.mean, stats.std, sector_features,
            robot.has_wheel_speeds,
        )  # fmt: skip

    def forward(self, ranges: Tensor, wheel_speeds: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """(B, H) metres and (B, 2) m/s, or None where x_l has no speeds → x_h, x_l."""
        if (wheel_speeds is not None) != self.wheel_speeds:
            takes = "takes (B, 2) wheel speeds" if self.wheel_speeds else "takes no wheel speeds"
            raise ValueError(f"this preprocessing {takes} (its x_l is {self.mean.numel()} wide)")
        speeds = [wheel_speeds] if self.wheel_speeds else []
        clip = torch.tensor(self.clip_m, dtype=torch.float32)
        clamped = torch.clamp(ranges, min=0.0, max=self.clip_m)  # (B, H) metres
        x_h = clamped / clip  # (B, H)
        if self.sector_features == "authors_flags":
            # floor(mean(min(r, 25 cm) / 25 cm)) over a sector is 1 exactly when every beam
            # reads >= 25 cm: the minimum says so without a sum that float32 could round below 1.
            flags = [
                (ranges[:, start:stop].amin(dim=1, keepdim=True) >= CLEARANCE_M).float()
                for start, stop in self.sector_beams
            ]  # S × (B, 1)
            x_l = torch.cat([*flags, *speeds], dim=1)  # (B, L)
            return x_h, (x_l - self.mean) / self.std
        inputs = torch.cat([*speeds, clamped], dim=1) if speeds else clamped  # (B, 2 + H)
        return x_h, torch.addmm(self.low_dim_bias, inputs, self.low_dim_matrix)  # (B, L)
