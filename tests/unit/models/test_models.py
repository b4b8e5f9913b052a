"""Every method in conf/model/ trains under a real Trainer on tiny synthetic data and reports the
metrics of docs/architecture.md#tracking; plus the behaviours particular to some methods, asserted
on values."""

import json
from collections.abc import Callable
from pathlib import Path

import lightning
import numpy as np
import pytest
import torch
from hydra.errors import InstantiationException
from lightning import Callback, Trainer
from omegaconf import OmegaConf
from sklearn.compose import ColumnTransformer
from sklearn.decomposition import PCA
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import make_pipeline
from torch.utils.data import DataLoader

from svae_lab.core.paths import CONF_DIR
from svae_lab.models.base import FailureIdentifier
from svae_lab.models.networks import build_network, load_network, network_spec
from svae_lab.models.pca_mlr.lightning_model import PCAMLR
from svae_lab.models.task import TaskSpec
from svae_lab.training.builders import build_model, quiet_lightning

MODEL_CONFIGS = sorted((CONF_DIR / "model").glob("*.yaml"))
CLASS_NAMES = ["normal", "row_collision", "obstacle"]
N_BEAMS, N_LOW_DIM, BATCH_SIZE, N_BATCHES = 64, 6, 32, 4
TASK = TaskSpec(N_BEAMS, N_LOW_DIM, CLASS_NAMES, 1.8, BATCH_SIZE * N_BATCHES, N_BATCHES)


def synthetic_batches(seed: int) -> list[dict[str, torch.Tensor]]:
    """Dict batches: scans in [0, 1] with a dip in class-dependent beams, shifted x_l."""
    generator = torch.Generator().manual_seed(seed)
    batches = []
    for _ in range(N_BATCHES):
        y = torch.randint(0, len(CLASS_NAMES), (BATCH_SIZE,), generator=generator)
        x_h = 0.8 + 0.1 * torch.rand(BATCH_SIZE, N_BEAMS, generator=generator)
        for c in range(1, len(CLASS_NAMES)):
            x_h[y == c, 10 * c : 10 * c + 8] -= 0.5
        x_l = torch.randn(BATCH_SIZE, N_LOW_DIM, generator=generator) + y[:, None].float()
        batches.append({"x_h": x_h.clamp(0.0, 1.0), "x_l": x_l, "y": y})
    return batches


def loader(batches: list[dict[str, torch.Tensor]]) -> DataLoader:
    return DataLoader(batches, batch_size=None)


def build(config: Path, **overrides) -> FailureIdentifier:
    """The model as the training code builds it (`svae_lab.training.builders.build_model`)."""
    cfg = OmegaConf.create({"model": OmegaConf.load(config)})
    cfg.model.merge_with(overrides)
    return build_model(cfg, TASK)


def trainer(model: FailureIdentifier, callbacks: list[Callback] | None = None) -> Trainer:
    return Trainer(
        accelerator="cpu",
        max_epochs=model.planned_epochs(1),
        limit_train_batches=2,
        limit_val_batches=1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        callbacks=callbacks,
    )


def fit_and_test(config: Path, seed: int = 0, **overrides) -> tuple[FailureIdentifier, dict]:
    lightning.seed_everything(seed, verbose=False)
    model = build(config, **overrides)
    run = trainer(model)
    run.fit(model, loader(synthetic_batches(1)), loader(synthetic_batches(2)))
    metrics = {name: value.item() for name, value in run.callback_metrics.items()}
    run.test(model, loader(synthetic_batches(3)), verbose=False)
    return model, metrics | {name: value.item() for name, value in run.callback_metrics.items()}


@pytest.fixture(scope="module", params=MODEL_CONFIGS, ids=lambda path: path.stem)
def trained(request: pytest.FixtureRequest) -> tuple[FailureIdentifier, dict]:
    quiet_lightning()  # set up before conftest's per-test filters: the module scope comes first
    return fit_and_test(request.param)


def test_every_method_reports_the_design_metrics(trained: tuple[FailureIdentifier, dict]) -> None:
    model, metrics = trained
    expected = {"train/loss", "val/loss", "val/kappa", "val/avg_acc", "test/kappa", "test/avg_acc"}
    expected |= {f"test/acc/{name}" for name in CLASS_NAMES}
    if model.is_generative:
        expected |= {"test/recon_mae_m", "val/recon", "val/kl", "val/ce"}
    assert expected <= metrics.keys()
    assert all(np.isfinite(value) for value in metrics.values())
    recalls = [metrics[f"test/acc/{name}"] for name in CLASS_NAMES]
    assert metrics["test/avg_acc"] == pytest.approx(np.mean(recalls))
    assert model.test_confusion.shape == (len(CLASS_NAMES), len(CLASS_NAMES))
    assert model.test_confusion.sum() == BATCH_SIZE * N_BATCHES


def test_inference_api(trained: tuple[FailureIdentifier, dict]) -> None:
    model, metrics = trained
    batch = synthetic_batches(3)[0]
    proba = model.predict_proba(batch["x_h"], batch["x_l"])
    assert proba.shape == (BATCH_SIZE, len(CLASS_NAMES))
    assert torch.allclose(proba.sum(dim=1), torch.ones(BATCH_SIZE))
    if not model.is_generative:
        return
    mu, log_var = model.encode(batch["x_h"], batch["x_l"])
    assert mu.shape == log_var.shape == (BATCH_SIZE, model.latent_dim)
    x_h_hat = model.reconstruct(batch["x_h"], batch["x_l"])
    assert x_h_hat.shape == (BATCH_SIZE, N_BEAMS)
    assert torch.equal(x_h_hat, model.decode(mu).detach())
    assert 0.0 <= x_h_hat.min() and x_h_hat.max() <= 1.0
    # recon_mae_m is in metres: the mean absolute error of x_h times the clip distance.
    test_batches = synthetic_batches(3)
    errors = [(model.reconstruct(b["x_h"], b["x_l"]) - b["x_h"]).abs().mean() for b in test_batches]
    mae_m = torch.stack(errors).mean().item() * TASK.clip_m
    assert metrics["test/recon_mae_m"] == pytest.approx(mae_m, rel=1e-5)


def test_same_seed_gives_same_weights_and_metrics(
    trained: tuple[FailureIdentifier, dict], request: pytest.FixtureRequest
) -> None:
    model_a, metrics_a = trained
    model_b, metrics_b = fit_and_test(request.node.callspec.params["trained"], seed=0)
    for (name, a), b in zip(model_a.state_dict().items(), model_b.state_dict().values()):
        assert torch.equal(a, b), name
    assert metrics_a == metrics_b


@pytest.mark.parametrize(
    ("method", "overrides", "key"),
    [
        ("svae", {"latent_dim": -1}, "model.latent_dim must be a positive integer, got -1"),
        ("svae", {"encoder_hidden": []}, "model.encoder_hidden"),
        ("svae_uni", {"decoder_hidden": [1024, -5]}, r"model.decoder_hidden\[1\]"),
        ("vae_mlp", {"classifier_epochs": 0}, "model.classifier_epochs"),
        ("mlp", {"hidden": [512, 0]}, r"model.hidden\[1\]"),
        ("pca_mlr", {"n_components": N_BEAMS + 1}, "model.n_components"),
    ],
)
def test_bad_hyperparameters_name_the_config_key(method: str, overrides: dict, key: str) -> None:
    config = next(path for path in MODEL_CONFIGS if path.stem == method)
    with pytest.raises(InstantiationException, match=key):
        build(config, **overrides)


def test_hyperparameters_are_constructor_args() -> None:
    config = next(path for path in MODEL_CONFIGS if path.stem == "svae")
    model = build(config, latent_dim=8, encoder_hidden=[256, 32])
    mu, _ = model.encode(torch.rand(5, N_BEAMS), torch.randn(5, N_LOW_DIM))
    assert mu.shape == (5, 8)
    assert model.network.encoder.trunk[0][0].out_features == 256


class WeightSnapshots(Callback):
    """Copies of the weights and the logged stage at the start and end of every epoch."""

    def __init__(self) -> None:
        self.starts: list[dict] = []
        self.ends: list[dict] = []
        self.stages: list[float] = []

    @staticmethod
    def copy(model: FailureIdentifier) -> dict[str, torch.Tensor]:
        return {name: value.clone() for name, value in model.state_dict().items()}

    def on_train_epoch_start(self, trainer: Trainer, model: FailureIdentifier) -> None:
        self.starts.append(self.copy(model))

    def on_train_epoch_end(self, trainer: Trainer, model: FailureIdentifier) -> None:
        self.ends.append(self.copy(model))
        self.stages.append(trainer.callback_metrics["train/stage"].item())


def changed(before: dict, after: dict, prefix: str) -> bool:
    return any(not torch.equal(before[k], after[k]) for k in before if k.startswith(prefix))


def test_vae_mlp_trains_the_vae_then_only_the_classifier() -> None:
    config = next(path for path in MODEL_CONFIGS if path.stem == "vae_mlp")
    lightning.seed_everything(0, verbose=False)
    model = build(config, vae_epochs=2, classifier_epochs=1)
    assert model.planned_epochs(10) == 3
    snapshots = WeightSnapshots()
    run = trainer(model, callbacks=[snapshots])
    assert run.max_epochs == 3
    run.fit(model, loader(synthetic_batches(1)), loader(synthetic_batches(2)))
    assert snapshots.stages == [1.0, 1.0, 2.0]
    for epoch in (0, 1):
        start, end = snapshots.starts[epoch], snapshots.ends[epoch]
        assert changed(start, end, "network.encoder.") and changed(start, end, "network.decoder.")
        assert not changed(start, end, "network.classifier.")
    start, end = snapshots.starts[2], snapshots.ends[2]
    assert not changed(start, end, "network.encoder.")
    assert not changed(start, end, "network.decoder.")
    assert changed(start, end, "network.classifier.")


def test_vae_mlp_stage_lengths_default_to_the_budget() -> None:
    config = next(path for path in MODEL_CONFIGS if path.stem == "vae_mlp")
    assert build(config).planned_epochs(5) == 10


def sklearn_pipeline(n_components: int) -> Callable:
    pca_of_x_h = ColumnTransformer(
        [
            ("pca", PCA(n_components, svd_solver="full"), slice(0, N_BEAMS)),
            ("x_l", "passthrough", slice(N_BEAMS, N_BEAMS + N_LOW_DIM)),
        ]
    )
    return make_pipeline(pca_of_x_h, LogisticRegression(max_iter=2000))


def stacked(batches: list[dict[str, torch.Tensor]]) -> tuple[np.ndarray, np.ndarray]:
    x = torch.cat([torch.cat([b["x_h"], b["x_l"]], dim=1) for b in batches]).double().numpy()
    return x, torch.cat([b["y"] for b in batches]).numpy()


def test_pca_mlr_matches_the_scikit_learn_pipeline() -> None:
    config = next(path for path in MODEL_CONFIGS if path.stem == "pca_mlr")
    model = build(config, n_components=10)
    assert isinstance(model, PCAMLR) and model.planned_epochs(50) == 1
    train_batches, test_batches = synthetic_batches(1), synthetic_batches(3)
    run = Trainer(
        accelerator="cpu",
        max_epochs=1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    run.fit(model, loader(train_batches), loader(synthetic_batches(2)))
    retained = run.callback_metrics["train/pca_variance_retained"].item()

    pipeline = sklearn_pipeline(10).fit(*stacked(train_batches))
    x_test, _ = stacked(test_batches)
    pca = pipeline[0].named_transformers_["pca"]
    assert retained == pytest.approx(pca.explained_variance_ratio_.sum(), rel=1e-6)
    x_h, x_l = torch.from_numpy(x_test).float().split([N_BEAMS, N_LOW_DIM], dim=1)
    proba = model.predict_proba(x_h, x_l).numpy()
    np.testing.assert_allclose(proba, pipeline.predict_proba(x_test), atol=1e-4)
    np.testing.assert_array_equal(proba.argmax(axis=1), pipeline.predict(x_test))

    # The fitted weights are buffers: a state dict rebuilds the same classifier.
    restored = build(config, n_components=10)
    restored.load_state_dict(model.state_dict())
    assert torch.equal(restored.predict_proba(x_h, x_l), model.predict_proba(x_h, x_l))


def test_the_network_alone_rebuilds_from_its_sizes_and_state_dict(
    trained: tuple[FailureIdentifier, dict], tmp_path: Path
) -> None:
    """What is deployed: JSON of the sizes and a `state_dict` of tensors, loaded without pickle."""
    model, _ = trained
    spec = json.loads(json.dumps(network_spec(model.network)))  # through JSON and back
    torch.save(model.network.state_dict(), tmp_path / "network.pt")
    state_dict = torch.load(tmp_path / "network.pt", weights_only=True)
    network = load_network(spec, state_dict)
    assert type(network) is type(model.network)
    assert not isinstance(network, lightning.LightningModule)
    batch = synthetic_batches(3)[0]
    with torch.no_grad():
        expected = model.eval()(batch["x_h"], batch["x_l"])
        assert torch.equal(network(batch["x_h"], batch["x_l"]), expected)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ({"network": "resnet", "sizes": {}}, "unknown kind 'resnet'"),
        ({"network": "svae", "sizes": {"n_beams": 8}}, "sizes: .*n_low_dim"),
        ({"network": "mlp", "sizes": {"n_beams": 8, "n_low_dim": 2, "n_classes": 3, "hidden": []}},
         "model.hidden"),
    ],
)  # fmt: skip
def test_a_bad_network_spec_names_the_field(spec: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        load_network(spec, {})


def test_weights_of_other_sizes_are_refused_naming_the_tensor() -> None:
    sizes = {"n_beams": 8, "n_low_dim": 2, "n_classes": 3}
    small = build_network({"network": "mlp", "sizes": {**sizes, "hidden": [4]}})
    with pytest.raises(ValueError, match=r"(?s)model.json: the weights do not fit.*classifier\.0"):
        load_network(
            {"network": "mlp", "sizes": {**sizes, "hidden": [5]}}, small.state_dict(), "model.json"
        )
