"""A real single-node SLURM cluster (scripts/slurm-local.sh) running a sweep via the launcher."""

import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from conftest import killed_at_exit, tiny_sweep_command
from svae_lab.core.provenance import pid_running
from svae_lab.tracking.store import PROJECT_DIR
from svae_lab.training.cluster import job_cpus

SCRIPT = PROJECT_DIR / "scripts" / "slurm-local.sh"
DAEMONS = ("munged", "slurmctld", "slurmd", "sinfo", "sbatch", "squeue")


def _pids(state: Path) -> dict[str, int]:
    files = {
        "slurmctld": state / "slurmctld.pid",
        "slurmd": state / "slurmd.pid",
        "munged": state / "munge" / "munged.pid",
    }
    return {name: int(path.read_text()) for name, path in files.items() if path.is_file()}


@pytest.fixture()
def slurm_cluster():
    missing = [tool for tool in DAEMONS if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"SLURM is not installed here ({', '.join(missing)} missing): "
                    "apt-get install slurm-wlm munge (scripts/system-packages.txt)")  # fmt: skip
    if os.geteuid() != 0:
        pytest.skip("the local SLURM cluster runs its daemons as root (SlurmUser=root)")
    state = Path(tempfile.mkdtemp(prefix="svae-slurm-"))  # short: it holds munge's unix socket
    env = dict(os.environ, SLURM_LOCAL_DIR=str(state))
    pids = {}
    try:
        up = subprocess.run(["bash", str(SCRIPT), "up"], env=env, capture_output=True, text=True,
                            timeout=120)  # fmt: skip
        pids = _pids(state)
        assert up.returncode == 0, up.stdout + up.stderr
        assert set(pids) == {"slurmctld", "slurmd", "munged"}
        conf = (state / "slurm.conf").read_text()
        assert f"CPUs={os.cpu_count()}" in conf and "NodeAddr=127.0.0.1" in conf
        yield {"SLURM_CONF": str(state / "slurm.conf"), "SLURM_LOCAL_DIR": str(state)}
    finally:
        subprocess.run(["bash", str(SCRIPT), "down"], env=env, capture_output=True, timeout=120)
        pids = pids or _pids(state)
        still = {name: pid for name, pid in pids.items() if pid_running(pid)}
        for pid in still.values():  # the script failed to stop them: do not leave daemons behind
            os.kill(pid, 9)
        shutil.rmtree(state, ignore_errors=True)
        assert not still, f"slurm-local.sh down left {still} running"


def _test_metrics(uri: str) -> dict[str, dict[str, float]]:
    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("svae_lab")
    runs = client.search_runs([experiment.experiment_id])
    children = [run for run in runs if run.data.tags.get("mlflow.parentRunId")]
    assert all(run.info.status == "FINISHED" for run in children), [
        (run.info.run_name, run.info.status) for run in children
    ]
    return {
        run.info.run_name: {k: v for k, v in run.data.metrics.items() if k.startswith("test/")}
        for run in children
    }


@pytest.mark.integration
def test_a_sweep_on_slurm_gives_the_runs_of_a_local_sweep(
    slurm_cluster, tiny_dataset, tiny_sweep, tmp_path, new_store
):
    # As many CPUs per job as each of tiny_sweep's two local jobs had threads: same numbers.
    cpus = max(1, (os.cpu_count() or 1) // 2)
    env = dict(os.environ, **slurm_cluster)
    env["MLFLOW_TRACKING_URI"] = slurm_uri = new_store(tmp_path / "slurm" / "mlflow.db")
    command = [
        *tiny_sweep_command(tiny_dataset, tmp_path / "slurm"), "seed=0,1", "model=svae,mlp",
        "hydra/launcher=slurm", f"hydra.launcher.cpus_per_task={cpus}", "hydra.launcher.mem_gb=2",
        "hydra.launcher.timeout_min=10", "tracking.log_artifacts=false",
    ]  # fmt: skip
    # The same runs launched locally: svae in tiny_sweep, mlp here, one job after the other in
    # the launching process (no worker processes to start) with the threads of a parallel job;
    # started beside the SLURM sweep, which leaves cores idle while it submits and polls. Its
    # output goes to a file: a pipe unread until the SLURM sweep ends could fill and stall it.
    local_root = tmp_path / "local"
    local_uri = new_store(local_root / "mlflow.db")
    local_log = tmp_path / "local.log"
    with killed_at_exit([]) as processes, local_log.open("w") as output:
        processes.append(subprocess.Popen(
            [*tiny_sweep_command(tiny_dataset, local_root), "seed=0,1", "model=mlp",
             "hydra.launcher.n_jobs=1", f"threads={cpus}", "tracking.log_artifacts=false"],
            env=dict(os.environ, MLFLOW_TRACKING_URI=local_uri), stdout=output,
            stderr=subprocess.STDOUT,
        ))  # fmt: skip
        on_slurm = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
        processes[0].wait(timeout=600)
    assert on_slurm.returncode == 0, on_slurm.stdout[-3000:] + on_slurm.stderr[-3000:]
    assert processes[0].returncode == 0, local_log.read_text()[-3000:]
    # the jobs ran as the four tasks of one SLURM array, which the cluster saw complete
    tasks = sorted(
        p.name for p in (tmp_path / "slurm" / "multirun" / ".submitit").glob("[0-9]*_[0-9]*")
    )
    assert len(tasks) == 4 and len({task.split("_")[0] for task in tasks}) == 1, tasks
    # submitit reads a task's result as soon as the task has written it, which may be a moment
    # before slurmd reports the task's end: wait (up to 30 s) until no task is still RUNNING.
    deadline = time.monotonic() + 30
    while True:
        states = subprocess.run(
            ["squeue", "-h", "-t", "all", "-o", "%i %T", "-j", tasks[0].split("_")[0]],
            env=env,
            capture_output=True,
            text=True,
            timeout=30,
        ).stdout.split("\n")
        found = sorted(line.split()[1] for line in states if line.strip())
        if "RUNNING" not in found or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert found == ["COMPLETED"] * 4, states
    # their progress lines reached the launching shell, and the summary closed the sweep
    assert on_slurm.stdout.count(": training, 1 epochs") == 4
    assert "[4/4] " in on_slurm.stdout and "sweep finished" in on_slurm.stdout

    client = MlflowClient(slurm_uri)
    runs = client.search_runs([client.get_experiment_by_name("svae_lab").experiment_id])
    (parent,) = [run for run in runs if run.data.tags.get("svae_lab.role") == "sweep"]
    assert parent.info.status == "FINISHED" and parent.data.metrics["sweep/n_finished"] == 4

    expected = _test_metrics(tiny_sweep["uri"]) | _test_metrics(local_uri)
    got = _test_metrics(slurm_uri)
    assert sorted(got) == ["mlp-seed0", "mlp-seed1", "svae-seed0", "svae-seed1"]
    for name, metrics in got.items():
        assert {"test/kappa", "test/avg_acc"} <= set(metrics)
        assert metrics == pytest.approx(expected[name], abs=1e-6), name


def test_a_slurm_job_trains_with_the_cpus_slurm_gives_it(monkeypatch):
    launcher = {"_target_": "hydra_plugins.svae_lab_slurm.launcher.SlurmLauncher",
                "cpus_per_task": 4}  # fmt: skip
    monkeypatch.delenv("SLURM_JOB_ID", raising=False)
    monkeypatch.delenv("SLURM_CPUS_PER_TASK", raising=False)
    assert job_cpus(None, multirun=False) is None
    assert (
        job_cpus({"_target_": "hydra_plugins.hydra_joblib_launcher.x", "n_jobs": 2}, True) is None
    )
    assert job_cpus(launcher, multirun=True) == 4
    monkeypatch.setenv("SLURM_JOB_ID", "17")
    monkeypatch.setenv("SLURM_CPUS_PER_TASK", "3")
    assert job_cpus(launcher, multirun=True) == 3
    assert job_cpus(None, multirun=False) == 3  # also a single run started with srun/sbatch
