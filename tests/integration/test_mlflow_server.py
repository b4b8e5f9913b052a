"""A real `mlflow server` on a free loopback port over a store made by a tiny sweep; the shared
tracking server of `make server` (PostgreSQL, artefact proxy, basic auth) under concurrent
clients and a restart in the middle of a sweep."""

import base64
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from conftest import killed_at_exit
from svae_lab.core.provenance import pid_running
from svae_lab.tracking.store import PROJECT_DIR


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def get(base: str, path: str):
    with urllib.request.urlopen(base + path, timeout=10) as response:
        return json.loads(response.read())


def post(base: str, path: str, body: dict):
    request = urllib.request.Request(
        base + path, data=json.dumps(body).encode(), headers={"Content-Type": "application/json"}
    )
    with urllib.request.urlopen(request, timeout=10) as response:
        return json.loads(response.read())


@pytest.fixture()
def server(tiny_sweep):
    port = free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", tiny_sweep["uri"],
         "--host", "127.0.0.1", "--port", str(port), "--workers", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        # no job runner (MLflow's GenAI jobs, unused here, as in scripts/tracking-server.sh): one
        # interpreter less to start, and SIGTERM stops the server in about a second, not several
        env=dict(os.environ, MLFLOW_SERVER_ENABLE_JOB_EXECUTION="false"),
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(120):
            try:
                urllib.request.urlopen(base + "/health", timeout=1)
                break
            except OSError:
                if process.poll() is not None:
                    raise RuntimeError(process.stderr.read().decode()[-2000:]) from None
                time.sleep(0.5)
        else:
            raise TimeoutError("mlflow server did not answer on /health within 60 s")
        yield base
    finally:
        process.terminate()
        process.wait(timeout=30)


@pytest.mark.integration
def test_server_shows_sweep_runs_metrics_and_artifacts(server):
    experiment = get(server, "/api/2.0/mlflow/experiments/get-by-name?experiment_name=svae_lab")
    experiment_id = experiment["experiment"]["experiment_id"]
    runs = post(server, "/api/2.0/mlflow/runs/search", {"experiment_ids": [experiment_id]})["runs"]

    def tags(run):
        return {tag["key"]: tag["value"] for tag in run["data"].get("tags", [])}

    (parent,) = [run for run in runs if tags(run).get("svae_lab.role") == "sweep"]
    parent_id = parent["info"]["run_id"]
    children = [run for run in runs if tags(run).get("mlflow.parentRunId") == parent_id]
    assert sorted(run["info"]["run_name"] for run in children) == ["svae-seed0", "svae-seed1"]
    for run in children:
        assert run["info"]["status"] == "FINISHED"
        assert tags(run)["method"] == "svae"
        metrics = {metric["key"] for metric in run["data"]["metrics"]}
        assert {"test/kappa", "test/avg_acc", "test/acc/row_collision"} <= metrics
        params = {param["key"]: param["value"] for param in run["data"]["params"]}
        assert params["seed"] == tags(run)["seed"]
        listing = get(server, f"/api/2.0/mlflow/artifacts/list?run_id={run['info']['run_id']}")
        names = {entry["path"] for entry in listing["files"]}
        assert {"confusion.json", "reconstructions.png", "timeline.png", "model"} <= names


# --- The shared tracking server of `make server`: PostgreSQL, artefact proxy, basic auth --------

SERVER_SCRIPT = PROJECT_DIR / "scripts" / "tracking-server.sh"
USER, PASSWORD = "lab-admin", secrets.token_urlsafe(16)


def _server_env(state: Path, port: int) -> dict[str, str]:
    return dict(
        os.environ, SERVER_DIR=str(state), SERVER_PORT=str(port), PYTHON=sys.executable,
        MLFLOW_TRACKING_USERNAME=USER, MLFLOW_TRACKING_PASSWORD=PASSWORD,
        MLFLOW_TRACKING_URI=f"http://127.0.0.1:{port}",
    )  # fmt: skip


def _script(env: dict[str, str], action: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(SERVER_SCRIPT), action], env=env, capture_output=True,
                          text=True, timeout=180)  # fmt: skip


def _server_pids(state: Path) -> list[int]:
    files = [state / "mlflow.pid", state / "postgres" / "postmaster.pid"]
    return [int(path.read_text().split()[0]) for path in files if path.is_file()]


@pytest.mark.parametrize(
    ("password", "said"),
    [("eleven-char", "the server's admin password must have at least 12 characters (MLflow's "
                     "rule), it has 11"),
     ("password1234", "password1234, the default of older MLflow versions")],
)  # fmt: skip
def test_up_refuses_a_password_mlflows_server_would_refuse_before_starting_anything(
    password, said, tmp_path
):
    env = dict(_server_env(tmp_path / "state", free_port()), MLFLOW_TRACKING_PASSWORD=password)
    done = _script(env, "up")
    assert done.returncode != 0
    assert f"tracking-server: MLFLOW_TRACKING_PASSWORD: {said}" in done.stderr, done.stderr
    assert not (tmp_path / "state").exists()  # no database initialised, no server started


@pytest.fixture(scope="module")
def tracking_server():
    if not list(Path("/usr/lib/postgresql").glob("*/bin/pg_ctl")) and not shutil.which("pg_ctl"):
        pytest.skip("PostgreSQL is not installed here: apt-get install postgresql "
                    "(scripts/system-packages.txt)")  # fmt: skip
    # Under /tmp, searchable by the unprivileged user that owns the database (pytest's own
    # temporary directories are private to root).
    state = Path(tempfile.mkdtemp(prefix="svae-server-"))
    state.chmod(0o755)
    env = _server_env(state, free_port())
    pids: set[int] = set()
    try:
        up = _script(env, "up")
        pids |= set(_server_pids(state))
        assert up.returncode == 0, up.stdout + up.stderr
        yield {"env": env, "state": state, "uri": env["MLFLOW_TRACKING_URI"], "pids": pids}
    finally:
        pids |= set(_server_pids(state))
        _script(env, "down")
        still = [pid for pid in pids if pid_running(pid)]
        for pid in still:
            os.kill(pid, signal.SIGKILL)
        shutil.rmtree(state, ignore_errors=True)
        assert not still, f"tracking-server.sh down left PIDs {still} running"


def _status(uri: str, path: str, auth: tuple[str, str] | None = None) -> int:
    request = urllib.request.Request(uri + path)
    if auth:
        token = base64.b64encode(f"{auth[0]}:{auth[1]}".encode()).decode()
        request.add_header("Authorization", f"Basic {token}")
    try:
        with urllib.request.urlopen(request, timeout=30) as response:
            return response.status
    except urllib.error.HTTPError as error:
        return error.code


def _server_sweep(dataset: Path, sweep_dir: Path, *overrides: str) -> list[str]:
    """A multirun logging to the server: no artifact_location, so artefacts go through its proxy."""
    return [
        sys.executable, "-m", "svae_lab.train", "-m", f"data.path={dataset}",
        "trainer.max_epochs=1", "trainer.limit_train_batches=2",
        "trainer.enable_progress_bar=false", f"hydra.sweep.dir={sweep_dir}", *overrides,
    ]  # fmt: skip


def _children(client: MlflowClient, sweep_id: str) -> list:
    experiment = client.get_experiment_by_name("svae_lab")
    (parent,) = client.search_runs(
        [experiment.experiment_id],
        filter_string=f"tags.`svae_lab.sweep_id` = '{sweep_id}' and tags.`svae_lab.role` = 'sweep'",
    )
    return client.search_runs(
        [experiment.experiment_id],
        filter_string=f"tags.mlflow.parentRunId = '{parent.info.run_id}'",
    )


@pytest.mark.integration
def test_the_server_refuses_anonymous_requests_and_an_authenticated_sweep_logs(
    tracking_server, tiny_dataset, tmp_path
):
    uri, env = tracking_server["uri"], tracking_server["env"]
    search = "/api/2.0/mlflow/experiments/search?max_results=10"
    assert _status(uri, "/health") == 200
    assert _status(uri, search) == 401
    assert _status(uri, search, (USER, "not-the-password")) == 401
    assert _status(uri, search, (USER, PASSWORD)) == 200
    # the server caches checked credentials (SERVER_AUTH_CACHE_S): a wrong password still fails
    assert _status(uri, search, (USER, PASSWORD + "x")) == 401
    # mlp: its artefacts are the figures every method writes, without the generative ones
    done = subprocess.run(
        _server_sweep(tiny_dataset, tmp_path / "auth", "model=mlp", "seed=0,1",
                      "hydra.launcher.n_jobs=2", "sweep_key=server_auth"),
        env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    client = MlflowClient(uri)  # credentials from the environment (set here by the fixture)
    with pytest.MonkeyPatch.context() as patch:
        for key in ("MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD"):
            patch.setenv(key, env[key])
        runs = _children(client, "server_auth")
        assert sorted(run.info.run_name for run in runs) == ["mlp-seed0", "mlp-seed1"]
        for run in runs:
            assert run.info.status == "FINISHED" and "test/kappa" in run.data.metrics
            assert run.info.artifact_uri.startswith("mlflow-artifacts:")
            names = {entry.path for entry in client.list_artifacts(run.info.run_id)}
            assert {"confusion.json", "config.yaml", "timeline.png"} <= names
            # the proxy keeps them under the server's directory of the project
            stored = list(tracking_server["state"].glob(f"artifacts/**/{run.info.run_id}"))
            assert stored and (stored[0] / "artifacts" / "confusion.json").is_file()


# One client of the load test: a run with 100 params, 4 curves of 50 steps and 3 artefacts,
# logged in batches as a job logs them, then FINISHED; it starts when `go` appears. (Few
# requests: the basic-auth app checks the password hash at every request, which costs CPU.)
LOAD_CLIENT = """
import sys, time
from pathlib import Path
from mlflow.entities import Metric, Param
from mlflow.tracking import MlflowClient
index, go, out = int(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
client = MlflowClient()
experiment = client.get_experiment_by_name("load")
while not go.exists():
    time.sleep(0.05)
run = client.create_run(experiment.experiment_id, run_name=f"client{index}").info.run_id
client.log_batch(run, params=[Param(f"p{i:03d}", f"{index}-{i}") for i in range(100)])
for start in (0, 25):
    metrics = [Metric(f"m{k}", index * 1000 + k * 100 + step, 0, step)
               for k in range(4) for step in range(start, start + 25)]
    client.log_batch(run, metrics=metrics)
for k in range(3):
    (out / f"a{k}.bin").write_bytes(bytes([index, k]) * 10000)
client.log_artifacts(run, str(out), artifact_path="files")
client.set_terminated(run, "FINISHED")
print(run)
"""


@pytest.mark.integration
def test_eight_clients_logging_at_once_lose_nothing(tracking_server, tmp_path):
    env = tracking_server["env"]
    with pytest.MonkeyPatch.context() as patch:
        for key in ("MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD"):
            patch.setenv(key, env[key])
        client = MlflowClient(tracking_server["uri"])
        client.create_experiment("load")
        go = tmp_path / "go"
        clients = []
        with killed_at_exit(clients):  # also the ones started if a later start fails
            for index in range(8):
                out = tmp_path / str(index)
                out.mkdir()
                clients.append(subprocess.Popen(
                    [sys.executable, "-c", LOAD_CLIENT, str(index), str(go), str(out)],
                    env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                ))  # fmt: skip
            time.sleep(2)
            go.touch()
            results = [process.communicate(timeout=300) for process in clients]
        assert all(process.returncode == 0 for process in clients), [r[1][-1500:] for r in results]
        run_ids = [out.strip().splitlines()[-1] for out, _ in results]  # after MLflow's notes
        assert len(set(run_ids)) == 8
        for index, run_id in enumerate(run_ids):
            run = client.get_run(run_id)
            assert run.info.status == "FINISHED"
            assert run.data.params == {f"p{i:03d}": f"{index}-{i}" for i in range(100)}
            for k in range(4):
                history = client.get_metric_history(run_id, f"m{k}")
                assert sorted((m.step, m.value) for m in history) == [
                    (step, index * 1000 + k * 100 + step) for step in range(50)
                ]
            files = client.list_artifacts(run_id, "files")
            assert sorted(entry.path for entry in files) == [f"files/a{k}.bin" for k in range(3)]
            local = Path(client.download_artifacts(run_id, "files", str(tmp_path / f"d{index}")))
            for k in range(3):
                assert (local / f"a{k}.bin").read_bytes() == bytes([index, k]) * 10000


@pytest.mark.integration
def test_a_server_restart_during_a_sweep_leaves_no_false_finished_run_and_a_restart_completes_it(
    tracking_server, tiny_dataset, tmp_path
):
    from svae_lab.report.runs import group_runs, load_sweep, sweep_class_names

    env, state = tracking_server["env"], tracking_server["state"]
    overrides = [
        "model=mlp", "seed=0,1,2,3", "trainer.max_epochs=2", "hydra.launcher.n_jobs=2",
        "tracking.log_artifacts=false", "sweep_key=fault", "skip_finished=true",
    ]  # fmt: skip
    sweep = _server_sweep(tiny_dataset, tmp_path / "s", *overrides)
    # Without the client's retries (minutes by default) the outage is felt at once.
    no_retry = dict(env, MLFLOW_HTTP_REQUEST_MAX_RETRIES="0", MLFLOW_HTTP_REQUEST_TIMEOUT="20")
    first = subprocess.Popen(sweep, env=no_retry, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)  # fmt: skip
    try:
        lines = []
        for line in first.stdout:  # stop the server once the first run has finished
            lines.append(line)
            if "mlp seed=" in line and ": kappa" in line:
                break
        down = _script(env, "down")
        assert down.returncode == 0, down.stderr
        lines += first.stdout.readlines()  # every job still to talk to the server fails
        first.wait(timeout=600)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode != 0, "".join(lines)[-3000:]
    up = _script(env, "up")
    tracking_server["pids"].update(_server_pids(state))
    assert up.returncode == 0, up.stdout + up.stderr

    with pytest.MonkeyPatch.context() as patch:
        for key in ("MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD"):
            patch.setenv(key, env[key])
        client = MlflowClient(tracking_server["uri"])
        runs = _children(client, "fault")
        finished = [run for run in runs if run.info.status == "FINISHED"]
        assert 1 <= len(finished) < 4, [(r.info.run_name, r.info.status) for r in runs]
        # FINISHED means complete; a run cut off (even after its test metrics) is not FINISHED
        for run in finished:
            assert {"test/kappa", "test/avg_acc"} <= set(run.data.metrics), run.info.run_name
        # the report counts only the complete runs
        loaded = load_sweep(client, "svae_lab", "fault")
        (row,) = group_runs(loaded.runs, "method", sweep_class_names(loaded.runs))
        assert len(row.counted) == len(finished)

        again = subprocess.run(
            _server_sweep(tiny_dataset, tmp_path / "s2", *overrides),
            env=env, capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        assert again.returncode == 0, again.stdout[-2000:] + again.stderr[-3000:]
        assert again.stdout.count("already finished") == len(finished)
        runs = _children(client, "fault")
        complete = {r.info.run_name for r in runs if r.info.status == "FINISHED"}
        assert complete == {f"mlp-seed{seed}" for seed in range(4)}
        assert all("test/kappa" in r.data.metrics for r in runs if r.info.status == "FINISHED")
        loaded = load_sweep(client, "svae_lab", "fault")
        (row,) = group_runs(loaded.runs, "method", sweep_class_names(loaded.runs))
        assert len(row.counted) == 4
