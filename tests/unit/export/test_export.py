"""Export of trained runs: all five methods, parity under ONNX Runtime, MLflow Model + registry."""

import errno
import json
import os
import re

import pytest
from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient

from svae_lab.core.paths import CONF_DIR
from svae_lab.core.robot import load_robot
from svae_lab.deploy import Detector
from svae_lab.export.__main__ import ExportError, export_run, main
from svae_lab.export.parity import verify_parity
from svae_lab.train import train

METHODS = sorted(path.stem for path in (CONF_DIR / "model").glob("*.yaml"))
SMALL = {  # svae_uni at full size is 35 M weights; parity does not depend on the sizes
    "svae_uni": ["model.latent_dim=8", "model.encoder_hidden=[64,32]",
                 "model.decoder_hidden=[32,64]"],
}  # fmt: skip
# (name, method, overrides): every method, the SVAE on the authors' x_l reading, and an SVAE
# with temperature scaling, whose bundle must give the calibrated probabilities
CASES = [(method, method, SMALL.get(method, [])) for method in METHODS] + [
    ("svae_authors_flags", "svae", ["data.sector_features=authors_flags"]),
    ("svae_temperature", "svae", ["model.calibrate=temperature", "data.val_fraction=0.2"]),
]


@pytest.fixture(scope="module")
def trained(tiny_dataset, tmp_path_factory, new_store):
    """One short run of each case in a store of this module, without the figures (export reads
    none of them; tests/unit/training/test_train.py checks that a run writes them)."""
    root = tmp_path_factory.mktemp("export_store")
    uri = new_store(root / "mlflow.db")
    runs = {}
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MLFLOW_TRACKING_URI", uri)
        for name, method, extra in CASES:
            overrides = [
                f"data.path={tiny_dataset}", f"tracking.artifact_location={(root / 'a').as_uri()}",
                "trainer.max_epochs=1", "trainer.limit_train_batches=2",
                "trainer.limit_val_batches=1", "trainer.enable_progress_bar=false",
                "tracking.log_figures=false", f"model={method}", "seed=1", *extra,
            ]  # fmt: skip
            with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
                metrics = train(compose("train", overrides=overrides))
            client = MlflowClient(uri)
            run = client.search_runs(
                [client.get_experiment_by_name("svae_lab").experiment_id],
                order_by=["attributes.start_time DESC"], max_results=1,
            )[0]  # fmt: skip
            runs[name] = {"run_id": run.info.run_id, "metrics": metrics, "method": method}
    return {"uri": uri, "root": root, "runs": runs, "dataset": tiny_dataset}


@pytest.mark.parametrize("case", [name for name, _, _ in CASES])
def test_every_method_exports_with_parity(trained, case, tmp_path):
    client = MlflowClient(trained["uri"])
    run_id, method = trained["runs"][case]["run_id"], trained["runs"][case]["method"]
    spec = export_run(client, run_id, tmp_path / method)
    robot = load_robot("terrasentia")
    assert spec.method == method and spec.source.run_id == run_id
    assert spec.generative == (method in {"svae", "svae_uni", "vae_mlp"})
    assert spec.decision.max_gap_s == pytest.approx(3 / robot.system_rate_hz)
    assert spec.source.dataset_fingerprint and spec.source.git_commit
    assert spec.sector_features == ("authors_flags" if "flags" in case else "mean")
    fitted = trained["runs"][case]["metrics"].get("test/calibrated/temperature")
    if case == "svae_temperature":
        assert spec.calibration.method == "temperature"
        assert spec.calibration.temperature == pytest.approx(fitted, rel=1e-12)
        assert abs(fitted - 1.0) > 0.05  # far enough from 1 that an unscaled graph fails parity
    else:
        assert (spec.calibration.method, spec.calibration.temperature) == ("none", 1.0)

    # The platform's own test predictions (the run's network on its data module's test split)
    # against the bundle under ONNX Runtime on the raw test runs (ranges in metres, +inf and all).
    parity = verify_parity(client, run_id, tmp_path / method)
    assert parity["temperature"] == spec.calibration.temperature
    assert parity["n_steps"] > 100
    assert parity["argmax_agreement"] == 1.0  # 100 % of test steps
    assert parity["max_abs_diff"] <= 1e-5
    # and so the bundle's kappa is the one the run logged as test/kappa
    logged = trained["runs"][case]["metrics"]["test/kappa"]
    assert parity["kappa"] == pytest.approx(logged, abs=1e-6)
    assert parity["logged_kappa"] == pytest.approx(parity["kappa"], abs=1e-6)


def test_a_run_without_figures_logs_its_data_and_model_but_no_png(trained):
    client = MlflowClient(trained["uri"])

    def names(run_id, path=None):
        found = set()
        for entry in client.list_artifacts(run_id, path):
            found |= names(run_id, entry.path) if entry.is_dir else {entry.path}
        return found

    for case, run in trained["runs"].items():
        logged = names(run["run_id"])
        assert {"confusion.json", "timeline.npz", "model/network.pt"} <= logged, case
        assert not [name for name in logged if name.endswith(".png")], case


def test_export_errors(trained, tmp_path):
    client = MlflowClient(trained["uri"])
    with pytest.raises(ExportError, match="no run 'nope'"):
        export_run(client, "nope", tmp_path / "x")
    run_id = trained["runs"]["mlp"]["run_id"]
    store = trained["root"] / "a"
    (weights,) = store.glob(f"**/{run_id}/artifacts/model/network.pt")
    moved = weights.with_name("moved.pt")
    weights.rename(moved)
    try:
        with pytest.raises(ExportError, match=r"model/network.pt are missing"):
            export_run(client, run_id, tmp_path / "y")
    finally:
        moved.rename(weights)


@pytest.mark.parametrize(
    ("make", "why"),
    [
        (lambda out, store: (out.write_text("x"), out)[1], r"out: exists and is not a folder"),
        (
            lambda out, store: (out.mkdir(), (out / "notes.txt").write_text("mine"), out)[2],
            r"out: not empty and not a detector bundle \(no detector.json\)",
        ),
        (lambda out, store: store / "artifacts" / "out", r"lies inside the input .*/artifacts"),
        (lambda out, store: store, r"store: holds the input .*/store/mlflow.db; replacing"),
    ],
    ids=["a file", "a folder that is not a bundle", "inside the store", "the store's folder"],
)
def test_an_out_that_is_not_for_a_bundle_is_refused_before_the_run_is_read(
    new_store, tmp_path, capsys, make, why
):
    """Not into a non-empty folder that is not a bundle, and not a `FileExistsError` traceback
    for an existing file."""
    store = tmp_path / "store"
    uri = new_store(store / "mlflow.db")
    (store / "artifacts").mkdir()
    out = make(tmp_path / "out", store)
    before = sorted(str(path) for path in tmp_path.rglob("*"))
    code = main(["no_such_run", "--out", str(out), "--tracking-uri", uri, "--no-log"])
    error = capsys.readouterr().err
    assert code == 2
    assert len(error.splitlines()) == 1 and error.startswith(f"svae_lab.export: {out}: ")
    assert re.search(why, error), error
    assert sorted(str(path) for path in tmp_path.rglob("*")) == before


def test_a_full_disk_is_one_line_and_the_bundle_there_stays(trained, tmp_path, capsys, monkeypatch):
    """A full disk is simulated: the graph's write, `onnx.save`, raises OSError(ENOSPC)."""
    import svae_lab.export.bundle_writer as writer

    run_id, out = trained["runs"]["mlp"]["run_id"], tmp_path / "bundle"
    arguments = [run_id, "--out", str(out), "--tracking-uri", trained["uri"], "--no-log"]
    assert main(arguments) == 0
    before = {path.name: path.read_bytes() for path in out.iterdir()}
    capsys.readouterr()

    def disk_full(model, path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(writer.onnx, "save", disk_full)
    assert main(arguments) == 1
    assert capsys.readouterr().err == (
        f"svae_lab.export: {out}: could not write a detector bundle: No space left on device; "
        "what was there before is unchanged\n"
    )
    assert {path.name: path.read_bytes() for path in out.iterdir()} == before
    assert sorted(path.name for path in tmp_path.iterdir()) == ["bundle"]


@pytest.mark.slow
def test_sweep_median_run_is_logged_and_registered(tiny_sweep, tmp_path, capsys):
    client = MlflowClient(tiny_sweep["uri"])
    experiment = client.get_experiment_by_name("svae_lab")
    (parent,) = client.search_runs([experiment.experiment_id], "tags.`svae_lab.role` = 'sweep'")
    sweep_id = parent.data.tags["svae_lab.sweep_id"]
    out = tmp_path / "bundle"
    code = main([
        "--sweep", sweep_id, "--method", "svae", "--out", str(out),
        "--tracking-uri", tiny_sweep["uri"], "--hold-s", "0.4", "--debounce", "2", "3",
    ])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    spec = json.loads((out / "detector.json").read_text())
    children = client.search_runs(
        [experiment.experiment_id], f"tags.`mlflow.parentRunId` = '{parent.info.run_id}'"
    )
    kappas = sorted((run.data.metrics["test/kappa"], run.data.tags["seed"], run.info.run_id)
                    for run in children)  # fmt: skip
    assert spec["source"]["run_id"] == kappas[0][2]  # lower median of two seeds
    decision = spec["decision"]
    assert (decision["hold_s"], decision["debounce_k"], decision["debounce_n"]) == (0.4, 2, 3)
    assert decision["max_gap_s"] == pytest.approx(0.6)  # 3 system periods at 5 Hz

    run_id = spec["source"]["run_id"]
    versions = client.search_model_versions("name = 'terrasentia'")
    assert [v.run_id for v in versions] == [run_id]
    version = versions[0]
    assert version.tags["method"] == "svae" and version.tags["run_id"] == run_id
    # MLflow 3's UI lists a run's models (its Models column, the run's Logged models) from the
    # logged-models API: the registered version must be a logged model of the run.
    logged = client.search_logged_models(
        [experiment.experiment_id], filter_string=f"source_run_id = '{run_id}'"
    )
    assert [(m.name, m.status.name) for m in logged] == [("detector", "READY")]
    assert version.source == f"models:/{logged[0].model_id}"  # the version is that model
    artifacts = {entry.path for entry in client.list_artifacts(run_id, "detector")}
    assert "detector/MLmodel" in artifacts
    mlmodel = (tmp_path / "mlmodel").resolve()
    local = client.download_artifacts(run_id, "detector/MLmodel", str(mlmodel.parent))
    text = open(local).read()
    assert "onnx:" in text and "signature:" in text and '"name": "ranges"' in text
    bundle = client.download_artifacts(run_id, "bundle", str(tmp_path / "downloaded"))
    assert Detector(bundle).spec.source.run_id == run_id
