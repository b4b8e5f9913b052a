"""Command line of the report; see `svae_lab.report` and `python -m svae_lab.report --help`."""

from __future__ import annotations

import argparse
import os
import sys

from svae_lab.core.cli import run_command
from svae_lab.report.build import write_report
from svae_lab.report.runs import SweepNotFoundError
from svae_lab.tracking import store as tracking


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m svae_lab.report",
        description="MLflow runs of one sweep → mean ± std tables (Markdown, CSV, LaTeX), "
        "confusion matrices and figures under <out>/<name>/, also logged to the sweep's "
        "parent run under report/.",
    )
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--sweep", metavar="SWEEP_ID", help="the parent run's svae_lab.sweep_id")
    which.add_argument(
        "--latest", action="store_true", help="the experiment's latest sweep (the default)"
    )
    parser.add_argument("--experiment", default="svae_lab", help="MLflow experiment name")
    parser.add_argument(
        "--name", help="report folder name (default: the sweep's experiment config, else its id)"
    )
    parser.add_argument(
        "--group-by",
        default="method",
        metavar="method|PARAM",
        help="rows per method, or per value of a param such as model.loss.alpha_factor",
    )
    parser.add_argument(
        "--tracking-uri", help="MLflow store (default: $MLFLOW_TRACKING_URI, else mlruns/)"
    )
    parser.add_argument("--out", default="reports", help="folder of the reports")
    parser.add_argument(
        "--ddof",
        type=int,
        choices=(0, 1),
        default=1,
        help="std over seeds: 1 sample (default), 0 population",
    )
    parser.add_argument(
        "--no-log", action="store_true", help="do not log the files to the parent run"
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    # One progress bar per downloaded artefact would bury the report's own output.
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")

    def report() -> str:
        report_dir = write_report(
            args.sweep,
            experiment=args.experiment,
            name=args.name,
            group_by=args.group_by,
            tracking_uri=tracking.tracking_uri(args.tracking_uri),
            out=args.out,
            ddof=args.ddof,
            log_to_mlflow=not args.no_log,
        )
        return f"[svae_lab] report written to {report_dir / 'report.md'}"

    return run_command("svae_lab.report", report, (SweepNotFoundError, ValueError))


if __name__ == "__main__":
    sys.exit(main())
