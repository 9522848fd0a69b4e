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

__all__ = [
    "OverlayFile",
    "RunRef",
    "best_rows",
    "check_figure_file",
    "load_run",
    "resolve_ref",
    "summary_text",
    "write_overlay",
]

#: The metrics whose spread the summary prints: the numeric ones, less the λ/μ split.
_SPREAD = tuple(
    m for m in METRICS if m not in ("termination", "corrections_lambda", "corrections_mu")
)


@dataclass(frozen=True, kw_only=True)
class RunRef:
    """A run to redo: its label and its resolved track config.

    ``source``: what the user named it by (a file, ``STUDY_DIR@RUN``), for messages.
    ``optional``: a run drawn for reference only (the base settings beside a study's best):
    left out of an overlay, with a note, when it cannot run.
    """

    label: str
    config: dict[str, Any]
    source: str = ""
    optional: bool = False


@dataclass(frozen=True, kw_only=True)
class OverlayFile:
    """The figure :func:`write_overlay` wrote, and a one-line note for each optional run
    it left out."""

    path: Path
    left_out: tuple[str, ...] = ()


def best_rows(table: pd.DataFrame, metric: str, direction: str, count: int = 5) -> pd.DataFrame:
    """The ``count`` best ok runs by ``metric``; ties broken by the max position error."""
    ok = table[table["status"] == "ok"]
    ascending = direction == "minimize"
    keys = list(dict.fromkeys([metric, "max_position_error"]))
    order = [ascending, True][: len(keys)]
    return ok.sort_values(keys, ascending=order, kind="stable").head(count)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def summary_text(
    table: pd.DataFrame, study: Study, *, computed: int, skipped: int, repeated: int = 0
) -> str:
    """The printed summary: counts, the best settings, the spread of each metric."""
    import pandas as pd

    status = table["status"].value_counts()
    lines = [
        f"study {study.name}: {_count(len(table), 'run')} ("
        f"{_count(len(study.points()), 'setting')} x {_count(len(study.paths), 'path')}), "
        f"{int(status.get('ok', 0))} ok, "
        f"{int(status.get('failed', 0))} failed; {computed} computed now, {skipped} already done"
        + (f", {repeated} repeating a setting of the design (run once)" if repeated else ""),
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
    text = row["config"]
    if not isinstance(text, str) or not text:  # a failed run's empty text, or a missing cell
        raise StudyError(f"{where}: run {row['run_id']} has no valid config ({row['error']})")
    try:
        config = json.loads(text)
    except ValueError as exc:
        config, problem = None, _line(exc)
    else:
        problem = f"a {type(config).__name__}, not a mapping"
    if not isinstance(config, dict):
        raise StudyError(
            f"{where}: the config of run {row['run_id']} is not a JSON mapping ({problem}); "
            "the results table is damaged"
        )
    return str(row["run_id"]), config


def resolve_ref(text: str) -> RunRef:
    """A run reference (see the module docstring) as a label and a resolved config."""
    from curvtrack.config import ConfigError, load_track_config

    # A file or folder of that name is itself the run (an @ may be in a file's name).
    if "@" in text and not Path(text).exists():
        folder, run_id = text.rsplit("@", 1)
        results = Path(folder)
        if results.is_dir():
            results = results / "results.parquet"
        if not results.is_file():
            raise StudyError(f"{text}: no study results at {results}")
        import pandas as pd

        try:
            table = pd.read_parquet(results, columns=["run_id", "config", "error"])
        except (OSError, ValueError, KeyError) as exc:  # not Parquet, or not a study's table
            raise StudyError(
                f"{text}: cannot read study results from {results}: {_line(exc)}"
            ) from None
        full_id, row_config = _row_config(table, run_id, text)
        return RunRef(label=f"{results.parent.name}@{full_id[:8]}", config=row_config, source=text)
    path = Path(text)
    if path.is_dir():
        if not (path / "config.yaml").exists() and (path / "results.parquet").exists():
            raise StudyError(
                f"{text}: a study's results, not a run; name one of its runs as "
                f"{text}@RUN_ID (the first characters of a run_id of its results.csv)"
            )
        path = path / "config.yaml"
    try:
        config = load_track_config(path)
    except ConfigError as exc:
        # Several runs are named at once: say which one is at fault, unless it is said.
        if str(exc).startswith(f"{path}:"):
            raise
        raise StudyError(f"{text}: {exc}") from None
    return RunRef(
        label=config.name if path.name == "config.yaml" else path.stem,
        config=config.resolved(),
        source=text,
    )


def _line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def load_run(ref: RunRef) -> TrackResult:
    """Redo ``ref``'s run; a config it cannot run (a path out of reach, an initial pose too
    far from the path) is a one-line error that names the run."""
    result, problem = _redo(ref)
    if result is None:
        raise StudyError(f"{ref.source or ref.label}: {problem}")
    return result


def _redo(ref: RunRef) -> tuple[TrackResult | None, str]:
    """``ref``'s run, or None and why its config cannot run, in one line."""
    from curvtrack.config import RUN_ERRORS, config_from_dict, run_track

    try:
        return run_track(config_from_dict(ref.config, origin=ref.label)), ""
    except RUN_ERRORS as exc:
        return None, _line(exc)


def write_overlay(refs: Sequence[RunRef], out: Path, *, dpi: int = 150) -> OverlayFile:
    """Redo the runs and draw the Fig. 7-style overlay of them into ``out`` (a file whose
    suffix names a format matplotlib writes: see :func:`check_figure_file`)."""
    from curvtrack.sweep.plots import overlay_data, plot_overlay

    labels: dict[str, TrackResult] = {}
    left_out: list[str] = []
    for ref in refs:
        label, k = ref.label, 2
        while label in labels:
            label, k = f"{ref.label} ({k})", k + 1
        if not ref.optional:
            labels[label] = load_run(ref)
            continue
        result, problem = _redo(ref)
        if result is None:
            left_out.append(f"{out.name}: {ref.label} left out: {problem}")
        else:
            labels[label] = result
    fig = plot_overlay(overlay_data(labels))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return OverlayFile(path=out, left_out=tuple(left_out))


def check_figure_file(out: Path, key: str) -> None:
    """``out`` names a figure file that matplotlib can write: not a folder, and a suffix
    of a format it knows (without one it would append ``.png`` to another name)."""
    from matplotlib.figure import Figure

    formats = sorted(Figure().canvas.get_supported_filetypes())
    if out.is_dir():
        raise StudyError(
            f"{key}: {str(out)!r} is a folder; name a file, e.g. {out / 'compare.png'}"
        )
    if out.suffix.lower().lstrip(".") not in formats:
        raise StudyError(
            f"{key}: the figure file needs a suffix of a format matplotlib writes "
            f"({', '.join(formats)}), but got {str(out)!r}"
        )
