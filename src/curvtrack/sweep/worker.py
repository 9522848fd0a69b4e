"""What a worker process runs: a batch of resolved configs, one summary row each.

Kept free of pandas and plotting so that spawned workers start quickly.
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Mapping, Sequence
from typing import Any

from curvtrack.config import config_from_dict, run_track

__all__ = ["run_batch", "run_one", "watch_parent"]


def run_one(run_id: str, config: Mapping[str, Any]) -> dict[str, Any]:
    """One run as a results row. A run that raises is a failed row, never a lost sweep."""
    start = time.perf_counter()
    row: dict[str, Any] = {"run_id": run_id, "status": "ok", "error": ""}
    try:
        summary = run_track(config_from_dict(dict(config), origin=run_id)).summary.to_dict()
    except Exception as exc:
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}".splitlines()[0])
    else:
        row.update(summary)
    row["wall_time_s"] = time.perf_counter() - start
    row["config"] = json.dumps(config, sort_keys=True, allow_nan=True)
    return row


def run_batch(batch: Sequence[tuple[str, Mapping[str, Any]]]) -> list[dict[str, Any]]:
    return [run_one(run_id, config) for run_id, config in batch]


def watch_parent(parent: int, interval: float = 0.5) -> None:
    """Worker initializer: exit when the parent process is gone.

    A killed sweep (SIGKILL, a crash) cannot shut its pool down; without this its workers
    would live on as orphans, holding cores and the parent's output pipes.
    """

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(interval)
        os._exit(1)

    threading.Thread(target=watch, name="curvtrack-watch-parent", daemon=True).start()
