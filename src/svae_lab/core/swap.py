"""Put a complete folder (a dataset, a detector bundle, a report) in place of another in one
step, and recover when a process is killed half-way.

    partial = new_sibling(destination, "partial")   # `.<name>.partial-<random>/`
    write_dataset(partial / CONTENT, …)             # `dataset.json` last: it marks it complete
    move_into_place(partial, destination)

A sibling of `destination` holds `OWNER_FILE` (`provenance.process_tags()` of the process that
made it) beside its folder, `CONTENT`, so the owner stays recorded until the folder has left.
Replacing a folder moves the old one aside whole into an `.<name>.old-<random>/` sibling, moves
the new one into place, then deletes the old. Each kind of folder has a marker file, written
last (`dataset.json`, `detector.json`, `report.md`), that says it is complete. A process killed
with SIGKILL can leave:

- a `.partial-` sibling (killed while writing, or after the last rename): removed;
- an `.old-` sibling beside a complete `destination` (killed before or after the swap): removed;
- an `.old-` sibling and no `destination` (killed between the two renames): the swap is finished
  from the `.partial-` sibling the `.old-` one names if its folder is complete, else the old
  folder is restored; then both siblings are removed.

`recover_interrupted` does this for siblings whose owner is certainly gone; the writers call it
before they write (`svae_lab.core.outputs.replace_folder`, `DatasetWriter`), `read_info` before it
opens a dataset (so a reader also clears what a dead writer left beside a complete one). A
sibling whose owner may still run or runs on another host is left alone.

A sibling without a readable owner file (its writer killed before it recorded itself, or an
owner file cut short) names no owner to ask, so it is taken for abandoned only once nothing in
it has changed for `ABANDONED_AFTER_S`: until then it may belong to a writer that still runs.
An abandoned `.old-` one with no `destination` is restored (which folder replaced it is not
recorded). Nothing else is touched.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from svae_lab.core.provenance import process_gone, process_tags

OWNER_FILE = ".owner.json"
"""In a sibling: `provenance.process_tags()` of the process that made it (an `.old-` one also
names, under `NEW_KEY`, the `.partial-` sibling whose dataset replaces it)."""
CONTENT = "dataset"
"""In a sibling: the folder it holds (named so for every kind, as the first writers named it)."""
NEW_KEY = "svae_lab.replaced_by"


def new_sibling(destination: Path, kind: str, **owner: str) -> Path:
    """A new empty hidden sibling `.<name>.<kind>-<random>` of `destination`, owned by this
    process (`owner`: more entries for its `OWNER_FILE`)."""
    sibling = Path(tempfile.mkdtemp(prefix=f".{destination.name}.{kind}-", dir=destination.parent))
    try:
        (sibling / OWNER_FILE).write_text(json.dumps({**process_tags(), **owner}))
    except BaseException:  # a full disk: no empty sibling is left behind
        shutil.rmtree(sibling, ignore_errors=True)
        raise
    return sibling


def move_into_place(partial: Path, destination: Path) -> None:
    """Put `partial / CONTENT` at `destination`. A non-empty `destination` moves aside whole first
    and is deleted after, so `destination` is at every moment the old folder, the new one, or
    (between two renames) missing with both recorded in siblings."""
    if destination.is_dir() and any(destination.iterdir()):
        old = new_sibling(destination, "old", **{NEW_KEY: partial.name})
        os.replace(destination, old / CONTENT)
        try:
            os.replace(partial / CONTENT, destination)
        except BaseException:
            os.replace(old / CONTENT, destination)  # the old one back: a failure changes nothing
            shutil.rmtree(old, ignore_errors=True)
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(partial / CONTENT, destination)  # onto nothing, or an empty folder


ABANDONED_AFTER_S = 3600.0
"""How long a sibling without a readable owner must have been left unchanged to be recovered."""


def _quiet(folder: Path) -> bool:
    """Whether nothing in `folder`, itself included, changed in the last `ABANDONED_AFTER_S`."""
    since = time.time() - ABANDONED_AFTER_S
    try:
        return all(path.lstat().st_mtime < since for path in (folder, *folder.rglob("*")))
    except OSError:
        return False  # changing under us


def _dead_owner(sibling: Path) -> dict[str, Any] | None:
    """The owner recorded in `sibling` if that process is certainly gone, `{}` if none is
    recorded and the sibling is abandoned (module docstring), else None."""
    try:
        owner = json.loads((sibling / OWNER_FILE).read_text())
    except (OSError, ValueError):
        owner = None  # being created, or cut short
    if isinstance(owner, dict):
        return owner if process_gone(owner) else None
    return {} if _quiet(sibling) else None


def _holds_a_folder(destination: Path) -> bool:
    return destination.is_dir() and any(destination.iterdir())


def _siblings(destination: Path) -> list[str]:
    """The names of the hidden folders `.<name>.…` beside `destination`: one listing."""
    prefix = f".{destination.name}."
    try:
        with os.scandir(destination.parent) as entries:
            return sorted(
                entry.name
                for entry in entries
                if entry.name.startswith(prefix) and entry.is_dir(follow_symlinks=False)
            )
    except FileNotFoundError:
        return []


def recover_interrupted(destination: Path, marker: str = "dataset.json") -> list[Path]:
    """Finish or undo the swap of a writer of `destination` killed during it, and remove the
    siblings that dead writers left behind. `marker` is the file a complete folder of this kind
    holds. Returns the siblings removed."""
    destination = destination.absolute()
    names = _siblings(destination)
    if not names:
        return []
    prefix = f".{destination.name}."
    kinds = {name: name[len(prefix) :] for name in names}
    removed = []
    for old in (destination.parent / name for name, kind in kinds.items() if kind[:4] == "old-"):
        owner = _dead_owner(old)
        if owner is None:
            continue
        if (old / CONTENT).is_dir() and not _holds_a_folder(destination):
            partial = str(owner.get(NEW_KEY, ""))
            new = destination.parent / partial / CONTENT
            complete = (
                partial.startswith(f"{prefix}partial-")
                and Path(partial).name == partial
                and (new / marker).is_file()
            )
            try:
                os.replace(new if complete else old / CONTENT, destination)
            except OSError:
                continue  # recovered by another process meanwhile, or not ours to fill
        shutil.rmtree(old, ignore_errors=True)
        removed.append(old)
    # after the `.old-` siblings: a complete new folder may be needed to finish a swap
    for name, kind in kinds.items():
        sibling = destination.parent / name
        if kind.startswith("partial-") and sibling.is_dir() and _dead_owner(sibling) is not None:
            shutil.rmtree(sibling, ignore_errors=True)
            removed.append(sibling)
    return removed
