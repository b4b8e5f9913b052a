"""Hidden siblings of a dataset as a writer killed at each point of its swap leaves them, for the
tests of `svae_lab.core.swap` and of what recovers them (the benchmark cache, importers,
bundles)."""

import json
import os
import subprocess
import sys
import time

from runlog_factory import make_dataset
from svae_lab.core.provenance import process_tags
from svae_lab.core.robot import load_robot
from svae_lab.core.swap import ABANDONED_AFTER_S, CONTENT, NEW_KEY, OWNER_FILE

ROBOT = load_robot("terrasentia")


def dead_owner(**more: str) -> dict[str, str]:
    """The process tags of a process of this host that has ended."""
    ended = subprocess.Popen([sys.executable, "-c", ""])
    ended.wait()
    return {**process_tags(), "svae_lab.pid": str(ended.pid), **more}


def sibling(parent, name, dataset_runs, owner):
    """A hidden sibling `name` holding `owner` and, if `dataset_runs`, a dataset of that many."""
    folder = parent / name
    folder.mkdir()
    (folder / OWNER_FILE).write_text(json.dumps(owner))
    if dataset_runs:
        make_dataset(folder / CONTENT, ROBOT, n_runs=dataset_runs, n_steps=12)
    return folder


def interrupted(tmp_path, state, owner=None, name="dataset"):
    """`DEST` (`tmp_path / name`) and its siblings as a writer replacing a 2-run dataset by a
    3-run one leaves them when killed at `state`."""
    destination = tmp_path / name
    old, partial = f".{name}.old-k1", f".{name}.partial-k1"
    owner = owner or dead_owner(**{NEW_KEY: partial})
    if state == "before the swap":  # `.old-` made, nothing moved yet
        make_dataset(destination, ROBOT, n_runs=2, n_steps=12)
        sibling(tmp_path, old, 0, owner)
        sibling(tmp_path, partial, 3, owner)
    elif state == "between the renames":  # the old one moved aside, the new one not yet in
        sibling(tmp_path, old, 2, owner)
        sibling(tmp_path, partial, 3, owner)
    elif state == "between the renames, no new dataset":
        sibling(tmp_path, old, 2, owner)
    elif state == "after the swap":  # the new one in place, the old one not deleted yet
        make_dataset(destination, ROBOT, n_runs=3, n_steps=12)
        sibling(tmp_path, old, 2, owner)
        sibling(tmp_path, partial, 0, owner)
    return destination


KILL_POINTS = [  # (state, how many runs the dataset then has)
    ("before the swap", 2),
    ("between the renames", 3),  # the new dataset was complete: the swap is finished
    ("between the renames, no new dataset", 2),  # the old one is restored
    ("after the swap", 3),
]


def age(folder, seconds=ABANDONED_AFTER_S + 60):
    """Make `folder` and everything in it look unchanged for `seconds`."""
    then = time.time() - seconds
    for path in sorted(folder.rglob("*"), reverse=True) + [folder]:
        os.utime(path, (then, then), follow_symlinks=False)
    return folder
