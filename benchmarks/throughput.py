"""Steady-state training throughput of each method: the platform beside a bare PyTorch loop.

    python benchmarks/throughput.py [--methods svae,svae_uni] [--threads 1,2] [--repeats 10]
    python benchmarks/throughput.py --methods svae_uni model.fold_repeated_input=true \
        trainer.precision=bf16-mixed        # config overrides apply to both loops

For each method and thread count it prints samples/s of
- platform: `lightning.Trainer.fit` as `svae_lab.train` builds it (the model config's optimiser,
  the data module's in-memory batches, the progress bar, epoch-mean logging, and the allocator
  setting `reuse_freed_memory`), without the MLflow logger and checkpoint, which act only at
  epoch ends;
- bare: a loop in the authors' style over the same model and loss: default `torch.optim.Adam`
  (lr 5e-4), a `DataLoader` over a `TensorDataset`, batch 64, the same balanced training data,
  glibc's default allocator;
and the machine's measured fp32 matmul rate, with the samples/s that rate would allow for the
method's dense layers (6 FLOP per weight per sample for forward + backward), so the distance to
the hardware limit is visible.

How it measures: the two loops run in two worker processes (the allocator setting is
process-wide), each with the data set up once, taking turns `--repeats` times per method. A step
is the time from one batch's start to the next's (data, forward, backward, optimiser, hooks), and
the figure is 64 / the median step over all turns, after `WARMUP` steps per turn; the median is
robust to the scheduler hiccups that make a mean or a best-of vary by ±20 % on a small shared
machine. The quartiles of the step time are printed beside it. pca_mlr has no gradient steps: its
figure is the fitting of PCA + logistic regression on the whole training set (platform vs
scikit-learn alone, with its default solvers), median over the turns. Config overrides after
the options (`key=value`) build both loops' models; with `trainer.precision=bf16-mixed` the
platform's Trainer autocasts to bfloat16 and the bare loop wraps its step in the same
`torch.autocast`.
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import sys
import time
import traceback

WARMUP = 5


def matmul_gflops(size: int = 2048, repeats: int = 6) -> float:
    import torch

    a, b = torch.rand(size, size), torch.rand(size, size)
    a @ b
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * size**3 * repeats / (time.perf_counter() - start) / 1e9


class Worker:
    """One process's side: the data once, then the loop it times (platform or bare) on request."""

    def __init__(self, loop: str, overrides: list[str]):
        from svae_lab.core.robot import load_robot
        from svae_lab.train import compose_config
        from svae_lab.training.builders import build_datamodule, build_task

        self.loop, self.overrides = loop, overrides
        # Model keys exist only in their method's config; the data and robot ones apply here.
        self.base = compose_config([o for o in overrides if not o.startswith("model.")])
        robot = load_robot(self.base.robot)
        self.datamodule = build_datamodule(self.base, robot)
        self.datamodule.setup()
        if loop == "platform" and self.base.reuse_freed_memory:  # as train() does, after setup
            from svae_lab.training.allocator import reuse_freed_memory

            reuse_freed_memory()
        self.task = build_task(robot, self.datamodule)

    def config(self, method: str):
        from svae_lab.train import compose_config

        return compose_config([f"model={method}", *self.overrides])

    def model(self, cfg):
        from svae_lab.training.builders import build_model

        return build_model(cfg, self.task)

    def steps(self, method: str, threads: int, n_batches: int) -> list[float]:
        """Durations (s) of `n_batches` training steps after the warm-up."""
        import torch

        torch.set_num_threads(threads)
        torch.manual_seed(0)
        cfg = self.config(method)
        starts = (self._platform if self.loop == "platform" else self._bare)(cfg, n_batches)
        starts = starts[WARMUP : WARMUP + n_batches + 1]
        return [b - a for a, b in zip(starts[:-1], starts[1:])]

    def _platform(self, cfg, n_batches: int) -> list[float]:
        from hydra.utils import instantiate
        from lightning.pytorch.callbacks import Callback

        starts: list[float] = []

        class BatchStarts(Callback):
            def on_train_batch_start(self, trainer, module, batch, batch_idx):
                starts.append(time.perf_counter())

        # The run's progress bar as `train` builds it (conf/callbacks), where the trainer has one.
        bar = [instantiate(cfg.callbacks.progress_bar)] if cfg.trainer.enable_progress_bar else []
        trainer = instantiate(
            cfg.trainer,
            callbacks=[BatchStarts(), *bar],
            max_epochs=1,
            logger=False,
            limit_val_batches=0,
            limit_train_batches=WARMUP + n_batches + 1,
        )
        trainer.fit(self.model(cfg), datamodule=self.datamodule)
        return starts

    def _bare(self, cfg, n_batches: int) -> list[float]:
        import torch
        from torch.utils.data import DataLoader, TensorDataset

        model = self.model(cfg)
        x_h, x_l, y = self.datamodule._train_epoch(0)
        loader = DataLoader(TensorDataset(x_h, x_l, y), batch_size=64, shuffle=True)
        optimizer = torch.optim.Adam(model.parameters(), lr=5e-4)
        model.train()
        bf16 = str(cfg.trainer.precision).startswith("bf16")
        starts = []
        for x_h_batch, x_l_batch, y_batch in loader:
            starts.append(time.perf_counter())
            if len(starts) > WARMUP + n_batches:
                break
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                terms, _ = model.loss_terms({"x_h": x_h_batch, "x_l": x_l_batch, "y": y_batch})
            optimizer.zero_grad()
            terms["loss"].backward()
            optimizer.step()
        return starts

    def pca_fit_s(self, threads: int) -> float:
        """Seconds to fit pca_mlr on the whole training set."""
        import numpy as np
        import torch

        torch.set_num_threads(threads)
        if self.loop == "bare":
            from sklearn.decomposition import PCA
            from sklearn.linear_model import LogisticRegression

            # float64, as the platform's pca_mlr fits (same computation, no Trainer around it).
            x_h, x_l, y = (t.numpy() for t in self.datamodule._train_epoch(0))
            x_h, x_l = x_h.astype(np.float64), x_l.astype(np.float64)
            start = time.perf_counter()
            pca = PCA(30).fit(x_h)  # scikit-learn's defaults, as a user of it would write
            features = np.concatenate([pca.transform(x_h), x_l], axis=1)
            LogisticRegression(max_iter=2000).fit(features, y)
            return time.perf_counter() - start
        import lightning as L

        cfg = self.config("pca_mlr")
        trainer = L.Trainer(
            max_epochs=1, accelerator="cpu", logger=False, enable_checkpointing=False,
            enable_model_summary=False, num_sanity_val_steps=0, limit_val_batches=0,
            enable_progress_bar=False,
        )  # fmt: skip
        model = self.model(cfg)
        start = time.perf_counter()
        trainer.fit(model, datamodule=self.datamodule)
        return time.perf_counter() - start

    def limit(self, method: str, threads: int) -> tuple[float, float]:
        """(fp32 matmul GFLOP/s, samples/s that rate allows for the method's dense layers)."""
        import torch

        torch.set_num_threads(threads)
        from svae_lab.models.components import dense_weights

        gflops = matmul_gflops()
        if method == "pca_mlr":
            return gflops, float("nan")
        with torch.device("meta"):  # sizes only, no memory
            model = self.model(self.config(method))
        return gflops, gflops * 1e9 / (6 * dense_weights(model))


def serve(loop: str, connection, overrides: list[str]) -> None:
    """Worker process: answer (command, args) requests until told to stop."""
    import logging
    import os

    logging.getLogger("lightning.pytorch").setLevel(logging.ERROR)
    sys.stdout = sys.stderr = open(os.devnull, "w")  # progress bars: drawn, not shown
    try:
        worker = Worker(loop, overrides)
        connection.send(worker.datamodule.n_train)
        while (request := connection.recv()) is not None:
            command, args = request
            connection.send(getattr(worker, command)(*args))
    except Exception:  # the parent prints it: this process's stderr is muted
        connection.send(WorkerError(loop, traceback.format_exc()))


class WorkerError:
    """What a worker sends back instead of an answer when it fails."""

    def __init__(self, loop: str, trace: str):
        self.loop, self.trace = loop, trace


def receive(connection):
    """A worker's answer; its traceback, and exit status 1, where it failed."""
    answer = connection.recv()
    if isinstance(answer, WorkerError):
        sys.exit(f"the {answer.loop} worker failed:\n{answer.trace}")
    return answer


def _rate(samples_per_s: float, unit: str = "") -> str:
    return "—" if samples_per_s != samples_per_s else f"{samples_per_s:.0f}{unit}"  # NaN: none


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default="mlp,pca_mlr,vae_mlp,svae_uni,svae")
    parser.add_argument("--threads", default="1,2")
    parser.add_argument("--batches", type=int, default=70, help="timed steps per turn (epoch: 77)")
    parser.add_argument("--repeats", type=int, default=10, help="turns of each loop per method")
    parser.add_argument("overrides", nargs="*", help="config overrides for both loops (key=value)")
    args = parser.parse_args()
    context = multiprocessing.get_context("spawn")
    workers, processes = {}, []
    for loop in ("platform", "bare"):
        ours, theirs = context.Pipe()
        processes.append(
            context.Process(target=serve, args=(loop, theirs, args.overrides), daemon=True)
        )
        processes[-1].start()
        workers[loop] = ours
    n_train = [receive(connection) for connection in workers.values()][0]
    print(f"data: {n_train} balanced training samples, batch 64; figures are 64 / median step")
    if args.overrides:
        print(f"overrides: {' '.join(args.overrides)}")

    def ask(loop, command, *request_args):
        workers[loop].send((command, request_args))
        return receive(workers[loop])

    rows = []
    for threads in (int(t) for t in args.threads.split(",")):
        print(f"\n{threads} thread(s):")
        for method in args.methods.split(","):
            gflops, limit = ask("platform", "limit", method, threads)
            if method == "pca_mlr":
                times = {loop: [] for loop in workers}
                for _ in range(args.repeats):
                    for loop in workers:
                        times[loop].append(ask(loop, "pca_fit_s", threads))
                rate = {loop: n_train / statistics.median(t) for loop, t in times.items()}
                spread = {loop: "" for loop in workers}
            else:
                steps = {loop: [] for loop in workers}
                for _ in range(args.repeats):
                    for loop in workers:
                        steps[loop] += ask(loop, "steps", method, threads, args.batches)
                rate = {loop: 64 / statistics.median(s) for loop, s in steps.items()}
                spread = {}
                for loop, s in steps.items():
                    q1, _, q3 = statistics.quantiles(s, n=4)
                    spread[loop] = f" (step {q1 * 1e3:.1f}–{q3 * 1e3:.1f} ms)"
            ratio = rate["platform"] / rate["bare"]
            rows.append((threads, method, rate["platform"], rate["bare"], ratio, limit, gflops))
            print(
                f"  {method:9s} platform {rate['platform']:7.0f}/s{spread['platform']:22s} "
                f"bare {rate['bare']:7.0f}/s{spread['bare']:22s} ratio {ratio:4.2f}   "
                f"matmul {gflops:4.0f} GFLOP/s → bound {_rate(limit, '/s')}",
                flush=True,
            )
    for connection in workers.values():
        connection.send(None)
    for process in processes:
        process.join()
    print(
        "\n| threads | method | platform (samples/s) | bare loop (samples/s) | ratio "
        "| matmul GFLOP/s | matmul bound (samples/s) |"
    )
    print("|---|---|---|---|---|---|---|")
    for threads, method, platform, bare, ratio, limit, gflops in rows:
        print(f"| {threads} | {method} | {platform:.0f} | {bare:.0f} | {ratio:.2f} | {gflops:.0f} "
              f"| {_rate(limit)} |")  # fmt: skip


if __name__ == "__main__":
    main()
