"""The fast lane of a sweep: the fast engine's runs as arrays, on threads of this process.

A study's runs that vary tracker values only (:class:`~curvtrack.sweep.study.QuickRuns`)
need no config object and no worker process: each path's runs become one settings matrix,
cut into chunks that the compiled loop runs on ``workers`` threads (it holds no lock), and
each chunk's outcomes become summary columns by array arithmetic. Nothing here is per run
in Python but the run ids, the config texts and the runs the fast engine leaves to the
reference (done here, one by one, and marked so).

Finished chunks are written to the store at least every ``part_seconds``, and at once on
Ctrl-C, so an interruption loses only the chunks in flight.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from curvtrack.sweep.store import ResultsStore
from curvtrack.sweep.study import QuickRuns

__all__ = ["Lane", "lanes_of", "run_lanes"]


@dataclass(frozen=True, kw_only=True)
class Lane:
    """The fast engine's pending runs of one quick block."""

    block: QuickRuns
    setup: tuple[Any, ...]  # mechanism, path, lam0, mu0 (see ``worker.fast_setup``)
    positions: np.ndarray  # the runs' positions in the block
    settings: np.ndarray  # their rows of the settings matrix


def lanes_of(
    block: QuickRuns,
    positions: Sequence[int],
    fast_setup: Callable[[Mapping[str, Any]], tuple[Any, ...] | None],
) -> tuple[Lane | None, list[int]]:
    """The lane of ``block``'s runs at ``positions`` that the fast engine takes, and the
    positions it leaves to the reference: all of them when it cannot run the block's
    mechanism and path, else those that fail a check of ``build_run`` that depends on the
    settings (the reference reports it)."""
    from curvtrack import _kernel as k
    from curvtrack.fast import settings_matrix

    setup = fast_setup(block.template.resolved)
    if setup is None or not positions:
        return None, list(positions)
    arm, path, lam0, mu0, margin, err0 = setup
    chosen = np.asarray(positions, dtype=np.int64)
    tracker = {key: [column[j] for j in positions] for key, column in block.tracker.items()}
    settings = settings_matrix(tracker, lam0, mu0)
    take = (margin > settings[:, k.S_BOUNDARY]) & ~(err0 > settings[:, k.S_LIMIT_E])
    lane = Lane(block=block, setup=(arm, path), positions=chosen[take], settings=settings[take])
    return (lane if len(lane.positions) else None), chosen[~take].tolist()


def _chunks(lanes: Sequence[Lane], size: int) -> Iterator[tuple[Lane, slice]]:
    for lane in lanes:
        for start in range(0, len(lane.positions), size):
            yield lane, slice(start, start + size)


def chunk_size(runs: int, workers: int) -> int:
    """Runs a chunk: enough that a chunk's overheads are small against its runs (about
    50 us each), few enough that every thread gets several chunks and Ctrl-C waits little."""
    return max(16, min(2000, math.ceil(runs / (4 * workers))))


def run_lanes(
    lanes: Sequence[Lane],
    *,
    workers: int,
    store: ResultsStore,
    bar: Any,
    reference: Callable[[str, Mapping[str, Any]], dict[str, Any]],
    part_seconds: float = 0.5,
) -> int:
    """Run every lane's runs; return how many rows were stored."""
    from curvtrack.fast import run_matrix

    total = sum(len(lane.positions) for lane in lanes)
    if not total:
        return 0
    size = chunk_size(total, workers)
    pending = _Pending(store, part_seconds)
    chunks = _chunks(lanes, size)
    in_flight: deque[tuple[Lane, slice, Future[tuple[np.ndarray, float]]]] = deque()

    def timed(lane: Lane, part: slice) -> tuple[np.ndarray, float]:
        start = time.perf_counter()
        arm, path = lane.setup
        out = run_matrix(arm, path, lane.settings[part])
        return out, time.perf_counter() - start

    executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="curvtrack-lane")
    try:
        while True:
            while len(in_flight) < 2 * workers:
                item = next(chunks, None)
                if item is None:
                    break
                lane, part = item
                in_flight.append((lane, part, executor.submit(timed, lane, part)))
            if not in_flight:
                break
            lane, part, future = in_flight.popleft()
            out, seconds = future.result()
            rows = _rows(lane, part, out, seconds, reference)
            pending.add(rows)
            bar.update(len(lane.positions[part]))
    finally:
        for _, _, future in in_flight:
            future.cancel()
        executor.shutdown(wait=True, cancel_futures=True)
        pending.flush()  # what was finished, also on Ctrl-C
    return pending.stored


class _Pending:
    """Finished rows not yet in the store: written as one part at least every
    ``seconds`` (a part a chunk would cost more than the chunk at small chunks)."""

    def __init__(self, store: ResultsStore, seconds: float) -> None:
        self.store, self.seconds = store, seconds
        self.columns: list[dict[str, Any]] = []
        self.rows: list[dict[str, Any]] = []
        self.since = time.perf_counter()
        self.stored = 0

    def add(self, found: tuple[dict[str, Any], list[dict[str, Any]]]) -> None:
        columns, rows = found
        if len(columns["run_id"]):
            self.columns.append(columns)
        self.rows.extend(rows)
        if time.perf_counter() - self.since >= self.seconds:
            self.flush()

    def flush(self) -> None:
        if self.columns:
            merged = {key: _concat([c[key] for c in self.columns]) for key in self.columns[0]}
            self.store.append_columns(merged)
            self.stored += len(merged["run_id"])
        if self.rows:
            self.store.append(self.rows)
            self.stored += len(self.rows)
        self.columns, self.rows = [], []
        self.since = time.perf_counter()


def _concat(parts: list[Any]) -> Any:
    if isinstance(parts[0], np.ndarray):
        return np.concatenate(parts)
    return [v for part in parts for v in part]


def _rows(
    lane: Lane,
    part: slice,
    out: np.ndarray,
    seconds: float,
    reference: Callable[[str, Mapping[str, Any]], dict[str, Any]],
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """A chunk's rows: the fast engine's as columns, and the reference's rows of the runs
    it left (an initial pose or a step it does not handle)."""
    from curvtrack import _kernel as k
    from curvtrack.fast import summary_columns

    block = lane.block
    arm, path = lane.setup
    settings = lane.settings[part]
    positions = lane.positions[part]
    ok = out[:, k.R_STATUS] == k.OK
    left = positions[~ok].tolist()
    if not ok.all():
        settings, out, positions = settings[ok], out[ok], positions[ok]
    found = summary_columns(arm, path, settings, out)
    take = positions.tolist()
    n = len(take)
    columns: dict[str, Any] = {
        "run_id": [block.run_ids[j] for j in take],
        "status": ["ok"] * n,
        "error": [""] * n,
    }
    columns.update(found)
    columns["engine"] = ["fast"] * n
    columns["wall_time_s"] = np.full(n, seconds / max(len(positions) + len(left), 1))
    columns["config"] = [block.config_text(j) for j in take]
    rows = [reference(block.run_ids[j], block.config(j)) for j in left]
    return columns, rows
