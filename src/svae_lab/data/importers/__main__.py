"""python -m svae_lab.data.importers LAYOUT SOURCE… DEST [--robot NAME] [--overwrite]"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from svae_lab.core.cli import run_command
from svae_lab.core.config import ConfigError
from svae_lab.core.outputs import check_not_an_input
from svae_lab.data.importers import IMPORTERS
from svae_lab.data.runlog import RunLogError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m svae_lab.data.importers",
        description="Convert logs of another layout into a run-log dataset.",
    )
    layouts = parser.add_subparsers(dest="layout", required=True, metavar="LAYOUT")
    for module_name in IMPORTERS:
        module = importlib.import_module(f"svae_lab.data.importers.{module_name}")
        command = layouts.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(command)
        command.add_argument("destination", type=Path, help="the dataset folder to write")
        command.add_argument("--robot", default="terrasentia", help="a conf/robot name or file")
        command.add_argument(
            "--overwrite",
            action="store_true",
            help="replace the run-log dataset already at DEST (nothing else is ever replaced)",
        )
        command.set_defaults(run=module.run)
    return parser


def sources(args: argparse.Namespace) -> list[Path]:
    """Every path the layout's arguments name but DEST: what the import reads."""
    values = (value for key, value in vars(args).items() if key != "destination")
    items = (item for value in values for item in (value if isinstance(value, list) else [value]))
    return [item for item in items if isinstance(item, Path)]


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def run() -> str:
        # DEST may not be a source, lie in one or hold one (replacing it would delete it)
        check_not_an_input(args.destination, sources(args), folder=True)
        return f"wrote {args.run(args)}"

    return run_command("svae_lab.data.importers", run, (RunLogError, ConfigError), status=1)


if __name__ == "__main__":
    sys.exit(main())
