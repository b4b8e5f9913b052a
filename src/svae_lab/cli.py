"""What a `python -m svae_lab.<command>` does with an error in what it was given: one line on
stderr that names the command, and an exit status; never a traceback.

    def main(argv=None) -> int:
        args = parse_args(argv)
        return run_command("svae_lab.report", lambda: write(args), (SweepNotFoundError, ValueError))
"""

from __future__ import annotations

import sys
from collections.abc import Callable


def run_command(
    command: str,
    action: Callable[[], str],
    errors: tuple[type[Exception], ...],
    status: int = 2,
) -> int:
    """Run `action` and print what it returns (its result, for the user): exit status 0; or, on
    one of `errors` (bad input: the message names the file or key), print `command: message` on
    stderr: exit status `status`. Other exceptions are bugs and keep their traceback."""
    try:
        done = action()
    except errors as error:
        print(f"{command}: {error}", file=sys.stderr)
        return status
    print(done)
    return 0
