"""The results store of a study: append-only Parquet parts, written atomically.

Each finished batch becomes one part file, written to a temporary name and renamed into
place, so a crash, Ctrl-C or kill loses at most the batches in flight and never leaves a
torn file. ``results.parquet`` (and its CSV export) is the consolidated table, rebuilt
from the parts at the end of a sweep and again when it resumes.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

__all__ = ["ResultsStore", "atomic_write_text"]


def atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class ResultsStore:
    """Rows of one study, kept in ``<out>/parts/*.parquet``."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.parts = out / "parts"
        self.parts.mkdir(parents=True, exist_ok=True)

    def clear(self) -> None:
        for f in self.parts.glob("*.parquet"):
            f.unlink()
        for name in ("results.parquet", "results.csv"):
            (self.out / name).unlink(missing_ok=True)

    def part_files(self) -> list[Path]:
        return sorted(self.parts.glob("part-*.parquet"))

    def append(self, rows: Sequence[Mapping[str, Any]]) -> Path:
        """Write one batch of rows as a new part, atomically."""
        frame = pd.DataFrame(list(rows))
        name = f"part-{pd.Timestamp.now('UTC').strftime('%Y%m%dT%H%M%S%f')}-{uuid.uuid4().hex[:8]}"
        final = self.parts / f"{name}.parquet"
        tmp = self.parts / f".{name}.tmp"
        frame.to_parquet(tmp, index=False)
        os.replace(tmp, final)
        return final

    def load(self) -> pd.DataFrame:
        """Every stored row (the last one wins for a repeated ``run_id``)."""
        files = self.part_files()
        if not files:
            return pd.DataFrame()
        frames = [pd.read_parquet(f) for f in files]
        frame = pd.concat(frames, ignore_index=True)
        return frame.drop_duplicates("run_id", keep="last").reset_index(drop=True)

    def done_ids(self) -> set[str]:
        frame = self.load()
        return set() if frame.empty else set(frame["run_id"])

    def write_table(self, table: pd.DataFrame) -> None:
        """``results.parquet`` and ``results.csv``, each replaced atomically."""
        for name in ("results.parquet", "results.csv"):
            final = self.out / name
            tmp = self.out / f".{name}.{uuid.uuid4().hex}.tmp"
            if name.endswith(".csv"):
                table.to_csv(tmp, index=False)
            else:
                table.to_parquet(tmp, index=False)
            os.replace(tmp, final)

    def write_manifest(self, manifest: Mapping[str, Any]) -> None:
        atomic_write_text(self.out / "manifest.json", json.dumps(manifest, indent=2, default=str))
