"""Run a bundle over a run-log dataset: per-step probabilities, classes and held decisions.

    python -m svae_lab.predict BUNDLE [DATA] --out preds.parquet [--threads 2]

DATA is a run-log directory (docs/how-to/formats.md#run-logs); without it, the default simulated
benchmark of the
bundle's robot. The Parquet file has one row per step: `run_id`, `step`, `t`, `probs` (C floats),
`class` (the most probable), `decision` (held over resets and gaps, debounced, as the bundle's
`decision` settings say: the same as `svae_lab.deploy.Detector` streaming the run), `reset`,
`label` (-1: unlabelled). Where labels exist it prints, and writes beside the Parquet file as
`<out>.metrics.json`, the report's scores of the raw classes (kappa, per-class accuracy,
confusion normalised per actual class) and the same of the held decisions. Both files are
written whole and renamed into place (`svae_lab.core.outputs.replace_files`), so a reader finds the
old pair or the new one, never a half-written file; where DATA has no labels, a metrics file of
an earlier prediction to the same `--out` is removed, so no scores of other data stay beside the
new predictions. An `--out` that is a folder, or is or lies inside BUNDLE or DATA, is refused
before anything is read (exit status 2); a failed write (a full disk) exits with 1.

With DATA given it needs numpy, ONNX Runtime, pyarrow and tqdm, not torch, Lightning, MLflow or
Hydra (tests/unit/deploy/test_deploy_imports.py), so it runs where the detector runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from svae_lab.core.cli import run_command
from svae_lab.core.config_error import ConfigError
from svae_lab.core.outputs import check_file_output, replace_files
from svae_lab.core.scores import scores
from svae_lab.data.dataset_json import first_mismatch
from svae_lab.data.runlog import DatasetInfo, RunLog, RunLogError, read_info, read_runs
from svae_lab.deploy.bundle import BundleError, DetectorSpec, read_spec
from svae_lab.deploy.decision import decide
from svae_lab.deploy.detector import Detector, ScanError
from svae_lab.evaluation.confusion import percent_predicted_by_actual

CHUNK = 4096  # scans per ONNX Runtime call: large enough to amortise the call, small in memory


def check_dataset(spec: DetectorSpec, info: DatasetInfo, where: str) -> None:
    """Raise BundleError unless the dataset was recorded by the bundle's robot."""
    mine = {
        "robot": spec.robot.name,
        "n_beams": spec.robot.n_beams,
        "angle_min_deg": spec.robot.angle_min_deg,
        "angle_increment_deg": spec.robot.angle_increment_deg,
        "class_names": spec.class_names,
        "wheel_speeds": spec.wheel_speeds,
    }
    if (mismatch := first_mismatch(info, mine)) is not None:
        key, theirs = mismatch
        raise BundleError(
            f"{where}: field '{key}' is {theirs!r}, but the bundle is for robot "
            f"'{spec.robot.name}' with {key} = {mine[key]!r}"
        )


def predict_run(detector: Detector, run: RunLog) -> dict[str, np.ndarray]:
    """One run → probs (T, C), class (T,), decision (T,); the speeds are read only where the
    bundle takes them (a LiDAR-only robot's run has NaN speed columns)."""
    speeds = np.stack([run.v_left, run.v_right], axis=1) if detector.spec.wheel_speeds else None
    chunks = [
        detector.predict_proba(
            run.ranges[start : start + CHUNK],
            None if speeds is None else speeds[start : start + CHUNK],
        )
        for start in range(0, run.n_steps, CHUNK)
    ]
    probs = np.concatenate([chunk["probs"] for chunk in chunks])
    raw = probs.argmax(axis=1)
    period_s = 1.0 / detector.spec.robot.system_rate_hz
    decision = decide(raw, run.t, run.reset, detector.spec.decision, period_s=period_s)
    return {"probs": probs, "class": raw, "decision": decision}


def metrics(label: np.ndarray, predicted: np.ndarray, class_names: list[str]) -> dict[str, Any]:
    """The report's scores on the labelled steps: kappa, average and per-class accuracy."""
    n_classes = len(class_names)
    labelled = label >= 0
    counts = np.zeros((n_classes, n_classes), np.int64)  # rows: actual class
    np.add.at(counts, (label[labelled], predicted[labelled]), 1)
    result = scores(counts)
    return {
        "kappa": float(result["kappa"]),
        "avg_acc": float(result["avg_acc"]),
        "acc": dict(zip(class_names, map(float, result["recall"]))),
        "counts_actual_by_predicted": counts.tolist(),
        "percent_predicted_by_actual": percent_predicted_by_actual(counts).round(4).tolist(),
        "n_steps": int(labelled.sum()),
    }


def metrics_path(out: Path) -> Path:
    """The metrics file beside the predictions `out`."""
    return out.with_name(out.stem + ".metrics.json")


def predict(bundle: Path, data: Path, out: Path, threads: int = 2, progress: bool = True) -> dict:
    """Write the predictions of `bundle` over the dataset `data` to `out`; return the metrics.

    Raises:
        OutputError: `out` or its metrics file is a folder, or is or lies in `bundle` or `data`.
        WriteError: writing failed (a full disk); the files at `out` are as they were.
    """
    for path in (out, metrics_path(out)):
        check_file_output(path, inputs=[bundle, data])
    detector = Detector(bundle, threads=threads)
    spec = detector.spec
    info = read_info(data)
    check_dataset(spec, info, str(data / "dataset.json"))
    n_classes = spec.n_classes
    columns: dict[str, list] = {name: [] for name in ("run_id", "step", "t", "probs", "class",
                                                      "decision", "reset", "label")}  # fmt: skip
    bar = tqdm(total=sum(info.runs.values()), desc="predicting", unit="step", disable=not progress)
    for run in read_runs(data, list(info.runs)):  # one run's scans in memory at a time
        try:
            result = predict_run(detector, run)
        except ScanError as error:
            raise ScanError(f"{data / 'runs' / (run.run_id + '.parquet')}: {error}") from None
        columns["run_id"].append(np.full(run.n_steps, run.run_id, dtype=object))
        columns["step"].append(np.arange(run.n_steps, dtype=np.int32))
        columns["t"].append(run.t)
        columns["probs"].append(result["probs"].astype(np.float32))
        columns["class"].append(result["class"].astype(np.int8))
        columns["decision"].append(result["decision"].astype(np.int8))
        columns["reset"].append(run.reset)
        columns["label"].append(run.label.astype(np.int8))
        bar.update(run.n_steps)
    bar.close()
    joined = {name: np.concatenate(parts) for name, parts in columns.items()}
    probs = joined.pop("probs")
    table = pa.table(
        {
            **{name: pa.array(values) for name, values in joined.items()},
            "probs": pa.FixedSizeListArray.from_arrays(pa.array(probs.ravel()), n_classes),
        }
    )
    table = table.replace_schema_metadata({"svae_lab.class_names": json.dumps(spec.class_names)})
    summary: dict[str, Any] = {"bundle": str(bundle), "data": str(data), "method": spec.method}
    if (joined["label"] >= 0).any():
        summary["raw"] = metrics(joined["label"], joined["class"], spec.class_names)
        summary["held"] = metrics(joined["label"], joined["decision"], spec.class_names)
    parts = [(out, lambda path: pq.write_table(table, path, compression="zstd"))]
    if "raw" in summary:
        text = json.dumps(summary, indent=2) + "\n"
        parts.append((metrics_path(out), lambda path: path.write_text(text)))
    # Without labels, no scores: those of an earlier prediction to the same --out go.
    replace_files(parts, "the predictions", remove=[metrics_path(out)])
    return summary


def format_metrics(summary: dict[str, Any]) -> str:
    lines = []
    for kind in ("raw", "held"):
        if kind not in summary:
            continue
        result = summary[kind]
        per_class = ", ".join(f"{name} {value:.3f}" for name, value in result["acc"].items())
        lines.append(
            f"{kind:>4}: kappa {result['kappa']:.3f}, avg acc {result['avg_acc']:.3f} "
            f"({per_class}) over {result['n_steps']} labelled steps"
        )
    return "\n".join(lines) or "no labelled steps: no scores"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m svae_lab.predict", description=__doc__.split("\n")[0]
    )
    parser.add_argument("bundle", type=Path, help="bundle folder (model.onnx + detector.json)")
    parser.add_argument(
        "data", type=Path, nargs="?", help="run-log dataset (default: the simulated benchmark)"
    )
    parser.add_argument("--out", type=Path, default=Path("preds.parquet"))
    parser.add_argument("--threads", type=int, default=2, help="ONNX Runtime threads")
    parser.add_argument("--no-progress", action="store_true")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)

    def run() -> str:
        data = args.data
        if data is None:  # the simulator and robot configs: not needed with a dataset
            from svae_lab.core.robot import load_robot
            from svae_lab.simulate.benchmark import ensure_benchmark

            robot = load_robot(read_spec(args.bundle).robot.name)
            data = ensure_benchmark(robot, "default", progress=not args.no_progress)
        summary = predict(args.bundle, data, args.out, args.threads, not args.no_progress)
        return (
            f"{format_metrics(summary)}\n"
            f"[svae_lab] predictions of {summary['method']} written to {args.out}"
        )

    return run_command("svae_lab.predict", run, (BundleError, ConfigError, RunLogError, ScanError))


if __name__ == "__main__":
    sys.exit(main())
