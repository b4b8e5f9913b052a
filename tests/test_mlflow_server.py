"""A real `mlflow server` on a free loopback port over a store made by a tiny sweep."""

import json
import socket
import subprocess
import sys
import time
import urllib.request

import pytest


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
