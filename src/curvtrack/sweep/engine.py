"""The sweep engine: run every setting of a study on every path, in parallel, resumably.

The runs that vary tracker values only take the fast lane (:mod:`~.lanes`): settings
matrices run by the compiled loop on threads of this process while the study expands.
Every other run goes to worker processes in batches sized so that one task takes a
fraction of a second, not one run per task. Finished work is appended to the store as it
comes back, so an interruption loses only the work in flight; running the same study
again skips every run whose resolved config (its ``run_id``) is already stored.
"""

from __future__ import annotations

import functools
import gc
import itertools
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from datetime import UTC, datetime
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from curvtrack import __version__
from curvtrack._cpus import available_cpus, require_workers
from curvtrack._signals import InterruptHeld
from curvtrack.config import require_file_path
from curvtrack.sweep.designs import WorkerLost
from curvtrack.sweep.lanes import Lane, LaneRunner, lanes_of
from curvtrack.sweep.store import ResultsStore, column_array, table_frame
from curvtrack.sweep.study import METRICS, RUN_COLUMNS, Expansion, QuickRuns, Study, load_study
from curvtrack.sweep.worker import (
    ENGINES,
    cached_fast_setup,
    children_ignore_sigint,
    ready,
    run_batch,
    run_one,
    start_worker,
)

__all__ = [
    "POOL_STARTUP_S",
    "SweepOutcome",
    "close_pool",
    "default_workers",
    "materialize",
    "run",
    "run_study",
    "start_pool",
]

_INT_METRICS = ("steps", "corrections", "corrections_lambda", "corrections_mu", "switches")


def default_workers() -> int:
    """Workers of a sweep by default: one for each CPU this process may use."""
    return available_cpus()


@dataclass(frozen=True, kw_only=True)
class SweepOutcome:
    """What a sweep did: its results table, and how many runs it computed this time."""

    results: Any  # the results table, as Arrow (what ``results.parquet`` holds)
    out: Path
    computed: int
    skipped: int  # stored before this call
    interrupted: bool
    repeated: int = 0  # repeats in the design of a setting met before: run once, not stored again

    @functools.cached_property
    def table(self) -> pd.DataFrame:
        """The results table as pandas, as pandas reads ``results.parquet`` (made when
        first asked for: a sweep's product is its files)."""
        return table_frame(self.results)


def _batches(items: Sequence[Any], size: int) -> Iterator[list[Any]]:
    for k in range(0, len(items), size):
        yield list(items[k : k + size])


def _git_commit(folder: Path) -> str | None:
    """The commit checked out in the git work tree holding ``folder``, read from its files
    (``HEAD``, the branch's ref, ``packed-refs``) rather than by running git: a sweep of a
    thousand runs takes less time than starting a process. None outside a work tree."""
    for parent in (folder.resolve(), *folder.resolve().parents):
        dot_git = parent / ".git"
        if dot_git.exists():
            break
    else:
        return None
    try:
        if dot_git.is_file():  # a worktree or submodule: "gitdir: <path>"
            dot_git = (parent / dot_git.read_text().split(":", 1)[1].strip()).resolve()
        head = (dot_git / "HEAD").read_text().strip()
        if not head.startswith("ref:"):
            return head or None  # detached
        ref = head.split(":", 1)[1].strip()
        # A linked worktree keeps its HEAD but shares the refs of the main repository.
        common = dot_git
        if (dot_git / "commondir").is_file():
            common = (dot_git / (dot_git / "commondir").read_text().strip()).resolve()
        for root in (dot_git, common):
            if (root / ref).is_file():
                return (root / ref).read_text().strip() or None
        packed = common / "packed-refs"
        if packed.is_file():
            for line in packed.read_text().splitlines():
                sha, _, name = line.partition(" ")
                if name == ref:
                    return sha
    except (OSError, IndexError):
        return None
    return None


def design_columns(study: Study, expansion: Expansion) -> dict[str, Any]:
    """The columns of the results table that come from the design, as Arrow arrays:
    ``run_id``, ``path``, the varied parameters and ``config`` (each run's resolved
    config's text; the stored rows need not keep it: their ``run_id`` is its hash; empty
    for an invalid config)."""
    import pyarrow as pa

    points = study.points()
    columns: dict[str, Any] = {
        "run_id": pa.array(expansion.run_ids, pa.string()),
        "path": pa.array(expansion.paths, pa.string()),
    }
    for name in study.parameter_names:
        if name not in columns:
            columns[name] = column_array([points[i].get(name) for i in expansion.points])
    columns["config"] = pa.array(expansion.config_texts(), pa.string())
    return columns


#: The type of each column the table always has (for a column no stored row gave).
_TEXT = ("status", "error", "engine", "termination", "config")


def _column_type(name: str) -> Any:
    import pyarrow as pa

    if name in _INT_METRICS:
        return pa.int64()
    if name in _TEXT:
        return pa.string()
    return pa.float64()


def materialize(
    study: Study,
    expansion: Expansion,
    stored: Any,
    design: dict[str, Any] | None = None,
) -> Any:
    """The results table of the current design: one row per run, in design order, as an
    Arrow table (``stored``: :meth:`ResultsStore.load_table`; ``design``:
    :func:`design_columns`, when made already). Runs not stored are ``pending``, with
    their config's error when it is invalid."""
    import pyarrow as pa
    import pyarrow.compute as pc

    columns = dict(design_columns(study, expansion) if design is None else design)
    n = len(expansion.run_ids)
    found: dict[str, Any] = {}
    if stored is not None and stored.num_rows:
        if "config" in stored.column_names:
            stored = stored.drop_columns(["config"])
        # Each run's row among the stored ones (null: not stored).
        index = pc.index_in(columns["run_id"], value_set=stored["run_id"].combine_chunks())
        in_order = (
            stored.num_rows == n
            and index.null_count == 0
            and pc.all(pc.equal(index, pa.array(np.arange(n)))).as_py()
        )
        if not in_order:
            stored = stored.take(index)
        found = {name: stored[name] for name in stored.column_names if name != "run_id"}
    return _assemble(study, expansion, columns, found)


def table_of_held(
    study: Study, expansion: Expansion, held: Mapping[str, Any], design: dict[str, Any]
) -> Any:
    """:func:`materialize` of a new study whose rows are all held, one a run in design
    order (``held``: :meth:`ResultsStore.held_columns`; None when they are not): the
    columns go straight into the table, with no table of stored rows to align first."""
    import pyarrow as pa

    if held["run_id"] != expansion.run_ids:
        return None
    found = {name: pa.array(values) for name, values in held.items() if name != "run_id"}
    return _assemble(study, expansion, dict(design), found)


def _assemble(
    study: Study, expansion: Expansion, columns: dict[str, Any], found: dict[str, Any]
) -> Any:
    """The table of the design's ``columns`` and the stored values ``found`` (a column a
    stored key, a row a run in design order, null where a run is not stored)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    config = columns.pop("config")
    n = len(expansion.run_ids)
    for name in found:
        columns.pop(name, None)  # a stored value wins over the spec's
    status = found.get("status")
    pending = pa.array(np.ones(n, bool)) if status is None else pc.is_null(status)
    if status is None or pc.any(pending).as_py():
        found["status"] = _where(pending, "pending", status)
        errors = pa.array(expansion.errors, pa.string())
        found["error"] = _where(pending, errors, found.get("error"))
        found["engine"] = _where(pending, "", found.get("engine"))
    found["config"] = config
    for name in (*METRICS, "status", "error", "engine", "wall_time_s"):
        kind = _column_type(name)
        values = found.get(name)
        if values is None:
            values = pa.nulls(n, kind)
        elif values.type != kind:
            values = values.cast(kind)
        found[name] = pc.fill_null(values, "") if name in _TEXT and values.null_count else values
    ordered = ["run_id", "path", *study.parameter_names, *RUN_COLUMNS]
    merged = {**columns, **found}
    names = ordered + [c for c in merged if c not in ordered]
    return pa.table({name: merged[name] for name in names})


def _where(condition: Any, value: Any, otherwise: Any) -> Any:
    """``value`` where ``condition`` holds, else ``otherwise`` (a missing column: null)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if otherwise is None:
        otherwise = pa.nulls(len(condition), pa.string())
    elif otherwise.type != pa.string():
        otherwise = otherwise.cast(pa.string())
    return pc.if_else(condition, value, otherwise)


#: What a worker pool costs to start on this kind of machine (spawn, imports, loading the
#: compiled loop), and a first guess of one run's time: a study whose runs would take less
#: than the pool saves runs in this process instead. The environment variable
#: ``CURVTRACK_POOL_STARTUP_S`` overrides it (0: always a pool when ``workers > 1``).
POOL_STARTUP_S = 1.2
_PER_RUN_GUESS_S = 4e-4

#: The pool of the last parallel sweep, kept for the next one in this process.
_POOL: dict[tuple[int, str], ProcessPoolExecutor] = {}
_READY: dict[tuple[int, str], list[Future[int]]] = {}


def close_pool() -> None:
    """Shut the kept worker pool down (its workers exit); the next sweep starts a new one."""
    _READY.clear()
    while _POOL:
        _, executor = _POOL.popitem()
        executor.shutdown(wait=True, cancel_futures=True)


def _discard_pool() -> None:
    _READY.clear()
    while _POOL:
        _, executor = _POOL.popitem()
        if sys.version_info < _CLOSES_BROKEN_QUEUE:
            # Broken, or about to be: a discarded pool's workers may have died of the
            # signal that ended the sweep (SIGTERM to the job's every process).
            _unblock_broken(executor)
        executor.shutdown(wait=False, cancel_futures=True)


#: The first Python whose broken process pool closes its call queue's read end itself
#: (CPython gh-94777, backported in July 2023: Debian's 3.11.2 does not, pyenv's 3.11.7
#: does). Closed by two threads at once, the second close may take a reused descriptor.
_CLOSES_BROKEN_QUEUE = (3, 11, 5)


def _unblock_broken(executor: ProcessPoolExecutor) -> None:
    """Close this process's read end of a discarded pool's call queue, as later Pythons do
    when a pool breaks (:data:`_CLOSES_BROKEN_QUEUE`): a worker killed while the queue's
    feeder thread was writing a batch left it writing forever into a pipe that no process
    read, and the sweep, its finished runs stored and the lost worker reported, hung at
    exit. Closed, the write fails and the thread ends. Only the workers read the queue:
    those alive read their own ends and stop at the pool's shutdown."""
    queue = getattr(executor, "_call_queue", None)
    reader = getattr(queue, "_reader", None)
    if reader is not None:
        reader.close()


def _pool(workers: int, engine: str) -> ProcessPoolExecutor:
    """The kept pool for ``workers`` and ``engine``, or a new one, started at once."""
    key = (workers, engine)
    executor = _POOL.get(key)
    if executor is not None and not getattr(executor, "_broken", False):
        return executor
    _discard_pool()
    # spawn, not fork: the parent may hold threads (tqdm's monitor, BLAS), which fork copies
    # in an undefined state.
    executor = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=get_context("spawn"),
        initializer=start_worker,
        initargs=(os.getpid(), engine),
    )
    # Start every worker now, while the study expands (the first submit starts them all).
    with children_ignore_sigint():
        _READY[key] = [executor.submit(ready) for _ in range(workers)]
    _POOL[key] = executor
    return executor


def start_pool(workers: int | None = None, engine: str = "fast") -> float:
    """Start (or keep) the pool a sweep with ``workers`` would use and wait until every
    worker is ready; return the seconds that took (for the benchmark)."""
    workers = default_workers() if workers is None else require_workers(workers)
    start = time.perf_counter()
    _pool(workers, engine)
    wait(_READY[(workers, engine)])
    return time.perf_counter() - start


def _collector_paused(sweep: Callable[..., SweepOutcome]) -> Callable[..., SweepOutcome]:
    """Run ``sweep`` with Python's cyclic garbage collector off (on again after, if it was).

    A sweep makes many objects that live until it ends (run ids, config texts, the
    design's points, the rows), and each full pass of the collector walks all of them and
    every module's: about 3 ms of a 1,000-run sweep in a process that has run others,
    more the larger the sweep. Reference counting still frees nearly everything at once;
    the few cycles (an exception's traceback) wait for the end of the sweep.
    """

    @functools.wraps(sweep)
    def paused(*args: Any, **kwargs: Any) -> SweepOutcome:
        enabled = gc.isenabled()
        gc.disable()
        try:
            return sweep(*args, **kwargs)
        finally:
            if enabled:
                gc.enable()

    return paused


@_collector_paused
def run_study(
    study: Study,
    *,
    workers: int | None = None,
    out: Path | None = None,
    fresh: bool = False,
    progress: bool | None = None,
    batch_seconds: float = 0.25,
    runner: Callable[[Sequence[tuple[str, Any]]], list[dict[str, Any]]] = run_batch,
    engine: str = "fast",
) -> SweepOutcome:
    """Run ``study``; see :func:`run` for the arguments.

    The runs that vary tracker values only go to the fast engine on ``workers`` threads
    of this process (:mod:`curvtrack.sweep.lanes`). The others (and every run, with the
    reference engine or another ``runner``) go to worker processes in batches; with
    more than one worker, when they would save less time than starting a pool costs
    (:data:`POOL_STARTUP_S`) they run in this process, unless a pool is kept from an
    earlier sweep; a pool started stays for the next sweep (:func:`close_pool` ends it).
    """
    if not isinstance(study, Study):
        raise TypeError(f"`study` must be a Study (see load_study), but got {study!r}.")
    if engine not in ENGINES:
        raise ValueError(f"`engine` must be one of {ENGINES}, but got {engine!r}.")
    fast_lane = engine == "fast" and runner is run_batch
    if runner is run_batch:
        runner = functools.partial(run_batch, engine=engine)
    workers = default_workers() if workers is None else require_workers(workers)
    out = Path("runs") / study.name if out is None else Path(out)
    total = len(study.points()) * len(study.paths)  # a design too large fails here
    store = ResultsStore(out)
    if fresh:
        store.clear()
    started = datetime.now(UTC)
    startup = float(os.environ.get("CURVTRACK_POOL_STARTUP_S", POOL_STARTUP_S))
    # Runs whose settings vary more than tracker values go to worker processes; start
    # them now, while the study expands, when they will pay for themselves.
    all_slow = not fast_lane or any(
        not name.startswith("tracker.") for name in study.parameter_names
    )
    if all_slow and _use_pool(total, workers, engine, startup):
        _pool(workers, engine)
    done: set[str] = set() if fresh else store.done_ids()  # fresh: the store was cleared
    seen: set[str] = set()
    show = sys.stderr.isatty() if progress is None else progress
    from tqdm import tqdm

    bar = tqdm(
        total=max(total - len(done), 0),
        disable=not show,
        unit="run",
        desc=study.name,
        smoothing=0.1,
    )
    # The study expands a chunk at a time, each chunk's fast runs queued on the threads
    # at once: the first runs start after a few hundred settings, not the whole study.
    chunks = study.iter_columns(_EXPAND_CHUNK, first=_EXPAND_FIRST)
    parts: list[Expansion] = []
    design: dict[str, Any] | None = None
    slow: list[tuple[str, Mapping[str, Any]]] = []
    invalid = 0
    skipped = [0, 0]  # runs left out as stored already, and as repeated, as they are met
    interrupted = False
    batch_size = 1
    try:
        with LaneRunner(
            workers=workers, store=store, bar=bar, reference=run_one, expected=total
        ) as lanes:
            for chunk in chunks:
                parts.append(chunk)
                invalid += _queue_chunk(
                    chunk, done, seen, lanes if fast_lane else None, slow, store, skipped
                )
                lanes.poll()
            # While the threads finish: the table's columns that the design gives.
            expansion = Expansion.join(parts)
            design = design_columns(study, expansion)
            lanes.finish()
        if slow and _use_pool(len(slow), workers, engine, startup):
            batch_size = _batch_size(_PER_RUN_GUESS_S, batch_seconds, len(slow), workers)
            _run_parallel(
                iter(slow),
                len(slow),
                batch_size,
                batch_seconds,
                workers,
                _pool(workers, engine),
                runner,
                store,
                bar,
            )
        elif slow:
            batch_size = _run_here(slow, runner, batch_seconds, workers, store, bar)
    except KeyboardInterrupt:
        interrupted = True
        _discard_pool()
    except BaseException:
        _discard_pool()
        raise
    finally:
        bar.close()
        computed = store.rows_written - invalid
        try:
            if design is None:
                # An interrupted sweep's table still lists every run; an interrupt inside
                # the expansion ended its generator, so the study is expanded again (Ctrl-C
                # again ends that, with what is finished stored as a part).
                parts.extend(chunks)
                expansion = Expansion.join(parts) if parts else study.expand_columns()
                if len(expansion.run_ids) != total:
                    expansion = study.expand_columns()
            # Ctrl-C (or SIGTERM) meanwhile is held: it lost the table half written.
            with InterruptHeld() as ending:
                arrow = None
                if design is not None and not done:
                    # A new study's rows all held, in design order: straight into the table.
                    held = store.held_columns()
                    if held is not None:
                        arrow = table_of_held(study, expansion, held, design)
                        names = list(held)
                if arrow is None:
                    stored = store.load_table()
                    arrow = materialize(study, expansion, stored, design)
                    names = [] if stored is None else stored.column_names
                # The table's columns of stored values (a config comes from the design).
                kept = [c for c in names if c != "config"]
                manifest = functools.partial(
                    _manifest, study, started, arrow, computed, skipped, workers, batch_size
                )
                store.write_table(arrow, manifest, stored=kept)
        finally:
            with InterruptHeld():
                store.write_held()  # when the table was not written
    if interrupted or ending.pending:
        raise KeyboardInterrupt
    return SweepOutcome(
        results=arrow,
        out=out,
        computed=computed,
        skipped=skipped[0],
        repeated=skipped[1],
        interrupted=interrupted,
    )


#: Settings a chunk of the expansion, and in the first chunk: a large study's threads
#: start after some 8 ms of expansion, not its whole; a small study (up to 1,024 settings)
#: expands at once, which measured faster than feeding the threads from 64 settings on
#: (39.5 against 43.6 ms for 1,000 runs, the median of 21 sweeps each, alternated), as
#: it makes fewer chunks and keeps the expansion off the threads' cores while they run.
_EXPAND_CHUNK = 4096
_EXPAND_FIRST = 1024


def _queue_chunk(
    chunk: Expansion,
    done: set[str],
    seen: set[str],
    lanes: LaneRunner | None,
    slow: list[tuple[str, Mapping[str, Any]]],
    store: ResultsStore,
    skipped: list[int],
) -> int:
    """Queue the new runs of ``chunk``: its fast ones on ``lanes`` (all into ``slow`` when
    None), the others into ``slow``; the invalid ones stored as failed at once (their
    number is returned). ``skipped`` counts the runs left out, stored already (``[0]``)
    and repeated in the design (``[1]``), as they are met: an interrupted expansion
    counts only the runs it reached.

    With nothing stored yet, a quick block's runs go to the threads before their run ids
    are made (the ids take about a tenth of a small sweep's time, and are made while the
    runs go): a run repeated in the study runs again, and only its first row is stored.
    Else the runs stored already are left out first.
    """

    def new(run_id: str) -> bool:
        if run_id in seen:  # met before in the study: a repeat, whether stored or not
            skipped[1] += 1
            return False
        seen.add(run_id)
        if run_id in done:
            skipped[0] += 1
            return False
        return True

    if lanes is not None and not done:
        _queue_before_ids(chunk.quick, lanes, new, seen, slow)
    else:
        for block in chunk.quick:
            positions = [j for j, run_id in enumerate(block.run_ids) if new(run_id)]
            lane, left = (
                (None, positions)
                if lanes is None
                else lanes_of(block, positions, cached_fast_setup)
            )
            if lane is not None and lanes is not None:
                lanes.submit(lane)
            slow.extend((block.run_ids[j], block.config(j)) for j in left)
    invalid: list[dict[str, Any]] = []
    for k, run_id in enumerate(chunk.run_ids):
        config = chunk.configs[k]
        if config is None and not chunk.errors[k]:
            continue  # in a quick block
        if not new(run_id):
            continue
        if config is None:
            invalid.append(
                {
                    "run_id": run_id,
                    "status": "failed",
                    "error": chunk.errors[k],
                    "engine": "",
                    "wall_time_s": 0.0,
                }
            )
        else:
            slow.append((run_id, config))
    if invalid:
        store.append(invalid)
    return len(invalid)


def _queue_before_ids(
    blocks: Sequence[QuickRuns],
    lanes: LaneRunner,
    new: Callable[[str], bool],
    seen: set[str],
    slow: list[tuple[str, Mapping[str, Any]]],
) -> None:
    """Queue every run of ``blocks`` on ``lanes`` from its settings, then make the run ids
    (while the threads run) and mark the runs that are not ``new`` as repeated: they run,
    but are not stored. The runs the fast engine leaves go into ``slow`` if new. Nothing is
    stored yet, so a run is new unless ``seen`` (the study's runs so far) has its id:
    a block of ids all new, as in most studies, is checked and added at once."""
    queued: list[tuple[QuickRuns, Lane | None, list[int]]] = []
    for block in blocks:
        lane, left = lanes_of(block, range(len(block.rows)), cached_fast_setup)
        if lane is not None:
            lanes.submit(lane)
        queued.append((block, lane, left))
    lanes.started()
    for block, lane, left in queued:
        ids = block.run_ids  # the ids are made here
        if seen.isdisjoint(ids) and len(unique := set(ids)) == len(ids):
            seen |= unique  # every run is new: ``new`` for each, at once
            slow.extend((ids[j], block.config(j)) for j in left)
            continue
        fresh = [new(run_id) for run_id in ids]
        if lane is not None and not all(fresh):
            lane.repeated.update(j for j in lane.positions.tolist() if not fresh[j])
        slow.extend((ids[j], block.config(j)) for j in left if fresh[j])


def _use_pool(runs: int, workers: int, engine: str, startup: float) -> bool:
    """Whether ``runs`` go to worker processes: a kept pool is always used; a new one
    when the runs would save more time than it takes to start."""
    if workers < 2:
        return False
    if (workers, engine) in _POOL:
        return True
    return runs * _PER_RUN_GUESS_S * (1.0 - 1.0 / workers) >= startup


def _run_here(
    work: Sequence[tuple[str, Mapping[str, Any]]],
    runner: Callable[[Sequence[tuple[str, Any]]], list[dict[str, Any]]],
    batch_seconds: float,
    workers: int,
    store: ResultsStore,
    bar: Any,
) -> int:
    """Run ``work`` in this process, in batches; return the batch size used."""
    # Calibrate the batch size on a few runs, whose results are kept: the first pays for
    # building the path, so the rest are timed.
    head = list(work[: min(len(work), 9)])
    first = runner(head[:1])
    t0 = time.perf_counter()
    first += runner(head[1:])
    per_run = max((time.perf_counter() - t0) / max(len(head) - 1, 1), 1e-7)
    store.append(first)
    bar.update(len(first))
    rest = work[len(head) :]
    batch_size = _batch_size(per_run, batch_seconds, len(rest), workers)
    for batch in _batches(rest, batch_size):
        rows = runner(batch)
        store.append(rows)
        bar.update(len(rows))
    return batch_size


def _batch_size(per_run: float, batch_seconds: float, runs: int, workers: int) -> int:
    """Runs per task: about ``batch_seconds`` of work, and at least four tasks a worker."""
    size = max(1, min(5000, int(batch_seconds / max(per_run, 1e-7))))
    return min(size, max(1, math.ceil(runs / (4 * workers))))


def _run_parallel(
    work: Iterator[tuple[str, Any]],
    size: int,
    batch_size: int,
    batch_seconds: float,
    workers: int,
    executor: ProcessPoolExecutor,
    runner: Callable[[Sequence[tuple[str, Any]]], list[dict[str, Any]]],
    store: ResultsStore,
    bar: Any,
) -> None:
    """Run ``work`` (of about ``size`` runs) on the pool; each batch's size follows the run
    time measured so far."""
    timed = [0.0, 0]  # the summed wall time of the rows back, and their count
    running: set[Future[list[dict[str, Any]]]] = set()
    # Keep a bounded number of batches in flight, so an interrupt loses little.
    while True:
        if timed[1]:
            batch_size = _batch_size(timed[0] / timed[1], batch_seconds, size, workers)
        batch = list(itertools.islice(work, batch_size))
        if not batch:
            break
        try:
            running.add(executor.submit(runner, batch))
        except BrokenProcessPool:
            # A worker died since the last batch went out: the batches done are stored.
            _store(wait(running).done, store, bar, timed)
            raise _worker_lost() from None
        if len(running) >= 2 * workers:
            finished, running = _drain(running, FIRST_COMPLETED)
            _store(finished, store, bar, timed)
    finished, running = _drain(running, None)
    _store(finished, store, bar, timed)


def _drain(
    running: set[Future[list[dict[str, Any]]]], when: str | None
) -> tuple[set[Future[list[dict[str, Any]]]], set[Future[list[dict[str, Any]]]]]:
    if when is None:
        done, not_done = wait(running)
    else:
        done, not_done = wait(running, return_when=when)
    return set(done), set(not_done)


def _store(
    finished: set[Future[list[dict[str, Any]]]], store: ResultsStore, bar: Any, timed: list[Any]
) -> None:
    lost = False
    for future in finished:
        try:
            rows = future.result()
        except BrokenProcessPool:
            lost = True  # the batches finished beside it are still stored
            continue
        store.append(rows)
        timed[0] += sum(float(r.get("wall_time_s") or 0.0) for r in rows)
        timed[1] += len(rows)
        bar.update(len(rows))
    if lost:
        raise _worker_lost()


def _worker_lost() -> WorkerLost:
    return WorkerLost(
        "a worker process ended abruptly (killed, or out of memory); the runs finished "
        "are stored: run the sweep again to run the others"
    )


def _manifest(
    study: Study,
    started: datetime,
    table: Any,
    computed: int,
    skipped: list[int],
    workers: int,
    batch_size: int,
) -> dict[str, Any]:
    import pyarrow.compute as pc

    folder = study.source.parent if study.source is not None else Path.cwd()
    counts = pc.value_counts(table["status"]).to_pylist()
    status = {count["values"]: count["counts"] for count in counts}
    return {
        "study": study.name,
        "study_file": None if study.source is None else str(study.source.resolve()),
        "study_sha256": study.text_hash,
        "curvtrack_version": __version__,
        "git_commit": _git_commit(folder),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pandas": pd.__version__,
        "seed": study.design.seed,
        "design": type(study.design).__name__,
        "parameters": study.parameter_names,
        "paths": [name for name, _ in study.paths],
        "runs": table.num_rows,
        "ok": int(status.get("ok", 0)),
        "failed": int(status.get("failed", 0)),
        "pending": int(status.get("pending", 0)),
        "computed_this_call": computed,
        "skipped_as_done": skipped[0],
        "repeated_in_design": skipped[1],
        "workers": workers,
        "batch_size": batch_size,
        "started": started.isoformat(),
        "finished": datetime.now(UTC).isoformat(),
    }


def run(
    study: Study | str | Path,
    *,
    workers: int | None = None,
    out: str | Path | None = None,
    fresh: bool = False,
    progress: bool | None = None,
    engine: str = "fast",
) -> pd.DataFrame:
    """Run a study and return its results table (one row per setting and path).

    ``study`` is a :class:`Study` or a study file. ``workers`` defaults to all cores;
    ``out`` to ``runs/<name>``. Runs already stored there are skipped unless ``fresh``.
    ``engine`` is ``fast`` (the compiled engine, the reference for the runs it cannot
    take) or ``reference``; the table's ``engine`` column says which gave each row.
    """
    if not isinstance(study, Study):
        study = load_study(require_file_path("study", study))
    return run_study(
        study,
        workers=workers,
        out=None if out is None else Path(out),
        fresh=fresh,
        progress=progress,
        engine=engine,
    ).table
