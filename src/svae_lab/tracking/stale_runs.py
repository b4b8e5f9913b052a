"""Runs left RUNNING by a process that was killed: found by their host and process tags
(`svae_lab.core.provenance`) and closed as KILLED, by the next sweep at its start
(`svae_lab.training.sweep`) and by the next plain run (`svae_lab.train`), so that nothing stays
RUNNING forever.

    close_stale_runs(client, experiment_id, by="a later sweep")
"""

from __future__ import annotations

import socket

from mlflow.tracking import MlflowClient

from svae_lab.core.provenance import process_gone
from svae_lab.tracking.store import retry

KILLED_TAG = "svae_lab.killed"
"""The tag that says why a run was closed as KILLED."""


def stale_runs(client: MlflowClient, experiment_id: str) -> list:
    """RUNNING runs of the experiment whose process is gone (killed, or its machine rebooted)."""
    running = client.search_runs(
        [experiment_id],
        filter_string=(
            f"attributes.status = 'RUNNING' and tags.`svae_lab.host` = '{socket.gethostname()}'"
        ),
        max_results=50000,
    )
    return [run for run in running if process_gone(run.data.tags)]


def mark_killed(client: MlflowClient, runs: list, reason: str) -> None:
    """Close `runs` as KILLED, saying why in their `svae_lab.killed` tag."""
    for run in runs:
        retry(lambda r=run: client.set_tag(r.info.run_id, KILLED_TAG, reason))
        retry(lambda r=run: client.set_terminated(r.info.run_id, "KILLED"))


def close_stale_runs(client: MlflowClient, experiment_id: str, by: str) -> list:
    """Mark KILLED the RUNNING runs of the experiment whose process is gone (`by` names what
    found them, for their `svae_lab.killed` tag), and say so in one line. Returns them."""
    stale = stale_runs(client, experiment_id)
    if stale:
        names = ", ".join(run.info.run_name or run.info.run_id for run in stale)
        mark_killed(client, stale, f"its process was gone when {by} started")
        print(f"[svae_lab] marked KILLED {len(stale)} RUNNING runs whose process is gone: "
              f"{names}", flush=True)  # fmt: skip
    return stale
