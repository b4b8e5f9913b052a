"""Reading the JSON files the platform writes beside its data (`dataset.json`, `detector.json`):
a missing or unreadable file, text that is not UTF-8 and bad JSON are errors naming the file,
in the caller's error type.

    raw = read_json_file(root / "dataset.json", RunLogError, "a run-log dataset needs one")
"""

from __future__ import annotations

import errno
import json
from pathlib import Path
from typing import Any


def read_text_file(path: Path, error: type[Exception], what_is_missing: str) -> str:
    """The UTF-8 text of `path`.

    Raises:
        error: `<path>: missing; <what_is_missing>`, `<path>: cannot be read (<reason>)` (a
            folder, a loop of symlinks, no permission) or `<path>: not UTF-8 text (…)`.
    """
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: missing; {what_is_missing}") from None
    except OSError as os_error:
        reason = os_error.strerror or str(os_error)
        if os_error.errno == errno.ELOOP:
            reason = "a loop of symlinks"
        raise error(f"{path}: cannot be read ({reason})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as decode_error:
        line = data[: decode_error.start].count(b"\n") + 1
        raise error(
            f"{path}: line {line}: not UTF-8 text (byte 0x{data[decode_error.start]:02x} at "
            f"offset {decode_error.start})"
        ) from None


def read_json_file(path: Path, error: type[Exception], what_is_missing: str) -> Any:
    """The parsed contents of `path`.

    Raises:
        error: as `read_text_file` says, or `<path>: line N: not valid JSON (…)`.
    """
    text = read_text_file(path, error, what_is_missing)
    try:
        return json.loads(text)
    except json.JSONDecodeError as decode_error:
        raise error(
            f"{path}: line {decode_error.lineno}: not valid JSON ({decode_error.msg})"
        ) from None
