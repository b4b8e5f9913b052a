"""Put a complete dataset folder in place of another in one step, and recover when a process is
killed half-way (issue 11).

    partial = new_sibling(destination, "partial")   # `.<name>.partial-<random>/`
    write_dataset(partial / CONTENT, …)             # `dataset.json` last: it marks it complete
    move_into_place(partial, destination)

A sibling of `destination` holds `OWNER_FILE` (`provenance.process_tags()` of the process that
made it) beside its dataset, `CONTENT`, so the owner stays recorded until the dataset has left.
Replacing a dataset moves the old one aside whole into an `.<name>.old-<random>/` sibling, moves
the new one into place, then deletes the old. A process killed with SIGKILL can leave:

- a `.partial-` sibling (killed while writing, or after the last rename): removed;
- an `.old-` sibling beside a complete `destination` (killed before or after the swap): removed;
- an `.old-` sibling and no `destination` (killed between the two renames): the swap is finished
  from the `.partial-` sibling the `.old-` one names if that dataset is complete, else the old
  dataset is restored; then both siblings are removed.

`recover_interrupted` does this for siblings whose owner is certainly gone; the writers call it
before they write, `read_info` before it opens a dataset (so a reader also clears what a dead
writer left beside a complete one). A sibling whose owner may still run, runs on another host or
is not recorded yet is left alone.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from svae_lab.provenance import process_gone, process_tags

OWNER_FILE = ".owner.json"
"""In a sibling: `provenance.process_tags()` of the process that made it (an `.old-` one also
names, under `NEW_KEY`, the `.partial-` sibling whose dataset replaces it)."""
CONTENT = "dataset"
"""In a sibling: the dataset folder it holds."""
NEW_KEY = "svae_lab.replaced_by"


def new_sibling(destination: Path, kind: str, **owner: str) -> Path:
    """A new empty hidden sibling `.<name>.<kind>-<random>` of `destination`, owned by this
    process (`owner`: more entries for its `OWNER_FILE`)."""
    sibling = Path(tempfile.mkdtemp(prefix=f".{destination.name}.{kind}-", dir=destination.parent))
    (sibling / OWNER_FILE).write_text(json.dumps({**process_tags(), **owner}))
    return sibling


def move_into_place(partial: Path, destination: Path) -> None:
    """Put `partial / CONTENT` at `destination`. A non-empty `destination` moves aside whole first
    and is deleted after, so `destination` is at every moment the old dataset, the new one, or
    (between two renames) missing with both recorded in siblings."""
    if destination.is_dir() and any(destination.iterdir()):
        old = new_sibling(destination, "old", **{NEW_KEY: partial.name})
        os.replace(destination, old / CONTENT)
        os.replace(partial / CONTENT, destination)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(partial / CONTENT, destination)  # onto nothing, or an empty folder


def _dead_owner(sibling: Path) -> dict[str, Any] | None:
    """The owner recorded in `sibling` if that process is certainly gone, else None."""
    try:
        owner = json.loads((sibling / OWNER_FILE).read_text())
    except (OSError, ValueError):
        return None  # being created, or not ours
    return owner if isinstance(owner, dict) and process_gone(owner) else None


def _holds_a_folder(destination: Path) -> bool:
    return destination.is_dir() and any(destination.iterdir())


def recover_interrupted(destination: Path) -> list[Path]:
    """Finish or undo the swap of a writer of `destination` killed during it, and remove the
    siblings that dead writers left behind. Returns the siblings removed."""
    destination = destination.absolute()
    removed = []
    for old in sorted(destination.parent.glob(f".{destination.name}.old-*")):
        owner = _dead_owner(old)
        if owner is None:
            continue
        if (old / CONTENT).is_dir() and not _holds_a_folder(destination):
            partial = str(owner.get(NEW_KEY, ""))
            new = destination.parent / partial / CONTENT
            complete = (
                partial.startswith(f".{destination.name}.partial-")
                and Path(partial).name == partial
                and (new / "dataset.json").is_file()
            )
            try:
                os.replace(new if complete else old / CONTENT, destination)
            except OSError:
                continue  # recovered by another process meanwhile, or not ours to fill
        shutil.rmtree(old, ignore_errors=True)
        removed.append(old)
    # after the `.old-` siblings: a complete new dataset may be needed to finish a swap
    for partial in sorted(destination.parent.glob(f".{destination.name}.partial-*")):
        if _dead_owner(partial) is not None:
            shutil.rmtree(partial, ignore_errors=True)
            removed.append(partial)
    return removed
