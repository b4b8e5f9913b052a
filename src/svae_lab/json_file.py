"""Reading the JSON files the platform writes beside its data (`dataset.json`, `detector.json`):
a missing file or bad JSON is an error naming the file and the line, in the caller's error type.

    raw = read_json_file(root / "dataset.json", RunLogError, "a run-log dataset needs one")
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def read_json_file(path: Path, error: type[Exception], what_is_missing: str) -> Any:
    """The parsed contents of `path`.

    Raises:
        error: `<path>: missing; <what_is_missing>`, or `<path>: line N: not valid JSON (…)`.
    """
    if not path.is_file():
        raise error(f"{path}: missing; {what_is_missing}")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as decode_error:
        raise error(
            f"{path}: line {decode_error.lineno}: not valid JSON ({decode_error.msg})"
        ) from None
