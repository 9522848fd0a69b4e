"""The results store of a study: append-only Parquet parts, written atomically.

Each finished batch becomes one part file, written to a temporary name and renamed into
place, so a crash, Ctrl-C or kill loses at most the batches in flight and never leaves a
torn file. ``results.parquet`` (and its CSV export) is the consolidated table, rebuilt
from the parts at the end of a sweep and again when it resumes.
"""

from __future__ import annotations

import contextlib
import json
import os
import uuid
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pandas as pd

__all__ = ["ResultsStore", "atomic_write", "atomic_write_text"]


#: Columns whose values are unique per row: not dictionary-encoded (it would only cost).
_UNIQUE = frozenset({"run_id", "config", "wall_time_s"})


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """``write`` a temporary file beside ``path``, then rename it into place: readers see
    the old file or the new one, never a torn one."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    write(tmp)
    os.replace(tmp, path)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda tmp: tmp.write_text(text))


class ResultsStore:
    """Rows of one study, kept in ``<out>/parts/*.parquet``."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.parts = out / "parts"
        self.parts.mkdir(parents=True, exist_ok=True)
        # The parts this store wrote, as tables: loading them again reads no file.
        self._written: dict[Path, Any] = {}
        self.rows_written = 0

    def clear(self) -> None:
        self._written.clear()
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
        import pyarrow.parquet as pq

        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%f")
        final = self.parts / f"part-{stamp}-{uuid.uuid4().hex[:8]}.parquet"
        try:
            table = pa.table(columns)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types in a column
            frame = pd.DataFrame(dict(columns))
            atomic_write(
                final, lambda tmp: frame.to_parquet(tmp, index=False, use_dictionary=False)
            )
        else:
            # No dictionary encoding: most columns (run ids, configs, metrics) are unique
            # per row, where it costs several times the rest of the write.
            atomic_write(final, lambda tmp: pq.write_table(table, tmp, use_dictionary=False))
            self._written[final] = table
        self.rows_written += len(next(iter(columns.values()), ()))
        return final

    def load(self, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """Every stored row (the last one wins for a repeated ``run_id``); only
        ``columns`` (with ``run_id``) when given."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        files = self.part_files()
        if not files:
            return pd.DataFrame()
        wanted = None if columns is None else ["run_id", *(c for c in columns if c != "run_id")]

        def read(file: Path) -> pa.Table:
            table = self._written.get(file)
            if table is None:
                return pq.read_table(file, columns=wanted)
            return table if wanted is None else table.select(wanted)

        try:
            tables = [read(f) for f in files]
            frame: pd.DataFrame = pa.concat_tables(tables, promote_options="permissive").to_pandas()
        except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError):
            frames = [pd.read_parquet(f, columns=wanted) for f in files]
            frame = pd.concat(frames, ignore_index=True)
        return frame.drop_duplicates("run_id", keep="last").reset_index(drop=True)

    def done_ids(self) -> set[str]:
        frame = self.load(columns=["run_id"])
        return set() if frame.empty else set(frame["run_id"])

    def write_table(self, table: pd.DataFrame) -> None:
        """``results.parquet`` and ``results.csv``, each replaced atomically; written at
        the same time, the CSV in two halves (pyarrow's writers release the GIL)."""
        from concurrent.futures import ThreadPoolExecutor

        import pyarrow as pa

        try:
            arrow: pa.Table | None = pa.Table.from_pandas(table, preserve_index=False)
        except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError):
            arrow = None  # mixed types in a column: pandas writes both
        with ThreadPoolExecutor(max_workers=3, thread_name_prefix="curvtrack-table") as pool:
            parquet = pool.submit(self._write_parquet, table, arrow)
            self._write_csv(table, arrow, pool)
            parquet.result()

    def _write_parquet(self, table: pd.DataFrame, arrow: Any) -> None:
        import pyarrow.parquet as pq

        repeated = [c for c in table.columns if c not in _UNIQUE]

        def write(tmp: Path) -> None:
            if arrow is not None:
                pq.write_table(arrow, tmp, use_dictionary=repeated)
            else:
                table.to_parquet(tmp, index=False, use_dictionary=repeated)

        atomic_write(self.out / "results.parquet", write)

    def _write_csv(self, table: pd.DataFrame, arrow: Any, pool: Any) -> None:
        """By pyarrow's writer (fast), quoting only where needed, as pandas does, its two
        halves at once; by pandas when a column does not convert, or pyarrow would write
        it otherwise (booleans, nested values)."""
        import pyarrow as pa

        texts = None
        if arrow is not None and not any(
            pa.types.is_boolean(t) or pa.types.is_nested(t) for t in arrow.schema.types
        ):
            half = arrow.num_rows // 2
            pieces = [
                pool.submit(_csv_bytes, arrow.slice(0, half), True),
                pool.submit(_csv_bytes, arrow.slice(half), False),
            ]
            with contextlib.suppress(
                pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError
            ):
                texts = [piece.result() for piece in pieces]

        def write(tmp: Path) -> None:
            if texts is None:
                table.to_csv(tmp, index=False)
                return
            with tmp.open("wb") as f:
                for text in texts:
                    f.write(text)

        atomic_write(self.out / "results.csv", write)

    def write_manifest(self, manifest: Mapping[str, Any]) -> None:
        atomic_write_text(self.out / "manifest.json", json.dumps(manifest, indent=2, default=str))


def _csv_bytes(arrow: Any, header: bool) -> memoryview:
    import pyarrow as pa
    import pyarrow.csv as pcsv

    sink = pa.BufferOutputStream()
    options = pcsv.WriteOptions(quoting_style="needed", include_header=header)
    pcsv.write_csv(arrow, sink, options)
    return memoryview(sink.getvalue())
