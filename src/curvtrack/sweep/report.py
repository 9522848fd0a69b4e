"""What a sweep tells its user: the printed summary, and runs picked out for comparison.

A *run reference* names one tracking run to redo and compare: a track config file, the
output folder of ``curvtrack track`` (its ``config.yaml``), or a row of a study's results
as ``STUDY_DIR@RUN_ID`` (a unique prefix of the id is enough).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from curvtrack.sweep.designs import StudyError
from curvtrack.sweep.study import METRICS

if TYPE_CHECKING:
    import pandas as pd

    from curvtrack.results import TrackResult
    from curvtrack.sweep.study import Study

__all__ = ["RunRef", "best_rows", "load_run", "resolve_ref", "summary_text", "write_overlay"]

#: The metrics whose spread the summary prints: the numeric ones, less the λ/μ split.
_SPREAD = tuple(
    m for m in METRICS if m not in ("termination", "corrections_lambda", "corrections_mu")
)


@dataclass(frozen=True, kw_only=True)
class RunRef:
    """A run to redo: its label and its resolved track config."""

    label: str
    config: dict[str, Any]


def best_rows(table: pd.DataFrame, metric: str, direction: str, count: int = 5) -> pd.DataFrame:
    """The ``count`` best ok runs by ``metric``; ties broken by the max position error."""
    ok = table[table["status"] == "ok"]
    ascending = direction == "minimize"
    keys = list(dict.fromkeys([metric, "max_position_error"]))
    order = [ascending, True][: len(keys)]
    return ok.sort_values(keys, ascending=order, kind="stable").head(count)


def summary_text(table: pd.DataFrame, study: Study, *, computed: int, skipped: int) -> str:
    """The printed summary: counts, the best settings, the spread of each metric."""
    import pandas as pd

    status = table["status"].value_counts()
    lines = [
        f"study {study.name}: {len(table)} runs ({len(study.points())} settings x "
        f"{len(study.paths)} paths), {int(status.get('ok', 0))} ok, "
        f"{int(status.get('failed', 0))} failed; {computed} computed now, {skipped} already done",
    ]
    failed = table[table["status"] == "failed"]
    if not failed.empty:
        first = failed["error"].value_counts().head(3)
        for message, n in first.items():
            lines.append(f"  failed x{n}: {message}")
    params = study.parameter_names
    best = best_rows(table, study.metric, study.direction)
    if not best.empty:
        lines += ["", f"best settings by {study.metric} ({study.direction}):"]
        cols = ["run_id", "path", *params, "steps", "corrections", "max_position_error"]
        cols = list(dict.fromkeys(c for c in cols if c in best))
        shown = best[cols].rename(columns=lambda c: c.rsplit(".", 1)[-1])
        lines.append(shown.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    ok = table[table["status"] == "ok"]
    if not ok.empty:
        lines += ["", "spread over ok runs:"]
        values = ok[list(_SPREAD)].astype(float)
        spread = pd.DataFrame({"min": values.min(), "median": values.median(), "max": values.max()})
        lines.append(spread.to_string(float_format=lambda v: f"{v:.4g}"))
    return "\n".join(lines)


def _row_config(table: pd.DataFrame, run_id: str, where: str) -> tuple[str, dict[str, Any]]:
    matches = table[table["run_id"].astype(str).str.startswith(run_id)]
    if len(matches) != 1:
        found = "no run" if matches.empty else f"{len(matches)} runs"
        raise StudyError(f"{where}: {found} with an id starting {run_id!r}")
    row = matches.iloc[0]
    if not row["config"]:
        raise StudyError(f"{where}: run {row['run_id']} has no valid config ({row['error']})")
    return str(row["run_id"]), json.loads(row["config"])


def resolve_ref(text: str) -> RunRef:
    """A run reference (see the module docstring) as a label and a resolved config."""
    from curvtrack.config import load_track_config

    if "@" in text:
        folder, run_id = text.rsplit("@", 1)
        results = Path(folder)
        if results.is_dir():
            results = results / "results.parquet"
        if not results.is_file():
            raise StudyError(f"{text}: no study results at {results}")
        import pandas as pd

        full_id, row_config = _row_config(pd.read_parquet(results), run_id, text)
        return RunRef(label=f"{results.parent.name}@{full_id[:8]}", config=row_config)
    path = Path(text)
    if path.is_dir():
        path = path / "config.yaml"
    config = load_track_config(path)
    return RunRef(
        label=config.name if path.name == "config.yaml" else path.stem, config=config.resolved()
    )


def load_run(ref: RunRef) -> TrackResult:
    from curvtrack.config import config_from_dict, run_track

    return run_track(config_from_dict(ref.config, origin=ref.label))


def write_overlay(refs: Sequence[RunRef], out: Path, *, dpi: int = 150) -> Path:
    """Redo the runs and draw the Fig. 7-style overlay of them into ``out``."""
    from curvtrack.sweep.plots import overlay_data, plot_overlay

    labels: dict[str, TrackResult] = {}
    for ref in refs:
        label, k = ref.label, 2
        while label in labels:
            label, k = f"{ref.label} ({k})", k + 1
        labels[label] = load_run(ref)
    fig = plot_overlay(overlay_data(labels))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out
