"""The results store of a study: append-only Parquet parts, written atomically.

Each finished batch becomes one part file, written to a temporary name and renamed into
place, so a crash, Ctrl-C or kill loses at most the batches in flight and never leaves a
torn file. ``results.parquet`` (and its CSV export) is the consolidated table, rebuilt
from the stored rows at the end of a sweep and again when it resumes. It lists the
columns that hold stored values, and its rows that are done count as stored: a sweep's
last batch is held in memory and kept by the table alone (:meth:`ResultsStore.hold`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import os
import re
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor, wait
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pandas as pd

from curvtrack.sweep.designs import StudyError

__all__ = ["ResultsStore", "atomic_write", "atomic_write_text", "column_array", "table_frame"]


def column_array(values: list[Any]) -> Any:
    """``values`` as one Arrow column: of their type, or of their texts when they have more
    than one or are integers past 64 bits (a parameter such as ``[500, 2**70]``, whose
    long run fails), since a column holds one type."""
    import pyarrow as pa

    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):
        return pa.array([None if v is None else str(v) for v in values], pa.string())


#: The statuses a stored row may have (``pending`` is the table's word for a run not stored).
STORED_STATUSES = ("ok", "failed")


@functools.cache
def _column_kinds() -> dict[str, str]:
    """The kind of value (``text``, ``integer``, ``number``) of each column a stored row
    has whatever the study: the summary's fields, and the store's own."""
    from curvtrack.results import TrackSummary

    words = {"int": "integer", "float": "number", "str": "text"}
    kinds = {f.name: words[str(f.type)] for f in dataclasses.fields(TrackSummary)}
    kinds.update(
        run_id="text",
        status="text",
        error="text",
        engine="text",
        config="text",
        wall_time_s="number",
        trial="integer",
    )
    return kinds


def stored_table_problem(schema: Any, status: Any = None) -> str | None:
    """Why a table of ``schema`` cannot hold stored rows, or None: ``run_id`` or
    ``status`` missing, a column of a known kind holding values of another, or a
    ``status`` (the column, when given) that is none of :data:`STORED_STATUSES` (its rows
    would count as done, and never run again)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    checks = {
        "text": pa.types.is_string,
        "integer": pa.types.is_integer,
        "number": lambda t: pa.types.is_integer(t) or pa.types.is_floating(t),
    }
    for name in ("run_id", "status"):
        if name not in schema.names:
            return f"no column {name!r}"
    for field in schema:
        kind = _column_kinds().get(field.name)
        if kind is not None and not (pa.types.is_null(field.type) or checks[kind](field.type)):
            return f"column {field.name!r} holds {field.type}, not {kind}s"
    if status is not None:
        unknown = [v for v in pc.unique(status).to_pylist() if v not in STORED_STATUSES]
        if unknown:
            return f"status {unknown[0]!r}, not one of {', '.join(STORED_STATUSES)}"
    return None


def _nullable() -> dict[Any, Any]:
    import pyarrow as pa

    return {pa.int64(): pd.Int64Dtype()}


#: Columns whose values are unique per row: not dictionary-encoded (it would only cost).
_UNIQUE = frozenset({"run_id", "config"})


#: The name of :func:`atomic_write`'s temporary file beside ``<name>``.
_TEMPORARY = re.compile(r"^\..+\.[0-9a-f]{32}\.tmp$")


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """``write`` a temporary file beside ``path``, then rename it into place: readers see
    the old file or the new one, never a torn one."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        # The file the user knows of, not the temporary one (pyarrow's errors name it in
        # their text, and have no ``strerror``).
        reason = exc.strerror or " ".join(str(exc).replace(str(tmp), str(path)).split())
        kind = type(exc) if type(exc).__module__ == "builtins" else OSError
        raise kind(exc.errno, reason, str(path)) from None


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda tmp: tmp.write_text(text))


class ResultsStore:
    """Rows of one study: in ``<out>/parts/*.parquet``, and in ``results.parquet`` once a
    sweep has written it (its stored rows, those ``ok`` or ``failed``, count as a part)."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.parts = out / "parts"
        self.parts.mkdir(parents=True, exist_ok=True)
        # The parts this store wrote, as tables: loading them again reads no file.
        self._written: dict[Path, Any] = {}
        # Rows stored in memory only, until results.parquet holds them (see :meth:`hold`):
        # columns as given, or Arrow tables once read.
        self._held: list[Any] = []
        self.rows_written = 0
        self._opened = time.time()  # temporaries older than this are not this process's

    def clear(self) -> None:
        self._written.clear()
        self._held.clear()
        for f in self.parts.glob("*.parquet"):
            f.unlink()
        for name in ("results.parquet", "results.csv"):
            (self.out / name).unlink(missing_ok=True)

    def part_files(self) -> list[Path]:
        return sorted(self.parts.glob("part-*.parquet"))

    def append(self, rows: Sequence[Mapping[str, Any]]) -> Path:
        """Write one batch of rows as a new part, atomically (straight from its columns:
        every key of any row, in the order first seen; a row without a key has a null)."""
        names = {key: None for row in rows for key in row}
        return self.append_columns({key: [row.get(key) for row in rows] for key in names})

    def append_columns(self, columns: Mapping[str, Any]) -> Path:
        """Write one batch of rows, given as columns (lists or arrays of equal length), as a
        new part, atomically."""
        import pyarrow as pa

        try:
            table = pa.table(columns)
        except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):
            table = pa.table({name: column_array(list(v)) for name, v in columns.items()})
        final = self._write_part(table)
        self.rows_written += len(next(iter(columns.values()), ()))
        return final

    def _part_name(self) -> Path:
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%f")
        return self.parts / f"part-{stamp}-{uuid.uuid4().hex[:8]}.parquet"

    def _write_part(self, table: Any) -> Path:
        """``table`` as a new part, atomically; kept for :meth:`load`."""
        final = self._part_name()
        # No dictionary encoding: most columns (run ids, configs, metrics) are unique
        # per row, where it costs several times the rest of the write.
        atomic_write(final, _parquet_writer(table, use_dictionary=False))
        self._written[final] = table
        return final

    def hold(self, columns: Mapping[str, Any]) -> None:
        """Store a sweep's last batch of rows in memory only: the sweep's table, written
        next, keeps them (:meth:`write_table`), and a part would cost as much again. If the
        table is not written, :meth:`write_held` writes them as a part. They stay columns
        until read (:meth:`held_columns` gives them as they are)."""
        self._held.append(dict(columns))
        self.rows_written += len(next(iter(columns.values()), ()))

    def held_columns(self) -> dict[str, Any] | None:
        """The rows held, as the columns given to :meth:`hold`, when they are all this
        store has (no part, no earlier ``results.parquet``, one batch held); else None."""
        if len(self._held) != 1 or not isinstance(self._held[0], dict):
            return None
        if self.part_files() or (self.out / "results.parquet").exists():
            return None
        held: dict[str, Any] = self._held[0]
        return held

    def _held_tables(self) -> list[Any]:
        """The rows held, as Arrow tables (each made once, when first read)."""
        import pyarrow as pa

        self._held[:] = [pa.table(b) if isinstance(b, dict) else b for b in self._held]
        return self._held

    def write_held(self) -> None:
        """Write the rows :meth:`hold` keeps as a part (none once the table holds them)."""
        import pyarrow as pa

        if self._held:
            table = pa.concat_tables(self._held_tables(), promote_options="permissive")
            self._held.clear()
            self._write_part(table)  # its rows were counted when held

    def load(self, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """Every stored row (the last one wins for a repeated ``run_id``); only
        ``columns`` (with ``run_id``) when given."""
        table = self.load_table(columns)
        return pd.DataFrame() if table is None else table.to_pandas()

    def load_table(self, columns: Sequence[str] | None = None) -> Any:
        """:meth:`load` as an Arrow table (None when nothing is stored): the sweep's table
        is built from it without pandas."""
        import pyarrow as pa
        import pyarrow.compute as pc

        wanted = None if columns is None else ["run_id", *(c for c in columns if c != "run_id")]

        def read(file: Path) -> pa.Table:
            table = self._written.get(file)
            if table is None:
                return _read_part(file, wanted)
            return table if wanted is None else table.select(wanted)

        # Oldest first: the table's rows, the parts (by time), the rows held.
        tables = [t for t in (self._consolidated(wanted),) if t is not None]
        tables += [read(f) for f in self.part_files()]
        tables += [t if wanted is None else t.select(wanted) for t in self._held_tables()]
        if not tables:
            return None
        try:
            table = pa.concat_tables(tables, promote_options="permissive")
        except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError):
            # Parts whose columns Arrow cannot unify (a column of numbers in one, of texts
            # in another, as a parameter such as ``[3, "x"]`` gives): such a column as one
            # part would have made it, from all of its values.
            names = list(dict.fromkeys(name for t in tables for name in t.column_names))
            joined: dict[str, Any] = {}
            for name in names:
                values: list[Any] = []
                for t in tables:
                    found = name in t.column_names
                    values.extend(t[name].to_pylist() if found else [None] * t.num_rows)
                joined[name] = column_array(values)
            table = pa.table(joined)
        ids = table["run_id"]
        if pc.count_distinct(ids).as_py() < len(ids):  # rerun rows: the last one wins
            last = ~pd.Index(ids.to_numpy()).duplicated(keep="last")
            table = table.filter(pa.array(last))
        return table

    def _consolidated(self, wanted: list[str] | None) -> Any:
        """The stored rows of ``results.parquet`` (``ok`` or ``failed``; its columns that
        came from the store, as its metadata lists them), or None: no such file, one from
        before this metadata, or one that cannot be read (its rows are in the parts, but
        for a last batch held: those runs run again)."""
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        file = self.out / "results.parquet"
        if not file.exists():
            return None
        try:
            meta = pq.read_schema(file).metadata or {}
            if _STORED_KEY not in meta:
                return None
            stored = json.loads(meta[_STORED_KEY])
            table = pq.read_table(file, columns=stored, page_checksum_verification=True)
        except (OSError, pa.ArrowInvalid, ValueError, TypeError):
            return None
        # Its pending rows are the runs not stored; a table damaged otherwise is not used.
        if stored_table_problem(table.schema) is not None:
            return None
        table = table.filter(pc.is_in(table["status"], pa.array(list(STORED_STATUSES))))
        return table if wanted is None else table.select(wanted)

    def done_ids(self) -> set[str]:
        frame = self.load(columns=["run_id"])
        return set() if frame.empty else set(frame["run_id"])

    def write_table(
        self,
        table: Any,
        manifest: Callable[[], Mapping[str, Any]] | None = None,
        stored: Sequence[str] = (),
    ) -> None:
        """``results.parquet`` and ``results.csv`` of ``table`` (an Arrow table), and
        ``manifest.json`` (made by ``manifest`` while the tables are written) when given,
        each replaced atomically and all at once (pyarrow's writers release the GIL): a
        small sweep's ending costs a few milliseconds, not the sum of its writes.

        ``stored``: the columns that hold stored rows' values (the others come from the
        design); ``results.parquet`` lists them, and then keeps the rows held in memory.
        """
        import pyarrow as pa

        pool = _thread_pool()
        by_arrow = not any(
            pa.types.is_boolean(t) or pa.types.is_nested(t) for t in table.schema.types
        )
        # The pandas dtypes go with the file, for pandas' readers; made before the writers
        # start (they hold the GIL at times, and this would wait for them).
        meta = {**_pandas_metadata(table)}
        if stored:
            meta[_STORED_KEY] = json.dumps(["run_id", *(c for c in stored if c != "run_id")])
        writes = [pool.submit(self._write_csv, table)] if by_arrow else []
        writes.append(pool.submit(self._write_parquet, table.replace_schema_metadata(meta)))
        try:
            if manifest is not None:
                self.write_manifest(manifest())
            if not by_arrow:
                # pyarrow would write these columns otherwise than pandas does (booleans as
                # ``true``, nested values).
                frame = table_frame(table)
                atomic_write(self.out / "results.csv", lambda tmp: frame.to_csv(tmp, index=False))
        finally:
            # Every write ends before this returns or raises: one that failed was reported
            # while another still wrote, its temporary left beside the table.
            wait(writes)
        for write in writes:
            write.result()
        if stored:
            self._held.clear()  # results.parquet keeps them
        self._remove_stale_temporaries()

    def _remove_stale_temporaries(self) -> None:
        """Remove the temporaries of :func:`atomic_write` that a process killed while it
        wrote left in this store's folders (a ``results.csv``'s is as large as the table),
        last written before this store was opened: not this process's own."""
        for folder in (self.out, self.parts):
            for tmp in folder.glob(".*.tmp"):
                if not _TEMPORARY.match(tmp.name):
                    continue
                # Removed meanwhile by another, or not this user's to remove: left as it is.
                with contextlib.suppress(OSError):
                    if tmp.stat().st_mtime < self._opened:
                        tmp.unlink()

    def _write_parquet(self, table: Any) -> None:
        import pyarrow as pa

        # Texts and counts repeat (paths, statuses, steps); floats, measured, seldom do,
        # and a dictionary of unique values costs time and space.
        repeated = [
            field.name
            for field in table.schema
            if field.name not in _UNIQUE and not pa.types.is_floating(field.type)
        ]
        atomic_write(self.out / "results.parquet", _parquet_writer(table, use_dictionary=repeated))

    def _write_csv(self, table: Any) -> None:
        """By pyarrow's writer (several times faster than pandas'): every text quoted (so
        an empty text is not a missing value), numbers bare, a missing value empty."""
        import pyarrow.csv as pcsv

        # Straight to the file: as fast as through memory at 1,000 rows, and at 100,000
        # rows 223 ms against 925 ms in a sweep's ending.
        options = pcsv.WriteOptions(quoting_style="needed")
        atomic_write(self.out / "results.csv", lambda tmp: pcsv.write_csv(table, str(tmp), options))

    def write_manifest(self, manifest: Mapping[str, Any]) -> None:
        atomic_write_text(self.out / "manifest.json", json.dumps(manifest, indent=2, default=str))


def _read_part(file: Path, wanted: list[str] | None) -> Any:
    """A part's rows (``wanted`` columns only, when given); one not written by the store
    (which renames a part in place whole) is an error: the user decides, as its rows
    would be lost."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        # Opened once: its schema, then its columns, each page checked against its checksum.
        with pq.ParquetFile(file, page_checksum_verification=True) as part:
            schema = part.schema_arrow
            problem = stored_table_problem(schema)
            missing = [c for c in wanted or () if c not in schema.names]
            if problem is None and missing:
                problem = f"no column {missing[0]!r}"
            if problem is None:
                columns = None if wanted is None else list(dict.fromkeys([*wanted, "status"]))
                table = part.read(columns=columns)
                problem = stored_table_problem(schema, table["status"])
    except (OSError, pa.ArrowInvalid) as exc:
        problem = " ".join(str(exc).split())
    if problem is not None:
        raise StudyError(
            f"{file}: not a part of stored results ({problem}); move it away, or run with --fresh"
        )
    return table if wanted is None else table.select(wanted)


def _parquet_writer(table: Any, **options: Any) -> Callable[[Path], None]:
    """Write ``table`` as Parquet: into memory, then the file in one write (pyarrow's own
    file handling costs more than a small part's encoding)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    def write(tmp: Path) -> None:
        sink = pa.BufferOutputStream()
        # Checksummed pages: a part damaged inside its data read as other numbers.
        pq.write_table(table, sink, write_page_checksum=True, **options)
        tmp.write_bytes(memoryview(sink.getvalue()))

    return write


#: The key of ``results.parquet``'s metadata that lists the columns of stored rows.
_STORED_KEY = b"curvtrack.stored_columns"

#: The pandas metadata of each table schema seen, for :func:`_pandas_metadata`.
_METADATA: dict[Any, Any] = {}


def table_frame(table: Any) -> pd.DataFrame:
    """An Arrow table as pandas reads it from ``results.parquet``: every integer column
    nullable (``Int64``)."""
    frame: pd.DataFrame = table.to_pandas(types_mapper=_nullable().get)
    return frame


def _pandas_metadata(table: Any) -> Any:
    """The pandas metadata of :func:`table_frame` of ``table``, made once a process for
    each schema: it depends on the columns' names and types only
    (``tests/test_sweep_speed.py`` checks it against the whole table's), and pyarrow takes
    about 1 ms to make it, a tenth of a small sweep's ending."""
    import pyarrow as pa

    meta = _METADATA.get(table.schema)
    if meta is None:
        if len(_METADATA) >= 64:
            _METADATA.clear()
        first = table_frame(table.slice(0, 1))
        meta = pa.Schema.from_pandas(first, preserve_index=False).metadata
        _METADATA[table.schema] = meta
    return meta


@functools.cache
def _thread_pool() -> ThreadPoolExecutor:
    """The threads that write a store's files (one pool a process: starting threads for
    each sweep's few writes would cost more than some of the writes)."""
    return ThreadPoolExecutor(max_workers=4, thread_name_prefix="curvtrack-store")
