"""A detector bundle (docs/how-to/formats.md#the-bundle): a folder with `model.onnx` and
`detector.json`.

    spec = read_bundle("bundles/svae")          # validated DetectorSpec; raises BundleError
    spec.check_robot(load_robot("terrasentia"))

`detector.json` says what the graph was built for: the robot's beam geometry, class names, the
x_l layout and its standardisation, the temperature inside the graph (`calibration`), the
method, where it came from (run, commit, dataset), how decisions are made (hold and debounce,
`deploy.decision`) and what the detector does with an invalid reading (`inputs.nan_ranges`).
The graph carries a copy of everything but `decision` and `inputs` in its metadata, and the JSON
carries the graph's sha256, so an edited JSON or a swapped graph is refused with the key that
differs. `decision` and `inputs` may be edited by hand.

Nothing here unpickles: the graph is protobuf (read by ONNX Runtime), the rest JSON.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from svae_lab.core.json_file import read_json_file
from svae_lab.deploy.spec import METADATA_KEY, ONNX_FILE, SPEC_FILE, BundleError, DetectorSpec
from svae_lab.deploy.spec_reader import parse_spec


def write_spec(spec: DetectorSpec, bundle: Path) -> Path:
    path = Path(bundle) / SPEC_FILE
    path.write_text(json.dumps(spec.to_dict(), indent=2) + "\n")
    return path


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with Path(path).open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_spec(bundle: str | Path) -> DetectorSpec:
    """The validated `detector.json` of a bundle folder (does not open the graph)."""
    bundle = Path(bundle)
    if not bundle.is_dir():
        raise BundleError(f"{bundle}: no such bundle folder")
    path = bundle / SPEC_FILE
    data = read_json_file(path, BundleError, f"a bundle holds {SPEC_FILE} and {ONNX_FILE}")
    return parse_spec(path, data)


def check_graph_file(bundle: Path, spec: DetectorSpec) -> Path:
    """The graph's path, after checking it exists and has the sha256 that detector.json names."""
    path = Path(bundle) / spec.model.file
    if not path.is_file():
        raise BundleError(f"{path}: missing (detector.json key 'model.file')")
    digest = file_sha256(path)
    if digest != spec.model.sha256:
        raise BundleError(
            f"{path}: does not match {Path(bundle) / SPEC_FILE} (key 'model.sha256' says "
            f"{spec.model.sha256[:12]}…, the file hashes to {digest[:12]}…): the graph was "
            "replaced or edited"
        )
    return path


def compare_with_graph(spec_path: Path, spec: DetectorSpec, embedded: str | None) -> None:
    """Raise BundleError naming the first key where detector.json and the graph's copy differ."""
    if embedded is None:
        raise BundleError(f"{spec_path}: the graph has no '{METADATA_KEY}' metadata: not a bundle")
    try:
        theirs = json.loads(embedded)
    except json.JSONDecodeError:
        raise BundleError(
            f"{spec_path}: the graph's '{METADATA_KEY}' metadata is corrupt"
        ) from None
    difference = _first_difference(spec.graph_fields(), theirs)
    if difference is not None:
        key, mine, graph = difference
        raise BundleError(
            f"{spec_path}: key '{key}' = {mine!r} does not match the graph, which was exported "
            f"with {graph!r}: detector.json was edited or belongs to another model"
        )


def _first_difference(mine: Any, theirs: Any, key: str = "") -> tuple[str, Any, Any] | None:
    if isinstance(mine, dict) and isinstance(theirs, dict):
        for name in sorted(set(mine) | set(theirs)):
            found = _first_difference(mine.get(name), theirs.get(name), f"{key}.{name}".strip("."))
            if found:
                return found
        return None
    if isinstance(mine, list) and isinstance(theirs, list) and len(mine) == len(theirs):
        for i, (a, b) in enumerate(zip(mine, theirs)):
            found = _first_difference(a, b, f"{key}[{i}]")
            if found:
                return found
        return None
    return None if mine == theirs else (key, mine, theirs)
