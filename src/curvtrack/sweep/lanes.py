"""The fast lane of a sweep: the fast engine's runs as arrays, on threads of this process.

A study's runs that vary tracker values only (:class:`~curvtrack.sweep.study.QuickRuns`)
need no config object and no worker process: each path's runs become one settings matrix,
cut into chunks that the compiled loop runs on ``workers`` threads (it holds no lock), and
the outcomes of the chunks finished become summary columns by array arithmetic, a lane at
a time when they are stored. Nothing here is per run
in Python but the run ids and the runs the fast engine leaves to the reference (done
here, one by one, and marked so).

Finished chunks are written to the store at least every ``part_seconds``, and at once on
Ctrl-C, so an interruption loses only the chunks in flight.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from curvtrack.sweep.store import ResultsStore
from curvtrack.sweep.study import QuickRuns

__all__ = ["Lane", "LaneRunner", "chunk_size", "first_chunk_size", "lanes_of"]


@dataclass(frozen=True, kw_only=True)
class Lane:
    """The fast engine's pending runs of one quick block."""

    block: QuickRuns
    setup: tuple[Any, Any]  # the mechanism and the path (see ``worker.fast_setup``)
    positions: np.ndarray  # the runs' positions in the block
    settings: np.ndarray  # their rows of the settings matrix
    #: Positions whose run came earlier in the study (found once the run ids are made,
    #: after the lane was queued): they run, but their rows are not stored.
    repeated: set[int] = field(default_factory=set)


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
    from curvtrack.fast import kernel_path, settings_matrix

    setup = fast_setup(block.template.resolved)
    if setup is None or not positions:
        return None, list(positions)
    arm, path, lam0, mu0, margin, err0 = setup
    kernel_path(path)  # here, not first in the threads (it fills the path's memo)
    chosen = np.asarray(positions, dtype=np.int64)
    every = len(positions) == len(block.rows)  # positions are increasing: all of them
    tracker = {
        key: column if every else [column[j] for j in positions]
        for key, column in block.tracker.items()
    }
    settings = settings_matrix(tracker, lam0, mu0)
    take = (margin > settings[:, k.S_BOUNDARY]) & ~(err0 > settings[:, k.S_LIMIT_E])
    lane = Lane(block=block, setup=(arm, path), positions=chosen[take], settings=settings[take])
    return (lane if len(lane.positions) else None), chosen[~take].tolist()


def chunk_size(runs: int, workers: int, remaining: int | None = None) -> int:
    """Runs a chunk: enough that a chunk's overheads (some 200 us of array work in this
    thread) are small against its runs (about 50 us each), few enough that every thread
    gets eight chunks or more and Ctrl-C waits little. With ``remaining`` (the runs not yet
    queued, this chunk's included), chunks shrink towards the end of the sweep, to a
    quarter of what is left for each thread: runs differ in length, and the last
    chunk's thread should not run alone for long."""
    size = max(32, min(2000, math.ceil(runs / (8 * workers))))
    if remaining is None:
        return size
    return max(min(size, 16), min(size, math.ceil(remaining / (4 * workers))))


def first_chunk_size(runs: int, workers: int) -> int:
    """Runs in the first chunk of each thread: a fifth of the sweep's runs for each of two
    threads (at most 2,000), so that the chunks outlast the work this thread still does on
    the study after queueing them (its run ids and the table's design columns). A thread
    that finishes a chunk while this one runs Python waits for the interpreter lock (up
    to the switch interval, 5 ms) before it can take the next: with eight chunks a
    thread from the start, a 1,000-run sweep took 2-3 ms longer (A/B, 100 alternated
    sweeps)."""
    return max(1, min(2000, math.ceil(runs / (2.5 * workers))))


@functools.cache
def _threads(workers: int) -> ThreadPoolExecutor:
    """The threads that run the compiled loop, kept for the process (starting and joining
    them for each sweep costs more than a small sweep's last chunk)."""
    return ThreadPoolExecutor(max_workers=workers, thread_name_prefix="curvtrack-lane")


class LaneRunner:
    """Runs lanes on ``workers`` threads as they are submitted, while the caller goes on
    (expanding the rest of its study); stores the rows of finished chunks in order.

    Use it as a context manager: on leaving, chunks not started are cancelled and every
    finished chunk is stored, also on Ctrl-C.
    """

    def __init__(
        self,
        *,
        workers: int,
        store: ResultsStore,
        bar: Any,
        reference: Callable[[str, Mapping[str, Any]], dict[str, Any]],
        expected: int,
        part_seconds: float = 0.5,
    ) -> None:
        self.workers = workers
        self.bar = bar
        self.reference = reference
        self.expected = expected
        self.queued = 0
        self.chunks = 0
        self.pending = _Pending(store, part_seconds)
        self.queue: deque[tuple[Lane, slice, Future[tuple[np.ndarray, float]]]] = deque()
        self._starts = threading.Semaphore(0)  # released as each chunk enters the loop

    def __enter__(self) -> LaneRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        for _, _, future in self.queue:
            future.cancel()
        # The chunks running finish; those that finished are kept.
        wait([future for _, _, future in self.queue])
        while self.queue:
            lane, part, future = self.queue.popleft()
            if not future.cancelled() and future.exception() is None:
                self._take(lane, part, future)
        self.pending.flush()

    @property
    def stored(self) -> int:
        return self.pending.stored

    def submit(self, lane: Lane) -> None:
        """Queue every chunk of ``lane``."""
        threads = _threads(self.workers)
        start, runs = 0, len(lane.positions)
        while start < runs:
            remaining = max(self.expected - self.queued, runs - start)
            size = chunk_size(self.expected, self.workers, remaining)
            if self.chunks < self.workers:  # and every thread gets a part of the lane
                first = max(size, first_chunk_size(self.expected, self.workers))
                size = min(first, math.ceil(runs / self.workers))
            part = slice(start, start + size)
            future = threads.submit(_timed, lane, part, self._starts)
            self.queue.append((lane, part, future))
            self.chunks += 1
            start += size
            self.queued += len(lane.positions[part])

    def started(self, timeout: float = 0.01) -> None:
        """Wait (at most ``timeout``) until as many chunks as there are threads have
        entered the compiled loop (at once after the first time: the threads are busy).

        A thread needs the interpreter lock to start a chunk, and this thread, going on
        with the study's Python, would give it up only at the switch interval (5 ms).
        """
        for _ in range(min(self.workers, len(self.queue))):
            if not self._starts.acquire(timeout=timeout):
                return

    def poll(self) -> None:
        """Store the chunks finished so far (in order), without waiting."""
        while self.queue and self.queue[0][2].done():
            self._take(*self.queue.popleft())

    def finish(self) -> int:
        """Wait for every queued chunk; return the rows stored (the last ones held in
        memory, for the sweep's table: see ``ResultsStore.hold``)."""
        while self.queue:
            self._take(*self.queue.popleft())
        self.pending.flush(hold=True)
        return self.pending.stored

    def _take(self, lane: Lane, part: slice, future: Future[tuple[np.ndarray, float]]) -> None:
        out, seconds = future.result()
        finished, rows = _finished(lane, part, out, seconds, self.reference)
        self.pending.add(finished, rows)
        self.bar.update((0 if finished is None else len(finished.positions)) + len(rows))


def _timed(lane: Lane, part: slice, starts: threading.Semaphore) -> tuple[np.ndarray, float]:
    from curvtrack.fast import run_matrix

    start = time.perf_counter()
    arm, path = lane.setup
    out = run_matrix(arm, path, lane.settings[part], starts.release)
    return out, time.perf_counter() - start


@dataclass(frozen=True, kw_only=True)
class _Finished:
    """The runs of a chunk that the fast engine finished: their outcomes, kept as arrays
    until the rows are stored (the summaries of many chunks are then made at once)."""

    lane: Lane
    positions: np.ndarray  # the runs' positions in the lane's block
    settings: np.ndarray  # their rows of the settings matrix
    out: np.ndarray  # their rows of outcomes
    wall_time: np.ndarray  # each run's wall time: its chunk's, shared by its runs


class _Pending:
    """Finished rows not yet in the store: written as one part at least every
    ``seconds`` (a part a chunk would cost more than the chunk at small chunks)."""

    def __init__(self, store: ResultsStore, seconds: float) -> None:
        self.store, self.seconds = store, seconds
        self.finished: list[_Finished] = []
        self.rows: list[dict[str, Any]] = []
        self.since = time.perf_counter()
        self.stored = 0

    def add(self, finished: _Finished | None, rows: list[dict[str, Any]]) -> None:
        if finished is not None:
            self.finished.append(finished)
        self.rows.extend(rows)
        if time.perf_counter() - self.since >= self.seconds:
            self.flush()

    def flush(self, hold: bool = False) -> None:
        if self.finished:
            merged = _columns(self.finished)
            if hold:
                self.store.hold(merged)
            else:
                self.store.append_columns(merged)
            self.stored += len(merged["run_id"])
        if self.rows:
            self.store.append(self.rows)
            self.stored += len(self.rows)
        self.finished, self.rows = [], []
        self.since = time.perf_counter()


def _concat(parts: list[Any]) -> Any:
    if isinstance(parts[0], np.ndarray):
        return np.concatenate(parts)
    return [v for part in parts for v in part]


def _finished(
    lane: Lane,
    part: slice,
    out: np.ndarray,
    seconds: float,
    reference: Callable[[str, Mapping[str, Any]], dict[str, Any]],
) -> tuple[_Finished | None, list[dict[str, Any]]]:
    """A chunk's runs that the fast engine finished, and the reference's rows of the runs
    it left (an initial pose or a step it does not handle)."""
    from curvtrack import _kernel as k

    block = lane.block
    settings = lane.settings[part]
    positions = lane.positions[part]
    wall_time = seconds / max(len(positions), 1)
    if lane.repeated:
        first = np.array([j not in lane.repeated for j in positions.tolist()], dtype=bool)
        settings, out, positions = settings[first], out[first], positions[first]
    ok = out[:, k.R_STATUS] == k.OK
    left = positions[~ok].tolist()
    if not ok.all():
        settings, out, positions = settings[ok], out[ok], positions[ok]
    rows = [reference(block.run_ids[j], block.config(j)) for j in left]
    if not len(positions):
        return None, rows
    finished = _Finished(
        lane=lane,
        positions=positions,
        settings=settings,
        out=out,
        wall_time=np.full(len(positions), wall_time),
    )
    return finished, rows


def _columns(finished: list[_Finished]) -> dict[str, Any]:
    """The rows of finished runs, in order, as columns: the summaries of each lane's
    consecutive runs made at once (array arithmetic: row by row the same bits; a chunk's
    own would cost some 60 us a chunk, a tenth of a small sweep's Python)."""
    from curvtrack.fast import summary_columns

    groups: list[list[_Finished]] = []
    for item in finished:
        if groups and groups[-1][0].lane is item.lane:
            groups[-1].append(item)
        else:
            groups.append([item])
    parts: list[dict[str, Any]] = []
    for group in groups:
        lane = group[0].lane
        arm, path = lane.setup
        positions = _concat([f.positions for f in group])
        settings = np.concatenate([f.settings for f in group])
        out = np.concatenate([f.out for f in group])
        n = len(positions)
        run_ids = lane.block.run_ids
        columns: dict[str, Any] = {
            "run_id": [run_ids[j] for j in positions.tolist()],
            "status": ["ok"] * n,
            "error": [""] * n,
        }
        columns.update(summary_columns(arm, path, settings, out))
        columns["engine"] = ["fast"] * n
        columns["wall_time_s"] = _concat([f.wall_time for f in group])
        parts.append(columns)
    if len(parts) == 1:
        return parts[0]
    return {key: _concat([c[key] for c in parts]) for key in parts[0]}
