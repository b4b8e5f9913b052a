"""What a `python -m svae_lab.<command>` does with an error in what it was given: one line on
stderr that names the command, and an exit status; never a traceback. An output path refused
(`svae_lab.core.outputs.OutputError`) exits with 2, a failed write (`WriteError`: a full disk) with
1, whatever the command.

    def main(argv=None) -> int:
        args = parse_args(argv)
        return run_command("svae_lab.report", lambda: write(args), (SweepNotFoundError, ValueError))
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from svae_lab.core.outputs import OutputError, WriteError


def run_command(
    command: str,
    action: Callable[[], str],
    errors: tuple[type[Exception], ...],
    status: int = 2,
) -> int:
    """Run `action` and print what it returns (its result, for the user): exit status 0; or, on
    one of `errors` (bad input: the message names the file or key), print `command: message` on
    stderr: exit status `status` (an `OutputError`: 2, a `WriteError`: 1). Other exceptions are
    bugs and keep their traceback."""
    try:
        done = action()
    except (OutputError, WriteError) as error:
        print(f"{command}: {error}", file=sys.stderr)
        return 2 if isinstance(error, OutputError) else 1
    except errors as error:
        print(f"{command}: {error}", file=sys.stderr)
        return status
    print(done)
    return 0
