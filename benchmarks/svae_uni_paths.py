"""svae_uni's computation paths side by side: the literal repeated input, the folded first layer,
and bf16 autocast (opt-in), on the default benchmark's training batches.

    python benchmarks/svae_uni_paths.py [--threads 1] [--turns 5] [--steps 10] [--diverge 40]

Prints, for one seeded network built both ways (`model.fold_repeated_input`):
- what folding does to the numbers: the loss and the largest difference of each gradient on one
  batch, relative to the gradient's scale, beside what running the unfolded network on another
  thread count does (float32 rounding of sums taken in another order, either way);
- how such rounding grows in training: the loss after `--diverge` identical Adam steps of the
  unfolded network on 1 and on 2 threads (the same code, rounding differently) and of the folded
  one, so the fold's difference can be read against the one a thread count already makes;
- step time (forward, backward, fused Adam) of each path, the paths taking turns in one process,
  median over `--turns` × `--steps` steps after a warm-up, and its ratio to the unfolded fp32 step:
  wall time, and the process's CPU time, which a machine shared with other jobs inflates less
  (the time this process waits for a core is not in it).
"""

from __future__ import annotations

import argparse
import copy
import functools
import statistics
import time

import torch

from svae_lab.core.robot import load_robot
from svae_lab.models.svae_uni.lightning_model import SVAEUni
from svae_lab.train import compose_config
from svae_lab.training.allocator import reuse_freed_memory
from svae_lab.training.builders import build_datamodule, build_task

WARMUP = 2


def build(task, fold: bool, seed: int = 0) -> SVAEUni:
    torch.manual_seed(seed)
    optimizer = functools.partial(torch.optim.Adam, lr=5e-4, fused=True)
    return SVAEUni(task, optimizer, fold_repeated_input=fold)


def step(model: SVAEUni, optimizer, batch, bf16: bool = False) -> float:
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        terms, _ = model.loss_terms(batch)
    optimizer.zero_grad()
    terms["loss"].backward()
    optimizer.step()
    return terms["loss"].item()


def gradients(model: SVAEUni, batch, threads: int) -> tuple[float, dict[str, torch.Tensor]]:
    """Loss and gradients of one batch with z = mu (no sampling), on `threads` threads, keyed as
    the unfolded network names them (the folded first layer as its x_h columns and one column
    of each x_l block)."""
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    model.eval()
    model.zero_grad()
    terms, _ = model.loss_terms(batch)
    terms["loss"].backward()
    torch.set_num_threads(before)
    network, n_beams = model.network, model.task.n_beams
    grads = {}
    if network.fold_repeated_input:
        layer = network.encoder.input_layer
        grads["first layer, x_h columns"] = layer.scan_weight.grad
        grads["first layer, x_l blocks"] = layer.low_dim_weight.grad
    else:
        first = network.encoder.trunk[0][0].weight.grad  # (out, H·(1+L))
        blocks = first[:, n_beams:].reshape(first.shape[0], network.n_low_dim, n_beams)
        spread = (blocks.amax(dim=2) - blocks.amin(dim=2)).abs().max().item()
        assert spread == 0.0, f"columns of an x_l block got different gradients ({spread})"
        grads["first layer, x_h columns"] = first[:, :n_beams]
        grads["first layer, x_l blocks"] = blocks[:, :, 0]
    for name, parameter in network.named_parameters():
        if not name.startswith(("encoder.input_layer", "encoder.trunk.0.0")):
            grads[name.replace("trunk.1.0", "trunk.0.2")] = parameter.grad.clone()
    return terms["loss"].item(), grads


def compare_one_batch(unfolded: SVAEUni, folded: SVAEUni, batch, threads: int) -> None:
    loss, reference = gradients(unfolded, batch, threads)
    others = {
        "folded": gradients(folded, batch, threads),
        f"unfolded on {3 - threads if threads <= 2 else 1} thread(s)": gradients(
            unfolded, batch, 3 - threads if threads <= 2 else 1
        ),
    }
    print(f"one batch, the same weights, z = mu; the unfolded network on {threads} thread(s) "
          f"(loss {loss:.6g}) against:")  # fmt: skip
    for label, (other_loss, grads) in others.items():
        relative = {
            name: ((reference[name] - g).abs().max() / reference[name].abs().max()).item()
            for name, g in grads.items()
        }
        worst = max(relative, key=relative.get)
        print(f"  {label:22s} loss relative difference {abs(other_loss - loss) / loss:.1e}; "
              f"gradients, largest |Δ| / max |g|: first layer x_h "
              f"{relative['first layer, x_h columns']:.1e}, x_l blocks "
              f"{relative['first layer, x_l blocks']:.1e}, "
              f"worst ({worst}) {relative[worst]:.1e}")  # fmt: skip
    print(
        "  (a hidden unit whose pre-activation lies within rounding of 0 flips its ReLU and "
        "changes the gradient by more than the rounding itself)"
    )


def divergence(task, batches, n_steps: int) -> None:
    runs = {"unfolded, 1 thread": (False, 1), "unfolded, 2 threads": (False, 2),
            "folded, 1 thread": (True, 1)}  # fmt: skip
    threads_before = torch.get_num_threads()
    losses = {}
    for name, (fold, threads) in runs.items():
        torch.set_num_threads(threads)
        model = build(task, fold)
        optimizer = model.optimizer_factory(model.parameters())
        model.train()
        torch.manual_seed(1)  # the same reparameterisation noise in every run
        losses[name] = [step(model, optimizer, batch) for batch in batches[:n_steps]]
    torch.set_num_threads(threads_before)
    print(f"\nloss after identical Adam steps from the same seed ({n_steps} steps):")
    shown = sorted({0, 4, 9, 19, n_steps - 1} & set(range(n_steps)))
    for index in shown:
        print(
            f"  step {index + 1:3d}: "
            + "   ".join(f"{n} {v[index]:.6g}" for n, v in losses.items())
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--turns", type=int, default=5)
    parser.add_argument("--steps", type=int, default=10, help="timed steps per path per turn")
    parser.add_argument("--diverge", type=int, default=40, help="steps of the rounding check")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cfg = compose_config(["model=svae_uni"])
    robot = load_robot(cfg.robot)
    datamodule = build_datamodule(cfg, robot)
    datamodule.setup()
    reuse_freed_memory()
    task = build_task(robot, datamodule)
    batches = [b for _, b in zip(range(max(args.diverge, args.steps + WARMUP)),
                                 datamodule.train_dataloader())]  # fmt: skip
    unfolded, folded = build(task, False), build(task, True)
    compare_one_batch(unfolded, folded, batches[0], args.threads)
    if args.diverge:
        divergence(task, batches, args.diverge)
    paths = {"unfolded fp32": (unfolded, False), "folded fp32": (folded, False),
             "folded bf16 autocast": (copy.deepcopy(folded), True)}  # fmt: skip
    optimizers = {
        name: model.optimizer_factory(model.parameters()) for name, (model, _) in paths.items()
    }
    times: dict[str, list[float]] = {name: [] for name in paths}
    cpu_times: dict[str, list[float]] = {name: [] for name in paths}
    for _ in range(args.turns):
        for name, (model, bf16) in paths.items():
            model.train()
            for index, batch in enumerate(batches[: args.steps + WARMUP]):
                start, cpu_start = time.perf_counter(), time.process_time()
                step(model, optimizers[name], batch, bf16)
                if index >= WARMUP:
                    times[name].append(time.perf_counter() - start)
                    cpu_times[name].append(time.process_time() - cpu_start)
    if not args.turns:
        return
    for label, measured in (("wall", times), ("CPU", cpu_times)):
        reference = statistics.median(measured["unfolded fp32"])
        print(f"\nstep {label} time, {args.threads} thread(s), median of "
              f"{args.turns} × {args.steps} steps:")  # fmt: skip
        for name, values in measured.items():
            median = statistics.median(values)
            q1, _, q3 = statistics.quantiles(values, n=4)
            print(f"  {name:21s} {median * 1e3:7.1f} ms (quartiles {q1 * 1e3:.0f}–{q3 * 1e3:.0f})"
                  f"   {reference / median:4.2f}× the unfolded fp32 step")  # fmt: skip


if __name__ == "__main__":
    main()
