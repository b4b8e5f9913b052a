"""Reading the JSON files the platform writes beside its data (`dataset.json`, `detector.json`)
and validating them with their pydantic models: a missing or unreadable file, text that is not
UTF-8, bad JSON and a value its model refuses are errors naming the file (and the line, or the
field), in the caller's error type.

    raw = read_json_file(root / "dataset.json", RunLogError, "a run-log dataset needs one")
    info = validate_json(root / "dataset.json", raw, DatasetFile, RunLogError)
    # RunLogError: ds/dataset.json: field runs.run_000: Input should be a valid integer, got '20'

A check across fields, in a model's validator, raises `FieldProblem` to name the field it blames.
"""

from __future__ import annotations

import errno
import json
import reprlib
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

M = TypeVar("M", bound=BaseModel)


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


class FieldProblem(ValueError):
    """A value refused by a check that names its field (`at`, dotted from where the check runs:
    `sector_beams[2]`, `debounce_k`); reads as `<at>: <message>`. In a pydantic validator it
    places the error at that field."""

    def __init__(self, at: str, message: str) -> None:
        super().__init__(f"{at}: {message}")
        self.at, self.message = at, message


def validate_json(path: Path, data: Any, model: type[M], error: type[Exception]) -> M:
    """`data`, parsed from `path`, validated as `model`.

    Raises:
        error: `<path>: field <field>: <what is wrong>` for the first problem pydantic found, the
            field dotted with list indices (`robot.sector_beams[2]`), or `<path>: top level: …`.
    """
    try:
        return model.model_validate(data)
    except ValidationError as invalid:
        field, message = _first_problem(invalid)
        raise error(f"{path}: {f'field {field}' if field else 'top level'}: {message}") from None


def _first_problem(error: ValidationError) -> tuple[str, str]:
    """The field of the first problem in `error` (`robot.sector_beams[2]`, "" for the whole
    value) and what is wrong with it, on one line."""
    problem = error.errors()[0]
    field = ""
    for part in problem["loc"]:
        field += f"[{part}]" if isinstance(part, int) else f".{part}" if field else str(part)
    cause = problem.get("ctx", {}).get("error")
    if isinstance(cause, FieldProblem):
        return (f"{field}.{cause.at}" if field else cause.at), cause.message
    if isinstance(cause, ValueError):  # a validator's own message, which says what it got
        return field, str(cause)
    if problem["type"] == "missing":
        return field, "missing"
    if problem["type"] in ("extra_forbidden", "unexpected_keyword_argument"):
        return field, "unknown field"
    if problem["type"] in ("model_type", "dataclass_type", "dict_type"):
        return field, f"must be a JSON object, got {reprlib.repr(problem['input'])}"
    return field, f"{problem['msg']}, got {reprlib.repr(problem['input'])}"
