"""The shortest `make reproduce` this machine allows: the paper protocol's matmuls at its fp32 rate.

    python benchmarks/reproduce_bound.py [--jobs 2] [--seeds 10]

`make reproduce` trains 5 methods × 10 seeds (`experiment=paper`), `--jobs` at a time with one
thread each, as the joblib launcher runs them on this machine. This script counts the matrix
products those runs must compute and divides them by the fp32 matmul rate the machine reaches
with `--jobs` processes multiplying at once, one thread each:

- FLOPs are counted by `torch.utils.flop_counter.FlopCounterMode` on one training step (batch 64:
  forward, backward, in each of vae_mlp's two stages) and one evaluation pass of each method as
  `svae_lab.train` builds it, scaled to the default benchmark's training, validation and test
  sizes, the planned epochs (validation after every epoch, the test once) and the seeds.
- The rate is the median of square 2048 × 2048 products in `--jobs` processes started together:
  the most favourable shape (the methods' own products are thinner: a weight gradient's inner
  dimension is the batch, 64), so the time it gives is a floor.

Everything else a run does (elementwise work, the optimiser's pass over the weights, data,
logging, pca_mlr's fit, process start) only adds to it. A floor above the target of 40 minutes
means no exact speed-up can reach that target on this machine at fp32; only fewer FLOPs (another
protocol) or a faster arithmetic (a GPU, AMX bf16) can. Measure on a quiet machine: other load
lowers the rate and raises the floor.
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from svae_lab.core.robot import load_robot
from svae_lab.train import compose_config
from svae_lab.training.builders import build_datamodule, build_model, build_task, planned_epochs

METHODS = ("svae_uni", "mlp", "vae_mlp", "svae", "pca_mlr")
BATCH = 64


def matmul_rate(size: int = 2048, repeats: int = 8) -> float:
    """GFLOP/s of one thread multiplying square fp32 matrices (median of `repeats`)."""
    torch.set_num_threads(1)
    a, b = torch.rand(size, size), torch.rand(size, size)
    a @ b
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - start)
    return 2 * size**3 / statistics.median(times) / 1e9


def concurrent_rate(jobs: int) -> float:
    """Median per-process GFLOP/s with `jobs` processes multiplying at once."""
    with multiprocessing.get_context("spawn").Pool(jobs) as pool:
        return statistics.median(pool.starmap(matmul_rate, [()] * jobs))


def flops(step) -> int:
    with FlopCounterMode(display=False) as counter:
        step()
    return counter.get_total_flops()


def batch(n_beams: int, n_low_dim: int, n_classes: int) -> dict[str, torch.Tensor]:
    """Random inputs of the right shapes: the FLOPs of a dense layer do not depend on values."""
    return {
        "x_h": torch.rand(BATCH, n_beams),
        "x_l": torch.randn(BATCH, n_low_dim),
        "y": torch.randint(n_classes, (BATCH,)),
    }


def method_flops(cfg, task, method: str) -> tuple[list[tuple[int, int]], int]:
    """([(epochs, FLOPs of one training sample)] per training stage, FLOPs of one evaluated
    sample) for `method` as the training code builds it."""
    model = build_model(cfg, task)
    epochs = planned_epochs(cfg, method, model)
    data = batch(task.n_beams, task.n_low_dim, task.n_classes)

    def train_step() -> None:
        model.train()
        terms, _ = model.loss_terms(data)
        if terms["loss"].requires_grad:
            terms["loss"].backward()

    def evaluate() -> None:
        model.eval()
        with torch.no_grad():
            model.loss_terms(data)

    if method == "pca_mlr":  # no gradient steps: its fit is not a batch of matmuls
        return [], flops(evaluate) // BATCH
    if method == "vae_mlp":  # two stages of `epochs / 2`, as its on_train_epoch_start sets them
        # Without a Trainer the epoch is 0, so a VAE stage of 0 epochs puts it in stage 2.
        stages, vae_epochs = [], model.vae_epochs
        for stage_2 in (False, True):
            model.vae_epochs = 0 if stage_2 else vae_epochs
            assert model.in_classifier_stage == stage_2
            model.network.encoder.requires_grad_(not stage_2)
            model.network.decoder.requires_grad_(not stage_2)
            model.network.classifier.requires_grad_(stage_2)
            stages.append((epochs // 2, flops(train_step) // BATCH))
        model.vae_epochs = vae_epochs
        return stages, flops(evaluate) // BATCH
    return [(epochs, flops(train_step) // BATCH)], flops(evaluate) // BATCH


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2, help="runs at once, one thread each")
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()

    base = compose_config(["experiment=paper"])
    robot = load_robot(base.robot)
    datamodule = build_datamodule(base, robot)
    datamodule.setup()
    n_train = datamodule.n_train
    n_val = sum(len(b["y"]) for b in datamodule.val_dataloader())
    n_test = sum(len(b["y"]) for b in datamodule.test_dataloader())
    task = build_task(robot, datamodule)
    print(f"data: {n_train} training samples per epoch (balanced), {n_val} validation, "
          f"{n_test} test; {args.seeds} seeds, {args.jobs} jobs at once")  # fmt: skip

    total = 0.0
    print(f"\n  {'method':9s} {'epochs':>6s} {'train GFLOP/sample':>19s} {'eval':>8s} "
          f"{'GFLOP/run':>10s}")  # fmt: skip
    for method in METHODS:
        cfg = compose_config(["experiment=paper", f"model={method}"])
        torch.manual_seed(0)
        stages, per_eval = method_flops(cfg, task, method)
        epochs = sum(e for e, _ in stages)
        run = sum(e * n_train * f for e, f in stages) + (epochs * n_val + n_test) * per_eval
        total += args.seeds * run
        per_train = "/".join(f"{f / 1e9:.5f}" for _, f in stages) or "—"
        print(f"  {method:9s} {epochs:6d} {per_train:>19s} {per_eval / 1e9:8.5f} "
              f"{run / 1e9:10.0f}")  # fmt: skip

    rate = concurrent_rate(args.jobs)
    floor_s = total / 1e9 / (rate * args.jobs)
    print(f"\nmatmul work of the sweep: {total / 1e12:.1f} TFLOP")
    print(f"fp32 matmul rate: {rate:.1f} GFLOP/s per job with {args.jobs} multiplying at once")
    print(f"floor of the sweep's wall time: {floor_s / 60:.1f} min "
          f"({'above' if floor_s > 40 * 60 else 'within'} the 40 min target)")  # fmt: skip


if __name__ == "__main__":
    main()
