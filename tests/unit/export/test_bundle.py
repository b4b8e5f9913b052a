"""Bundles: what a Detector loads, what it refuses and why."""

import errno
import hashlib
import json
import os
import pickle
import shutil

import numpy as np
import onnx
import pytest
import torch

from bundle_factory import make_toy_bundle, toy_graph
from svae_lab.core.outputs import OutputError, WriteError
from svae_lab.core.robot import load_robot
from svae_lab.deploy import Detector
from svae_lab.deploy.bundle import BundleError, file_sha256, read_spec
from svae_lab.deploy.decision import DecisionSettings
from svae_lab.deploy.detector import ScanError
from svae_lab.deploy.spec import METADATA_KEY, Source
from svae_lab.export.bundle_writer import write_bundle
from svae_lab.export.graph import DetectorGraph

ROBOT = load_robot("terrasentia")


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    root = tmp_path_factory.mktemp("bundles")
    graph = make_toy_bundle(root / "toy", ROBOT, seed=0)
    make_toy_bundle(root / "other", ROBOT, seed=1, mean=0.3)
    return {"root": root, "graph": graph}


@pytest.fixture()
def bundle(toy, tmp_path):
    """A fresh copy of the toy bundle that a test may edit."""
    return shutil.copytree(toy["root"] / "toy", tmp_path / "toy")


def scan(seed=0):
    rng = np.random.default_rng(seed)
    ranges = rng.uniform(0.1, 3.0, ROBOT.n_beams).astype(np.float32)
    ranges[rng.random(ROBOT.n_beams) < 0.05] = np.inf
    return ranges


def edit(bundle, change):
    path = bundle / "detector.json"
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def test_step_matches_the_torch_graph(toy):
    detector = Detector(toy["root"] / "toy", robot="terrasentia")
    ranges = scan()
    out = detector.step(ranges, 0.3, 0.31)
    with torch.no_grad():
        probs, mu, log_var = toy["graph"](
            torch.from_numpy(ranges)[None], torch.tensor([[0.3, 0.31]])
        )
    np.testing.assert_allclose(out.probs, probs[0].numpy(), atol=1e-6)
    np.testing.assert_allclose(out.mu, mu[0].numpy(), atol=1e-5)
    np.testing.assert_allclose(out.log_var, log_var[0].numpy(), atol=1e-5)
    assert out.raw_class == int(probs.argmax()) and out.decision == out.raw_class
    assert not out.held and out.probs.sum() == pytest.approx(1.0, abs=1e-6)


def test_every_form_of_a_scan_gives_the_same_answer(toy):
    """`step`'s shortcut for a float (H,) array agrees with the general input checks."""
    detector = Detector(toy["root"] / "toy")
    ranges = scan()
    expected = detector.step(ranges, 0.3, 0.31).probs
    batch = detector.predict_proba(ranges[None], np.array([[0.3, 0.31]]))["probs"][0]
    np.testing.assert_allclose(expected, batch, rtol=1e-5, atol=1e-7)
    forms = [ranges.astype(np.float64), ranges.tolist(), ranges[None], ranges[::-1][::-1]]
    for form in forms:
        np.testing.assert_array_equal(detector.step(form, 0.3, 0.31).probs, expected)
    signed = ranges.copy()
    signed[4] = 0.0
    zero = detector.step(signed, 0.3, 0.31).probs
    signed[4] = -0.0  # a float's sign bit alone does not make a range negative
    np.testing.assert_array_equal(detector.step(signed, 0.3, 0.31).probs, zero)
    for bad, message in [(-np.nan, "NaN range"), (-1e-30, "negative range")]:
        signed[4] = bad
        with pytest.raises(ScanError, match=f"beam 4: {message}"):
            detector.step(signed, 0.3, 0.31)


def test_step_runs_on_buffers_bound_once(toy):
    """Scan after scan, `step` fills the same bound buffers and gives what `predict_proba`
    computes for that scan; the arrays it returns are copies the next scan leaves alone."""
    detector = Detector(toy["root"] / "toy")
    ranges = np.stack([scan(seed) for seed in range(4)])
    speeds = np.array([[-0.8, 0.6], [0.9, -0.4], [0.1, 0.7], [-0.5, -0.9]])
    expected = detector.predict_proba(ranges, speeds)
    outs = [detector.step(r, float(v[0]), float(v[1])) for r, v in zip(ranges, speeds)]
    assert len({out.probs.tobytes() for out in outs}) == len(outs)  # four different answers
    for row, out in enumerate(outs):
        np.testing.assert_allclose(out.probs, expected["probs"][row], rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(out.mu, expected["mu"][row], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(out.log_var, expected["log_var"][row], rtol=1e-5, atol=1e-6)


def test_wrong_scan_length(toy):
    detector = Detector(toy["root"] / "toy")
    with pytest.raises(ScanError, match="1079 ranges per scan.*1080 beams"):
        detector.step(scan()[:-1], 0.3, 0.3)


def test_nan_is_rejected_and_leaves_the_state(toy):
    detector = Detector(toy["root"] / "toy")
    first = detector.step(scan(), 0.3, 0.3, t=0.0)
    bad = scan(1)
    bad[[7, 9]] = np.nan
    with pytest.raises(ScanError, match=r"beam 7: NaN range \(2 in that scan\).*REP 117"):
        detector.step(bad, 0.3, 0.3, t=0.2)
    # the rejected scan did not count: a reset at t=0.2 still holds the first decision
    assert detector.step(scan(2), 0.3, 0.3, t=0.2, reset=True).decision == first.decision
    with pytest.raises(ScanError, match="negative range"):
        detector.step(np.where(np.arange(ROBOT.n_beams) == 3, -0.5, scan()), 0.3, 0.3)
    with pytest.raises(ScanError, match="wheel speeds must be finite"):
        detector.step(scan(), float("nan"), 0.3)


def test_nan_as_no_return_when_the_bundle_says_so(bundle):
    edit(bundle, lambda d: d["inputs"].update(nan_ranges="no_return"))
    detector = Detector(bundle)
    with_nan, with_inf = scan(), scan()
    with_nan[:50], with_inf[:50] = np.nan, np.inf
    np.testing.assert_array_equal(
        detector.step(with_nan, 0.3, 0.3).probs, detector.step(with_inf, 0.3, 0.3).probs
    )
    too_close = scan()
    too_close[:5] = -np.inf  # REP 117: closer than the scanner measures, read as 0 m
    zero = scan()
    zero[:5] = 0.0
    np.testing.assert_array_equal(
        detector.step(too_close, 0.3, 0.3).probs, detector.step(zero, 0.3, 0.3).probs
    )


def test_missing_or_broken_detector_json(bundle):
    (bundle / "detector.json").rename(bundle / "moved.json")
    with pytest.raises(BundleError, match="detector.json: missing"):
        Detector(bundle)
    (bundle / "detector.json").write_text('{"format_version": 1,\n  "method": }')
    with pytest.raises(BundleError, match="detector.json: line 2: not valid JSON"):
        Detector(bundle)
    with pytest.raises(BundleError, match="no such bundle folder"):
        Detector(bundle / "nowhere")


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (
            lambda d: d["feature_stats"]["mean"].__setitem__(2, 0.25),
            r"'feature_stats.mean\[2\]'.*edited",
        ),
        (
            lambda d: d.update(class_names=["a", "b", "c", "d"]),
            r"'class_names\[0\]'.*does not match",
        ),
        (lambda d: d["robot"].update(clip_m=2.0), r"'robot.clip_m' = 2.0 does not match"),
        (lambda d: d["robot"].update(n_beams="1080"), r"field robot.n_beams: .* valid integer"),
        (lambda d: d["decision"].update(hold_s=-1), r"field decision.hold_s: must be a finite"),
        (lambda d: d["decision"].update(debounce_k=3), r"field decision.debounce_k: must be <="),
        (lambda d: d["inputs"].update(nan_ranges="zero"), r"field inputs.nan_ranges: .*'reject'"),
        (lambda d: d.update(colour="red"), r"field colour: unknown field"),
        (lambda d: d.pop("x_l"), r"field x_l: missing"),
        (lambda d: d.pop("format_version"), r"field format_version: missing"),
        (
            lambda d: d.update(format_version=3),
            r"field format_version: this svae_lab reads formats 1, 2",
        ),
        (
            lambda d: d["calibration"].update(temperature=2.0),
            r"field calibration.temperature: must be 1 when calibration.method is 'none'",
        ),
        (lambda d: d.pop("calibration"), r"field calibration: missing"),
        # refused by the models (deploy.spec) before the graph is compared
        (
            lambda d: d["robot"]["sector_beams"].__setitem__(2, [540, 2000]),
            r"field robot.sector_beams\[2\]: must be \[start, stop\) with 0 <= start < stop <= 10",
        ),
        (lambda d: d["robot"].update(clip_m=float("nan")), r"field robot.clip_m: .* finite number"),
        (lambda d: d["robot"].update(system_rate_hz=0), r"field robot.system_rate_hz: .* than 0"),
        (lambda d: d["feature_stats"]["std"].__setitem__(1, 0.0), r"field feature_stats.std\[1\]"),
        (lambda d: d["feature_stats"]["mean"].pop(), r"field feature_stats.mean: must hold 6"),
        (lambda d: d.update(x_l=d["x_l"][2:]), r"field x_l: must name 6 features"),
        (lambda d: d.update(class_names=["a", "a"]), r"field class_names: must be at least two"),
        (lambda d: d.update(generative=1), r"field generative: .* valid boolean, got 1"),
        (lambda d: d.update(latent_dim=None), r"field latent_dim: a generative method needs"),
        (lambda d: d["model"].update(file="../m.onnx"), r"field model.file: must be a file name"),
        (lambda d: d["model"]["inputs"]["ranges"].__setitem__(1, 1080.0), r"inputs.ranges\[1\]"),
        (lambda d: d["source"].update(git_commit=7), r"field source.git_commit: .* valid string"),
        (lambda d: d["decision"].update(debounce_n="3"), r"field decision.debounce_n: .* integer"),
        (lambda d: d["decision"].update(colour=1), r"field decision.colour: unknown field"),
        (lambda d: d.update(robot=[1080]), r"field robot: must be a JSON object, got \[1080\]"),
        (lambda d: d["calibration"].update(method="platt"), r"field calibration.method: .*'none'"),
    ],
)
def test_edited_detector_json_names_the_key(bundle, change, match):
    edit(bundle, change)
    with pytest.raises(BundleError, match=match) as error:
        Detector(bundle)
    assert "detector.json" in str(error.value)


def test_decision_settings_may_be_edited(bundle):
    edit(bundle, lambda d: d["decision"].update(hold_s=1.5, debounce_k=2, debounce_n=3))
    detector = Detector(bundle)
    assert detector.spec.decision == DecisionSettings(hold_s=1.5, debounce_k=2, debounce_n=3)


def test_graph_that_does_not_match_its_json(bundle, toy):
    shutil.copy(toy["root"] / "other" / "model.onnx", bundle / "model.onnx")
    with pytest.raises(BundleError, match="model.onnx: does not match.*'model.sha256'"):
        Detector(bundle)
    other = read_spec(toy["root"] / "other")
    edit(bundle, lambda d: d["model"].update(sha256=other.model.sha256))
    # the hash now matches, but the graph was exported with other statistics
    stale = r"'feature_stats.mean\[0\]' = 0.2000000.* does not match"
    with pytest.raises(BundleError, match=stale):
        Detector(bundle)
    (bundle / "model.onnx").write_bytes(b"not a graph")
    edit(bundle, lambda d: d["model"].update(sha256=hashlib.sha256(b"not a graph").hexdigest()))
    with pytest.raises(BundleError, match="ONNX Runtime cannot load it"):
        Detector(bundle)


def test_bundle_for_another_robot(toy):
    with pytest.raises(BundleError, match="for robot 'terrasentia' .*'orchard_scout'"):
        Detector(toy["root"] / "toy", robot="orchard_scout")


def test_loading_never_unpickles(toy, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a bundle load unpickled something")

    for name in ("load", "loads", "Unpickler"):
        monkeypatch.setattr(pickle, name, refuse)
    monkeypatch.setattr(torch, "load", refuse)
    detector = Detector(toy["root"] / "toy")
    assert detector.step(scan(), 0.3, 0.3).probs.shape == (ROBOT.n_classes,)


def test_temperature_is_inside_the_graph(tmp_path):
    """A calibrated graph's probabilities are softmax(logits / T), for every consumer."""
    plain = toy_graph(ROBOT, seed=0)
    graph = DetectorGraph(plain.preprocessing, plain.network, temperature=2.5).eval()
    source = Source(run_id=None, git_commit="test", dataset_fingerprint=None)
    spec = write_bundle(graph, tmp_path / "hot", method="toy", robot=ROBOT, source=source)
    assert (spec.calibration.method, spec.calibration.temperature) == ("temperature", 2.5)
    ranges = scan()
    with torch.no_grad():
        x_h, x_l = plain.preprocessing(torch.from_numpy(ranges)[None], torch.tensor([[0.3, 0.3]]))
        logits = plain.network(x_h, x_l)
    detector = Detector(tmp_path / "hot")
    probs = detector.step(ranges, 0.3, 0.3).probs
    np.testing.assert_allclose(probs, torch.softmax(logits / 2.5, dim=1)[0].numpy(), atol=1e-6)
    assert np.abs(probs - torch.softmax(logits, dim=1)[0].numpy()).max() > 1e-3
    edit(tmp_path / "hot", lambda d: d["calibration"].update(temperature=1.5))
    with pytest.raises(BundleError, match=r"'calibration.temperature' = 1.5 does not match"):
        Detector(tmp_path / "hot")


def test_format_1_bundles_are_still_read(bundle, toy):
    """A bundle written before format 2 (no calibration, in its JSON or its graph) reads as
    uncalibrated, which its graph is."""
    model = onnx.load(str(bundle / "model.onnx"))
    (entry,) = [entry for entry in model.metadata_props if entry.key == METADATA_KEY]
    embedded = json.loads(entry.value)
    del embedded["calibration"]
    entry.value = json.dumps({**embedded, "format_version": 1}, sort_keys=True)
    onnx.save(model, str(bundle / "model.onnx"))
    sha256 = file_sha256(bundle / "model.onnx")

    def to_format_1(data):
        del data["calibration"]
        data.update(format_version=1)
        data["model"].update(sha256=sha256)

    edit(bundle, to_format_1)
    old = Detector(bundle)
    assert old.spec.format_version == 1 and old.spec.calibration.method == "none"
    new = Detector(toy["root"] / "toy")
    np.testing.assert_array_equal(
        old.step(scan(), 0.3, 0.3).probs, new.step(scan(), 0.3, 0.3).probs
    )
    edit(bundle, lambda d: d.update(calibration={"method": "none", "temperature": 1.0}))
    with pytest.raises(BundleError, match=r"field calibration: unknown in format 1"):
        Detector(bundle)


def folder_bytes(folder):
    return {path.name: path.read_bytes() for path in sorted(folder.iterdir())}


def rewrite(bundle, seed=3):
    source = Source(run_id=None, git_commit="test", dataset_fingerprint=None)
    return write_bundle(toy_graph(ROBOT, seed), bundle, method="toy", robot=ROBOT, source=source)


def test_a_failure_between_the_two_files_of_a_re_export_leaves_the_old_bundle_whole(
    bundle, monkeypatch
):
    """Written as two files in turn, an error between them (injected here) would leave a bundle
    refused for its sha mismatch: the new `model.onnx` beside the old `detector.json`."""
    import svae_lab.export.bundle_writer as writer

    before = folder_bytes(bundle)

    def fails(spec, folder):
        raise RuntimeError("injected between model.onnx and detector.json")

    monkeypatch.setattr(writer, "write_spec", fails)
    with pytest.raises(RuntimeError, match="injected"):
        rewrite(bundle)
    assert folder_bytes(bundle) == before
    assert sorted(p.name for p in bundle.parent.iterdir()) == ["toy"]  # no temporary sibling
    Detector(bundle)  # loads: graph and JSON still agree


def test_a_full_disk_while_exporting_leaves_the_old_bundle_and_no_partial_file(bundle, monkeypatch):
    """No `.model.onnx.partial` stays behind either. A full disk is simulated: the graph's
    write, `onnx.save`, raises OSError(ENOSPC)."""
    import svae_lab.export.bundle_writer as writer

    before = folder_bytes(bundle)

    def disk_full(model, path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(writer.onnx, "save", disk_full)
    with pytest.raises(WriteError) as error:
        rewrite(bundle)
    assert str(error.value) == (
        f"{bundle}: could not write a detector bundle: No space left on device; what was there "
        "before is unchanged"
    )
    assert folder_bytes(bundle) == before
    assert sorted(p.name for p in bundle.parent.iterdir()) == ["toy"]


def test_a_re_export_replaces_both_files(bundle):
    old = read_spec(bundle).model.sha256
    spec = rewrite(bundle, seed=5)
    assert spec.model.sha256 != old
    assert read_spec(bundle).model.sha256 == spec.model.sha256 == file_sha256(bundle / "model.onnx")
    assert sorted(p.name for p in bundle.iterdir()) == ["detector.json", "model.onnx"]
    assert sorted(p.name for p in bundle.parent.iterdir()) == ["toy"]


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda out: out.write_text("x"), r"toy: exists and is not a folder"),
        (
            lambda out: (out.mkdir(), (out / "notes.txt").write_text("mine")),
            r"toy: not empty and not a detector bundle \(no detector.json\)",
        ),
        (
            lambda out: (shutil.copytree(out.parent / "bundle", out), (out / "notes.txt").touch()),
            r"toy: holds \['notes.txt'\], which a detector bundle does not contain",
        ),
    ],
    ids=["a file", "a folder that is not a bundle", "a bundle with other files"],
)
def test_a_bundle_is_written_only_where_nothing_else_is_lost(bundle, make, message):
    """Not into a non-empty folder that is not a bundle, and not over a file (no
    `FileExistsError`): refused, with nothing touched."""
    shutil.move(bundle, bundle.parent / "bundle")
    out = bundle
    make(out)
    before = sorted(p.name for p in out.iterdir()) if out.is_dir() else out.read_bytes()
    with pytest.raises(OutputError, match=message):
        rewrite(out)
    assert (sorted(p.name for p in out.iterdir()) if out.is_dir() else out.read_bytes()) == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["bundle", "toy"]


def test_an_export_killed_between_its_renames_is_finished_by_the_next(bundle):
    """What SIGKILL between the two renames leaves: the old bundle moved aside, the new one
    complete beside it, no bundle in place; the next export of the same folder cleans up."""
    from svae_lab.core.swap import CONTENT, NEW_KEY, OWNER_FILE
    from swap_factory import dead_owner

    old, new = bundle.parent / ".toy.old-k1", bundle.parent / ".toy.partial-k1"
    for sibling in (old, new):
        sibling.mkdir()
        (sibling / OWNER_FILE).write_text(json.dumps(dead_owner(**{NEW_KEY: new.name})))
    shutil.copytree(bundle, new / CONTENT)
    shutil.move(bundle, old / CONTENT)
    spec = rewrite(bundle, seed=6)
    assert read_spec(bundle).model.sha256 == spec.model.sha256
    assert sorted(p.name for p in bundle.parent.iterdir()) == ["toy"]
