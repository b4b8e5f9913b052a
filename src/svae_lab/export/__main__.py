"""Export a trained run as a detector bundle, and log it to MLflow as a registered model.

    python -m svae_lab.export RUN_ID --out bundles/svae
    python -m svae_lab.export --sweep paper --method svae --out bundles/svae   # median-kappa seed

The bundle (docs/how-to/formats.md#the-bundle, `svae_lab.deploy.bundle`) holds `model.onnx`, whose
graph takes the
robot's raw ranges in metres (+inf: no return) and the two wheel speeds with a dynamic batch (a
LiDAR-only robot's, `ros.wheel_topic: null`, the ranges alone), does the preprocessing inside
(clip, normalise, sector means, standardisation with the run's training statistics) and returns
the class probabilities (and mu, log σ² for the generative methods), and
`detector.json`. A run trained with `model.calibrate=temperature` exports its calibrated
probabilities: the graph divides the logits by the run's T (`model/calibration.json`) before its
softmax, and `detector.json` says so (`calibration`). The bundle is also logged to its run as an
MLflow Model (ONNX flavour, with a signature; `detector.json` beside it) under `detector/`, the
exact bundle folder under `bundle/`, and registered in the Model Registry under the robot's name
(a new version per export, tagged with the method and the run).

`--sweep` takes a sweep id (`svae_lab.sweep_id`) or a sweep key (`sweep_key=…` of the reproduce
profiles) and picks the method's run of median test kappa, as the report does.

`--out` must be new, an empty folder or a bundle (which is then replaced whole, never file by
file), and neither the MLflow store nor inside it: anything else is refused before the run is
read (exit status 2). A failed write (a full disk) exits with 1 and leaves the bundle that was
there intact.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient

from svae_lab.core.cli import run_command
from svae_lab.core.config import ConfigError
from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.outputs import check_folder_output, writing
from svae_lab.core.robot import load_robot
from svae_lab.deploy.decision import DecisionSettings
from svae_lab.deploy.spec import NAN_POLICIES, BundleError, DetectorSpec, InputPolicy, Source
from svae_lab.evaluation.run_scores import read_temperature
from svae_lab.export.bundle_writer import BUNDLE, write_bundle
from svae_lab.export.graph import DetectorGraph
from svae_lab.export.model_registry import log_bundle
from svae_lab.export.preprocessing import Preprocessing
from svae_lab.models.networks import read_network
from svae_lab.report.runs import SweepNotFoundError, group_runs, load_sweep, sweep_class_names
from svae_lab.tracking import store as tracking

RUN_MODEL_FILES = ("network.json", "network.pt", "feature_stats.json", "robot.yaml")
GAP_PERIODS = 3.0
"""Default `decision.max_gap_s` in system periods: the gap the importers read as a reset."""


class ExportError(ValueError):
    """The run cannot be exported; the message names the run and what is missing."""


def sweep_run(client: MlflowClient, experiment: str, sweep: str, method: str) -> str:
    """The run id of `method`'s median-kappa seed in the sweep with this id or key."""
    try:
        found = load_sweep(client, experiment, sweep)
    except SweepNotFoundError:
        record = client.get_experiment_by_name(experiment)
        parents = []
        if record is not None:
            query = f"tags.`svae_lab.sweep_key` = '{sweep}' and tags.`svae_lab.role` = 'sweep'"
            parents = client.search_runs(
                [record.experiment_id],
                query,
                max_results=1,
                order_by=["attributes.start_time DESC"],
            )
        if not parents:
            raise
        found = load_sweep(client, experiment, parents[0].data.tags["svae_lab.sweep_id"])
    groups = group_runs(found.runs, "method", sweep_class_names(found.runs))
    methods = {group.label: group for group in groups}
    if method not in methods:
        raise ExportError(
            f"sweep {sweep!r} has no run of method {method!r}; it has {sorted(methods)}"
        )
    run = methods[method].median_kappa_run()
    if run is None:
        raise ExportError(
            f"sweep {sweep!r}: no finished run of {method!r} ({methods[method].status_line()})"
        )
    return run.run_id


def export_run(
    client: MlflowClient,
    run_id: str,
    out: Path,
    decision: dict[str, Any] | None = None,
    nan_ranges: str = "reject",
) -> DetectorSpec:
    """Write the bundle of a finished run into `out` (see the module docstring).

    `decision` holds `DecisionSettings` fields; by default the reset step alone is held
    (appendix B), a gap over `GAP_PERIODS` system periods counts as a reset, no debounce.
    """
    check_folder_output(out, BUNDLE, inputs=tracking.store_paths(client.tracking_uri))
    try:
        run = client.get_run(run_id)
    except MlflowException:
        raise ExportError(f"no run {run_id!r} in the MLflow store {client.tracking_uri}") from None
    if run.info.status != "FINISHED":
        raise ExportError(f"run {run_id} is {run.info.status}; only a FINISHED run is exported")
    sector_features = run.data.params.get("data.sector_features", "mean")
    with tempfile.TemporaryDirectory(prefix="svae_lab-export-") as tmp:
        try:
            local = Path(client.download_artifacts(run_id, "model", tmp))
        except (MlflowException, OSError):
            local = Path(tmp) / "missing"
        missing = [name for name in RUN_MODEL_FILES if not (local / name).is_file()]
        if missing:
            raise ExportError(
                f"run {run_id}: artefacts model/{', model/'.join(missing)} are missing "
                "(was it trained with tracking.log_artifacts=false, or before network.json?)"
            )
        try:
            network = read_network(local)
            robot = load_robot(local / "robot.yaml")
            stats = FeatureStats.load(local / "feature_stats.json")
            temperature = read_temperature(local)  # 1.0 unless model.calibrate=temperature
        except (ValueError, ConfigError, TypeError, OSError) as error:
            raise ExportError(f"run {run_id}: {error}") from None
    settings = DecisionSettings(
        **{"max_gap_s": GAP_PERIODS / robot.system_rate_hz, **(decision or {})}
    )
    sizes = network.sizes()
    for key, value in [("n_beams", robot.n_beams), ("n_low_dim", robot.n_low_dim),
                       ("n_classes", robot.n_classes)]:  # fmt: skip
        if sizes[key] != value:
            raise ExportError(
                f"run {run_id}: model/network.json sizes.{key} = {sizes[key]}, but its "
                f"model/robot.yaml robot '{robot.name}' has {value}"
            )
    try:
        preprocessing = Preprocessing.for_robot(robot, stats, sector_features)
    except (ValueError, ConfigError) as error:
        raise ExportError(f"run {run_id}: {error}") from None
    graph = DetectorGraph(preprocessing, network, temperature).eval()
    source = Source(
        run_id=run_id,
        git_commit=run.data.tags.get("git_commit", "unknown"),
        dataset_fingerprint=run.data.tags.get("dataset_fingerprint"),
        experiment_id=run.info.experiment_id,
    )
    method = run.data.tags.get("method", network.kind)
    return write_bundle(
        graph, out, method=method, robot=robot, source=source, decision=settings,
        inputs=InputPolicy(nan_ranges=nan_ranges),
    )  # fmt: skip


def _seconds_or_none(text: str) -> float | str | None:
    if text in ("none", "default"):
        return None if text == "none" else text
    return float(text)


def decision_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The `DecisionSettings` fields the command line sets (max_gap_s only if given)."""
    k, n = args.debounce
    fields = {"hold_s": args.hold_s, "debounce_k": k, "debounce_n": n}
    return fields if args.max_gap_s == "default" else {**fields, "max_gap_s": args.max_gap_s}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m svae_lab.export", description=__doc__.split("\n")[0]
    )
    parser.add_argument("run", nargs="?", help="MLflow run id (or use --sweep and --method)")
    parser.add_argument("--sweep", help="sweep id or sweep key: export its median-kappa seed")
    parser.add_argument("--method", help="with --sweep: which method's run")
    parser.add_argument("--out", type=Path, required=True, help="bundle folder to write")
    parser.add_argument("--experiment", default="svae_lab")
    parser.add_argument("--tracking-uri", help="default: $MLFLOW_TRACKING_URI, else mlruns/")
    parser.add_argument(
        "--hold-s", type=_seconds_or_none, default=0.0,
        help="hold the previous decision this long after a reset or gap (default 0: that step "
        "only, as the paper's appendix B; 'none': no hold)",
    )  # fmt: skip
    parser.add_argument(
        "--max-gap-s", type=_seconds_or_none, default="default",
        help="a larger gap between steps is a discontinuity (default: 3 system periods of the "
        "robot; 'none': only the reset flag)",
    )  # fmt: skip
    parser.add_argument(
        "--debounce", type=int, nargs=2, metavar=("K", "N"), default=(1, 1),
        help="switch decisions only when K of the last N raw classes agree (default 1 1: off)",
    )  # fmt: skip
    parser.add_argument(
        "--nan-ranges", choices=NAN_POLICIES, default="reject",
        help="a NaN range (REP 117: invalid): reject the scan, or read it as no return",
    )  # fmt: skip
    parser.add_argument("--no-log", action="store_true", help="write the bundle only")
    parser.add_argument(
        "--verify", action="store_true",
        help="also compare the bundle with the platform's test predictions of the run",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if (args.run is None) == (args.sweep is None):
        parser.error("give either RUN or --sweep (with --method)")
    if args.sweep is not None and args.method is None:
        parser.error("--sweep needs --method")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    # One progress bar per downloaded artefact would bury the command's own output.
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    client = MlflowClient(tracking.tracking_uri(args.tracking_uri))

    def export() -> str:
        run_id = args.run or sweep_run(client, args.experiment, args.sweep, args.method)
        spec = export_run(client, run_id, args.out, decision_from_args(args), args.nan_ranges)
        line = f"[svae_lab] {spec.method} run {run_id} exported to {args.out}"
        if args.verify:
            # Only here: the parity check rebuilds the run's data module, which needs Lightning;
            # an export alone does not.
            from svae_lab.export.parity import verify_parity

            parity = verify_parity(client, run_id, args.out)
            print(
                f"[svae_lab] parity on {parity['n_steps']} test steps: same class on "
                f"{100 * parity['argmax_agreement']:.3f} %, max |Δp| {parity['max_abs_diff']:.1e} "
                f"(temperature {parity['temperature']:.4g}); "
                f"kappa {parity['kappa']:.4f} (the run logged {parity['logged_kappa']:.4f})"
            )
        if not args.no_log:
            where = tracking.artifact_location(client, run_id)
            with writing(where, "the bundle into the MLflow store", f"; {args.out} is written"):
                version = log_bundle(client, run_id, args.out, spec)
            line += f"; registered as model '{spec.robot.name}' version {version}"
        return line

    errors = (BundleError, ExportError, SweepNotFoundError, ValueError)
    return run_command("svae_lab.export", export, errors)


if __name__ == "__main__":
    sys.exit(main())
