"""Validate a parsed `detector.json` into a `DetectorSpec` (its pydantic model, `deploy.spec`),
naming the file and the field of anything missing, mistyped, unknown or out of range
(`BundleError`).

    spec = parse_spec(path, read_json_file(path, BundleError, "a bundle holds one"))
    # BundleError: bundle/detector.json: field robot.sector_beams[2]: must be [start, stop) …
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import model_validator

from svae_lab.core.json_file import FieldProblem, validate_json
from svae_lab.deploy.spec import (
    FORMAT_VERSION,
    READABLE_FORMATS,
    BundleError,
    Calibration,
    DetectorSpec,
)


class DetectorFile(DetectorSpec):
    """`detector.json` as a bundle holds it: in a format this svae_lab reads, which it names;
    `calibration` in format 2, none in format 1 (whose graphs apply no temperature)."""

    calibration: Calibration
    format_version: int

    @model_validator(mode="before")
    @classmethod
    def _readable_format(cls, data: Any) -> Any:
        """A format this svae_lab does not read is refused before its fields are looked at."""
        if not isinstance(data, dict):
            return data
        version = data.get("format_version")
        if isinstance(version, bool) or not isinstance(version, int):
            return data  # refused as missing or of the wrong type
        if version not in READABLE_FORMATS:
            readable = ", ".join(map(str, READABLE_FORMATS))
            raise FieldProblem(
                "format_version",
                f"this svae_lab reads formats {readable}, got {version} (export the run again "
                f"with this svae_lab: it writes format {FORMAT_VERSION})",
            )
        if version == 1:
            if "calibration" in data:
                raise FieldProblem("calibration", "unknown in format 1, which has none")
            data = {**data, "calibration": Calibration()}
        return data


def parse_spec(path: Path, data: Any) -> DetectorSpec:
    """Validate the parsed `detector.json` at `path`; BundleError names the field on failure."""
    return validate_json(path, data, DetectorFile, BundleError)
