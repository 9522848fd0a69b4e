"""What a worker process runs: a batch of resolved configs, one summary row each.

Kept free of pandas and plotting so that spawned workers start quickly.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from curvtrack.config import RUN_ERRORS, config_from_dict, config_text, file_stamp, run_track

__all__ = [
    "ENGINES",
    "cached_fast_setup",
    "children_ignore_sigint",
    "fast_setup",
    "run_batch",
    "run_one",
    "start_worker",
    "watch_parent",
]

#: ``fast``: the fast engine, and the reference for every run it cannot take;
#: ``reference``: the reference engine for every run.
ENGINES = ("fast", "reference")


#: The fields of a :class:`~curvtrack.results.TrackSummary`, in order.
_SUMMARY_FIELDS: tuple[str, ...] = ()

#: The fast engine's setup of each mechanism and path this process has run, by their
#: JSON; a worker keeps it across batches (a spline path is built once, not per batch).
_SETUPS: dict[str, tuple[Any, ...] | None] = {}
_MAX_SETUPS = 64


def _summary_fields() -> tuple[str, ...]:
    global _SUMMARY_FIELDS
    if not _SUMMARY_FIELDS:
        import dataclasses

        from curvtrack.results import TrackSummary

        _SUMMARY_FIELDS = tuple(f.name for f in dataclasses.fields(TrackSummary))
    return _SUMMARY_FIELDS


def _config_json(config: Mapping[str, Any], cache: dict[int, tuple[Any, str]]) -> str:
    """:func:`~curvtrack.config.config_text`, with the text of each section shared by
    several configs of a batch (the same object) made once."""
    parts = []
    for key in sorted(config):
        value = config[key]
        found = cache.get(id(value))
        if found is None or found[0] is not value:
            text = config_text(value)
            if isinstance(value, dict | list):
                cache[id(value)] = (value, text)
        else:
            text = found[1]
        parts.append(f"{json.dumps(key)}:{text}")
    return "{" + ",".join(parts) + "}"


def run_one(run_id: str, config: Mapping[str, Any]) -> dict[str, Any]:
    """One run as a results row, by the reference engine. A run that raises is a failed
    row, never a lost sweep."""
    start = time.perf_counter()
    row: dict[str, Any] = {"run_id": run_id, "status": "ok", "error": ""}
    try:
        summary = run_track(config_from_dict(dict(config), origin=run_id)).summary.to_dict()
    except Exception as exc:
        # The input's faults in their own words, as the expansion gives its errors; any
        # other error (a bug) with its type, which its message may not say.
        said = str(exc) if isinstance(exc, RUN_ERRORS) else f"{type(exc).__name__}: {exc}"
        row.update(status="failed", error=said.splitlines()[0])
    else:
        row.update(summary)
    row["engine"] = "reference"
    row["wall_time_s"] = time.perf_counter() - start
    row["config"] = config_text(config)
    return row


def run_batch(
    batch: Sequence[tuple[str, Mapping[str, Any]]], engine: str = "fast"
) -> list[dict[str, Any]]:
    """One results row per ``(run_id, resolved config)``, in order.

    With ``engine`` ``fast`` the runs the fast engine can take are run by it,
    grouped by mechanism and path; every other run, and every run it leaves, goes to the
    reference engine. The ``engine`` column says which one gave each row.
    """
    if engine not in ENGINES:
        raise ValueError(f"`engine` must be one of {ENGINES}, but got {engine!r}.")
    rows: list[dict[str, Any] | None] = [None] * len(batch)
    if engine != "reference":
        _run_fast(batch, rows)
    return [
        row if row is not None else run_one(run_id, config)
        for row, (run_id, config) in zip(rows, batch, strict=True)
    ]


def _run_fast(
    batch: Sequence[tuple[str, Mapping[str, Any]]], rows: list[dict[str, Any] | None]
) -> None:
    """Fill in the rows of the runs the fast engine takes; leave the others None."""
    # Configs of one study share their mechanism and path objects: group by identity
    # first, by content second.
    keys: dict[tuple[int, int], tuple[Any, Any, str]] = {}
    groups: dict[str, list[int]] = {}
    for k, (_, config) in enumerate(batch):
        mech, path = config.get("mechanism"), config.get("path")
        found = keys.get((id(mech), id(path)))
        if found is None or found[0] is not mech or found[1] is not path:
            found = (mech, path, json.dumps([mech, path], sort_keys=True))
            keys[(id(mech), id(path))] = found
        groups.setdefault(found[2], []).append(k)
    texts: dict[int, tuple[Any, str]] = {}
    fields = _summary_fields()
    for key, members in groups.items():
        setup = cached_fast_setup(batch[members[0]][1], key)
        if setup is None:
            continue
        arm, path, lam0, mu0, margin, err0 = setup
        from curvtrack.fast import fast_summaries, settings_matrix

        # build_run's checks that depend on the settings: the reference reports them.
        take = [
            k
            for k in members
            if margin > batch[k][1]["tracker"]["boundary_margin"]
            and not err0 > batch[k][1]["tracker"]["position_error_limit"]
        ]
        start = time.perf_counter()
        trackers = [batch[k][1]["tracker"] for k in take]
        columns = {key: [t[key] for t in trackers] for key in trackers[0]} if trackers else {}
        found_summaries = (
            fast_summaries(arm, path, settings_matrix(columns, lam0, mu0)) if trackers else []
        )
        per_run = (time.perf_counter() - start) / max(len(take), 1)
        for k, summary in zip(take, found_summaries, strict=True):
            if summary is None:
                continue
            run_id, config = batch[k]
            row: dict[str, Any] = {"run_id": run_id, "status": "ok", "error": ""}
            for name in fields:
                row[name] = getattr(summary, name)
            row["engine"] = "fast"
            row["wall_time_s"] = per_run
            row["config"] = _config_json(config, texts)
            rows[k] = row


def cached_fast_setup(config: Mapping[str, Any], key: str | None = None) -> tuple[Any, ...] | None:
    """:func:`fast_setup`, kept for this process by ``key``: the JSON of the config's
    mechanism and path (made here when not given), which are all the setup depends on,
    and for a path read from a file, the file's size and time of change (a file changed
    on disk is read again)."""
    if key is None:
        key = json.dumps([config.get("mechanism"), config.get("path")], sort_keys=True)
    path = config.get("path")
    key += "|" + file_stamp(path.get("file") if isinstance(path, Mapping) else None)
    if key not in _SETUPS:
        if len(_SETUPS) >= _MAX_SETUPS:
            _SETUPS.pop(next(iter(_SETUPS)))
        _SETUPS[key] = fast_setup(config)
    return _SETUPS[key]


def fast_setup(config: Mapping[str, Any]) -> tuple[Any, ...] | None:
    """Mechanism, path, initial pose, its reach margin and error for the fast engine, or
    None when it cannot run this mechanism and path (or the reference reports an error)."""
    from curvtrack.config import build_run
    from curvtrack.fast import supports

    try:
        # The tracker's defaults: the settings of each run are checked by the caller.
        setup = build_run(config_from_dict({**config, "tracker": {}}))
    except Exception:
        # Whatever it is, each run meets it again in the reference engine, which records it
        # as that run's failure with its message; raised here, it would end the sweep.
        return None
    arm, path = setup.mechanism, setup.path
    if not supports(arm, path):
        return None
    cx, cy = arm.position(setup.lam0, setup.mu0)
    ex, ey = path.point(path.closest(cx, cy))
    return arm, path, setup.lam0, setup.mu0, arm.reach_margin(cx, cy), math.hypot(cx - ex, cy - ey)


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


@contextlib.contextmanager
def children_ignore_sigint() -> Iterator[None]:
    """Worker processes started inside ignore Ctrl-C from their first instruction.

    Their initializers ignore it too, but only after a second of imports, and a Ctrl-C
    then printed a traceback from each of them. An ignored signal is the one disposition a
    new process keeps through ``exec``, so this process ignores it while it starts them:
    a Ctrl-C in those few milliseconds is lost; one after them is its own, as always.
    """
    import signal

    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may set a handler, and only it receives Ctrl-C
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        # None: a handler set outside Python, which cannot be put back; Python's own takes
        # its place rather than leave Ctrl-C ignored.
        signal.signal(signal.SIGINT, signal.default_int_handler if previous is None else previous)


def start_worker(parent: int, engine: str = "fast") -> None:
    """Worker initializer: :func:`watch_parent`, then load what a batch needs (the fast
    engine's compiled loop), so that a pool starts while the parent expands its study.

    Ctrl-C is the parent's: it stores what is done and stops the pool, whose workers end
    after the batch in hand (a fraction of a second). Interrupted themselves, each printed
    a traceback of its own (see also :func:`children_ignore_sigint`)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    watch_parent(parent)
    if engine == "fast":
        # A batch meets the same error, if any, and reports it.
        from curvtrack.fast import load_compiled

        with contextlib.suppress(Exception):
            load_compiled()


def ready() -> int:
    """A task that does nothing: submitting one per worker starts them all."""
    return os.getpid()
