"""Steady-state training throughput of each method: the platform beside a bare PyTorch loop.

    python benchmarks/throughput.py [--methods svae,svae_uni] [--threads 1,2] [--batches 30]

For each method and thread count it prints samples/s of
- platform: `lightning.Trainer.fit` exactly as `svae_lab.train` builds it (the model config's
  optimiser, the data module's in-memory batches, per-epoch logging), timed over `--batches`
  training batches after a warm-up;
- bare: a loop in the authors' style over the same model and loss: default `torch.optim.Adam`
  (lr 5e-4), a `DataLoader` over a `TensorDataset`, batch 64, the same balanced training data;
and the machine's measured fp32 matmul rate, with the samples/s that rate would allow for the
method's dense layers (6 FLOP per weight per sample for forward + backward), so the distance to
the hardware limit is visible. pca_mlr has no gradient steps: its "throughput" is the fitting of
PCA + logistic regression on the whole training set (platform vs scikit-learn alone, with its
default solvers). Each figure is the best of `--repeats` measurements.
"""

from __future__ import annotations

import argparse
import time

import lightning as L
import numpy as np
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback
from sklearn.decomposition import PCA
from sklearn.linear_model import LogisticRegression
from torch.utils.data import DataLoader, TensorDataset

from svae_lab.robot import CONF_DIR, load_robot
from svae_lab.train import build_datamodule, build_task

WARMUP = 5


class BatchTimer(Callback):
    """Wall time of training batches WARMUP … WARMUP + n (forward, backward, step, data)."""

    def __init__(self, n_batches: int):
        self.n_batches = n_batches
        self.start = self.stop = None

    def on_train_batch_start(self, trainer, module, batch, batch_idx):
        if batch_idx == WARMUP:
            self.start = time.perf_counter()

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
        if batch_idx == WARMUP + self.n_batches - 1:
            self.stop = time.perf_counter()
            trainer.should_stop = True


def matmul_gflops(size: int = 2048, repeats: int = 6) -> float:
    a, b = torch.rand(size, size), torch.rand(size, size)
    a @ b
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * size**3 * repeats / (time.perf_counter() - start) / 1e9


def dense_weights(module: torch.nn.Module) -> int:
    return sum(p.numel() for name, p in module.named_parameters() if name.endswith("weight"))


def platform_rate(cfg, datamodule, task, n_batches: int) -> float:
    model = instantiate(cfg.model, task=task, _convert_="object")
    timer = BatchTimer(n_batches)
    trainer = L.Trainer(
        max_epochs=1,
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=True,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        limit_val_batches=0,
        limit_train_batches=WARMUP + n_batches,
        callbacks=[timer],
    )
    trainer.fit(model, datamodule=datamodule)
    return n_batches * datamodule.batch_size / (timer.stop - timer.start)


def bare_rate(cfg, datamodule, task, n_batches: int) -> float:
    model = instantiate(cfg.model, task=task, _convert_="object")
    x_h, x_l, y = datamodule._train_epoch(0)
    loader = DataLoader(TensorDataset(x_h, x_l, y), batch_size=64, shuffle=True)
    optimizer = torch.optim.Adam(model.parameters(), lr=5e-4)
    model.train()
    done, start = 0, None
    for x_h_batch, x_l_batch, y_batch in loader:
        if done == WARMUP:
            start = time.perf_counter()
        terms, _ = model.loss_terms({"x_h": x_h_batch, "x_l": x_l_batch, "y": y_batch})
        optimizer.zero_grad()
        terms["loss"].backward()
        optimizer.step()
        done += 1
        if done == WARMUP + n_batches:
            break
    return n_batches * 64 / (time.perf_counter() - start)


def pca_rates(cfg, datamodule, task) -> tuple[float, float]:
    # float64, as the platform's pca_mlr fits (same computation, no Trainer around it).
    x_h, x_l, y = (t.numpy() for t in datamodule._train_epoch(0))
    x_h, x_l = x_h.astype(np.float64), x_l.astype(np.float64)
    start = time.perf_counter()
    pca = PCA(30).fit(x_h)  # scikit-learn's defaults, as a user of it would write
    features = np.concatenate([pca.transform(x_h), x_l], axis=1)
    LogisticRegression(max_iter=2000).fit(features, y)
    bare = len(y) / (time.perf_counter() - start)
    model = instantiate(cfg.model, task=task, _convert_="object")
    trainer = L.Trainer(
        max_epochs=1, accelerator="cpu", logger=False, enable_checkpointing=False,
        enable_model_summary=False, num_sanity_val_steps=0, limit_val_batches=0,
    )  # fmt: skip
    start = time.perf_counter()
    trainer.fit(model, datamodule=datamodule)
    return len(y) / (time.perf_counter() - start), bare


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default="mlp,pca_mlr,vae_mlp,svae_uni,svae")
    parser.add_argument("--threads", default="1,2")
    parser.add_argument("--batches", type=int, default=70, help="timed batches (an epoch: 77)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        base = compose("train")
    robot = load_robot(base.robot)
    datamodule = build_datamodule(base, robot)
    datamodule.setup()
    task = build_task(robot, datamodule)
    print(f"data: {datamodule.n_train} balanced training samples, batch {datamodule.batch_size}")
    rows = []
    for threads in (int(t) for t in args.threads.split(",")):
        torch.set_num_threads(threads)
        gflops = matmul_gflops()
        print(f"\n{threads} thread(s): fp32 matmul {gflops:.0f} GFLOP/s")
        for method in args.methods.split(","):
            with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
                cfg = compose("train", overrides=[f"model={method}"])
            torch.manual_seed(0)
            if method == "pca_mlr":
                rates = [pca_rates(cfg, datamodule, task) for _ in range(args.repeats)]
                platform, bare = max(r[0] for r in rates), max(r[1] for r in rates)
                limit = float("nan")
            else:
                platform = max(
                    platform_rate(cfg, datamodule, task, args.batches) for _ in range(args.repeats)
                )
                bare = max(
                    bare_rate(cfg, datamodule, task, args.batches) for _ in range(args.repeats)
                )
                weights = dense_weights(instantiate(cfg.model, task=task, _convert_="object"))
                limit = gflops * 1e9 / (6 * weights)
            rows.append((threads, method, platform, bare, limit))
            print(
                f"  {method:9s} platform {platform:9.0f} samples/s   bare loop {bare:9.0f} "
                f"samples/s   ratio {platform / bare:5.2f}   matmul-bound {limit:9.0f} samples/s",
                flush=True,
            )
    print(
        "\n| threads | method | platform (samples/s) | bare loop (samples/s) | ratio "
        "| matmul bound |"
    )
    print("|---|---|---|---|---|---|")
    for threads, method, platform, bare, limit in rows:
        print(f"| {threads} | {method} | {platform:.0f} | {bare:.0f} | {platform / bare:.2f} | "
              f"{limit:.0f} |")  # fmt: skip


if __name__ == "__main__":
    main()
