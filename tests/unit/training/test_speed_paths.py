"""What the speed work changed: the allocator setting, the throttled progress bar, the time-left
estimate of a sweep. Their speed is measured by benchmarks/throughput.py; these check behaviour."""

import subprocess
import sys
from types import SimpleNamespace

import lightning as L
import pytest
from hydra import compose, initialize_config_dir
from lightning.pytorch.callbacks import TQDMProgressBar

from conftest import killed_at_exit
from svae_lab.core.paths import CONF_DIR
from svae_lab.core.robot import load_robot
from svae_lab.train import compose_config
from svae_lab.training.builders import build_datamodule, build_model, build_task
from svae_lab.training.callbacks import ThrottledProgressBar
from svae_lab.training.sweep import method_work
from svae_lab.training.sweep_progress import time_left

PAGE_FAULTS = """
import resource, sys, torch
from svae_lab.training.allocator import reuse_freed_memory
if sys.argv[1] == "reuse":
    assert reuse_freed_memory()
weight = torch.zeros(4000, 4000, requires_grad=True)  # 64 MB, over glibc's largest mmap threshold
for step in range(50):  # steps as in training: a 64 MB activation and gradient, freed each time
    if step == 40:
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    (weight * 2).sum().backward()
    weight.grad = None
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def page_faults(*modes: str) -> list[int]:
    """The faults of the last 10 steps, one fresh interpreter per mode, all at once: each counts
    its own process's faults, so they need not wait for one another."""
    processes = [
        subprocess.Popen([sys.executable, "-c", PAGE_FAULTS, mode], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
        for mode in modes
    ]  # fmt: skip
    with killed_at_exit(processes):
        outputs = [process.communicate(timeout=300) for process in processes]
    for process, (_, stderr) in zip(processes, outputs):
        assert process.returncode == 0, stderr[-2000:]
    return [int(stdout.split()[-1]) for stdout, _ in outputs]


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_reused_memory_is_not_page_faulted_again():
    default, reused = page_faults("default", "reuse")
    # 10 steps × 2 blocks × 64 MB in 4 KiB pages: ≈ 312 000 faults when each comes fresh. Kept
    # memory still faults now and then while the heap settles (at most 31 250 seen here).
    assert default > 200_000
    assert reused < default / 4


RELEASE = """
import sys, numpy as np
from svae_lab.training.allocator import release_freed_memory, reuse_freed_memory
def rss_mb():
    return int(open("/proc/self/statm").read().split()[1]) * 4096 / 2**20
assert reuse_freed_memory()
block = np.ones(50_000_000)  # 400 MB from the heap, touched
del block
kept = rss_mb()
release_freed_memory()
print(kept, rss_mb())
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_memory_kept_for_reuse_is_given_back_at_the_end_of_a_job():
    done = subprocess.run(
        [sys.executable, "-c", RELEASE], capture_output=True, text=True, check=True
    )
    kept, released = map(float, done.stdout.split())
    assert kept - released > 300  # the freed 400 MB stayed in the process until released


def draws(tiny_dataset, interval_s: float, monkeypatch) -> tuple[int, int]:
    """(redraws of the training bar, batches per epoch) over 2 epochs."""
    calls = []
    parent = TQDMProgressBar.on_train_batch_end
    monkeypatch.setattr(
        TQDMProgressBar, "on_train_batch_end", lambda *a, **k: calls.append(1) or parent(*a, **k)
    )
    cfg = compose_config([f"data.path={tiny_dataset}", "model=svae"])
    robot = load_robot(cfg.robot)
    datamodule = build_datamodule(cfg, robot)
    datamodule.setup()
    model = build_model(cfg, build_task(robot, datamodule))
    trainer = L.Trainer(
        max_epochs=2, limit_val_batches=0, logger=False,
        enable_checkpointing=False, callbacks=[ThrottledProgressBar(interval_s)],
    )  # fmt: skip
    trainer.fit(model, datamodule=datamodule)
    return len(calls), trainer.num_training_batches


def test_the_progress_bar_draws_first_and_last_batch_and_throttles_the_rest(
    tiny_dataset, monkeypatch
):
    every, n_batches = draws(tiny_dataset, 0.0, monkeypatch)
    assert n_batches >= 3 and every == 2 * n_batches
    throttled, _ = draws(tiny_dataset, 1e9, monkeypatch)
    assert throttled == 4  # first and last of each of the 2 epochs
    with pytest.raises(ValueError, match="interval_s"):
        ThrottledProgressBar(-1)


def test_method_work_ranks_the_paper_methods_before_any_run():
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        paper = compose("train", overrides=["experiment=paper"], return_hydra_config=True)
        quick = compose("train", overrides=["experiment=quick"], return_hydra_config=True)
        single = compose("train", overrides=["model=mlp"], return_hydra_config=True)
        work, work_quick, work_single = (method_work(c) for c in (paper, quick, single))
    assert sorted(work, key=work.get) == ["pca_mlr", "svae", "vae_mlp", "mlp", "svae_uni"]
    assert work["pca_mlr"] == 0
    assert work["svae_uni"] > 10 * work["mlp"]  # with its folded first layer (the default)
    # vae_mlp plans two stages of 30 epochs over the SVAE's network.
    assert work["vae_mlp"] == pytest.approx(2 * work["svae"])
    assert work_quick["svae_uni"] == pytest.approx(work["svae_uni"] * 5 / 30)
    assert list(work_single) == ["mlp"]


def fake_run(method: str, status: str, start_s: float, end_s: float | None = None):
    info = SimpleNamespace(
        status=status,
        start_time=int(start_s * 1000),
        end_time=None if end_s is None else int(end_s * 1000),
    )
    return SimpleNamespace(info=info, data=SimpleNamespace(tags={"method": method}))


def test_time_left_scales_unseen_methods_by_their_work_and_counts_running_jobs():
    record = {
        "jobs": {"big": 4, "small": 4, "none": 2},
        "work": {"big": 100.0, "small": 10.0, "none": 0.0},
        "parallel": 2,
    }
    runs = [
        fake_run("big", "FINISHED", 0, 800),
        fake_run("big", "FINISHED", 0, 1000),  # mean 900 s per big run
        fake_run("big", "RUNNING", 1000),  # 300 s in at 1300 s: 600 s to go
        fake_run("big", "FAILED", 0, 10),  # does not count as done
    ]
    # big: 1 waiting × 900 + 600 running; small: 4 × 90 (900 × 10/100); none: 2 × 0.
    assert time_left(record, runs, now_s=1300) == pytest.approx((900 + 600 + 360) / 2)
    runs.append(fake_run("small", "FINISHED", 0, 100))  # now fitted: a + b·work through both
    b = (900 - 100) / 90
    a = 100 - 10 * b
    expected = 900 + 600 + 3 * 100 + 2 * a
    assert time_left(record, runs, now_s=1300) == pytest.approx(expected / 2)
