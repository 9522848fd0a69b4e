"""The paper reproduction: the three runs of Section 4 beside the figures the paper reports.

:func:`reproduce` runs the bundled configs ``paper_table1``, ``paper_curvature_0009`` and
``paper_position_3mm`` and returns a table with, for each, a ``paper`` row (what Section 4
reports, missing where it reports nothing) and a ``curvtrack`` row. :func:`write_run` writes
one run's files; the ``track`` command uses it too.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

    from curvtrack.results import TrackResult

__all__ = [
    "NOT_REPORTED",
    "PAPER_CONFIGS",
    "PAPER_FIGURES",
    "PaperFigures",
    "reproduce",
    "reproduction_markdown",
    "write_run",
]

#: The files :func:`write_run` writes, by role.
STEPS_FILE = "steps.csv"
SUMMARY_FILE = "summary.json"
CONFIG_FILE = "config.yaml"
PATH_FIGURE_FILE = "fig_path.png"
JOINTS_FIGURE_FILE = "fig_joints_error.png"
FIGURE_DPI = 150


@dataclass(frozen=True, kw_only=True, slots=True)
class PaperFigures:
    """What the paper reports for one run; ``None`` where it reports nothing."""

    label: str
    steps: int
    calculations: int | None
    calculations_mu: int | None
    calculations_lambda: int | None
    max_position_error: float
    overshoot_pct: float
    note: str = ""


#: Section 4 of the paper, for the bundled configs of the same name.
PAPER_FIGURES: dict[str, PaperFigures] = {
    "paper_table1": PaperFigures(
        label="Table 1",
        steps=115,
        calculations=8,
        calculations_mu=2,
        calculations_lambda=6,
        max_position_error=12.3,
        overshoot_pct=20.0,
    ),
    "paper_curvature_0009": PaperFigures(
        label="curvature & rate limits 0.0009",
        steps=188,
        calculations=None,
        calculations_mu=None,
        calculations_lambda=None,
        max_position_error=10.48,
        overshoot_pct=4.8,
        note="max position error 10.48 mm derived from the reported 4.8 % overshoot",
    ),
    "paper_position_3mm": PaperFigures(
        label="position limit 3 mm",
        steps=145,
        calculations=12,
        calculations_mu=None,
        calculations_lambda=None,
        max_position_error=3.8,
        overshoot_pct=26.7,
        note="overshoot 26.7 % derived from the reported 3.8 mm; 12 is the reported corrections "
        "(13 speed-ratio calculations if they leave out the start's)",
    ),
}
PAPER_CONFIGS: tuple[str, ...] = tuple(PAPER_FIGURES)

#: Columns of the reproduction table, and their Markdown headers and number formats.
_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("steps", "steps", "d"),
    ("calculations", "speed-ratio calculations", "d"),
    ("calculations_mu", "with μ driving", "d"),
    ("calculations_lambda", "with λ driving", "d"),
    ("max_position_error", "max position error (mm)", ".2f"),
    ("overshoot_pct", "overshoot (%)", ".1f"),
)
_INT_COLUMNS = tuple(key for key, _, fmt in _COLUMNS if fmt == "d")
NOT_REPORTED = "\u2013"  # en dash


def write_run(
    result: TrackResult,
    out_dir: Path,
    *,
    config: Mapping[str, Any] | None = None,
    plot: bool = True,
) -> list[Path]:
    """Write one run's files in ``out_dir`` (created) and return their paths.

    ``steps.csv`` (the per-step table), ``summary.json`` (the summary's keys; a figure
    that is not a finite number would be ``null``: JSON has no infinity), ``config.yaml``
    (``config``, the resolved config, when given) and, with ``plot``, ``fig_path.png`` and
    ``fig_joints_error.png``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    steps = out_dir / STEPS_FILE
    result.write_steps_csv(steps)
    written.append(steps)
    summary = out_dir / SUMMARY_FILE
    figures = {
        key: None if isinstance(value, float) and not math.isfinite(value) else value
        for key, value in result.summary.to_dict().items()
    }
    text = json.dumps(figures, indent=2, allow_nan=False)
    summary.write_text(text + "\n", encoding="utf-8")
    written.append(summary)
    if config is not None:
        import yaml

        resolved = out_dir / CONFIG_FILE
        resolved.write_text(
            yaml.safe_dump(dict(config), sort_keys=False, allow_unicode=True), encoding="utf-8"
        )
        written.append(resolved)
    if plot:
        from curvtrack.visualization import plot_joints_error, plot_path

        for name, draw in ((PATH_FIGURE_FILE, plot_path), (JOINTS_FIGURE_FILE, plot_joints_error)):
            figure = out_dir / name
            draw(result).savefig(figure, dpi=FIGURE_DPI)
            written.append(figure)
    else:
        # A folder written again: the figures of the run before would pass for this one's.
        for name in (PATH_FIGURE_FILE, JOINTS_FIGURE_FILE):
            (out_dir / name).unlink(missing_ok=True)
    return written


def _curvtrack_row(result: TrackResult) -> dict[str, Any]:
    s = result.summary
    return {
        "steps": s.steps,
        "calculations": s.corrections,
        "calculations_mu": s.corrections_mu,
        "calculations_lambda": s.corrections_lambda,
        "max_position_error": s.max_position_error,
        "overshoot_pct": s.overshoot_pct,
    }


def reproduce(
    out_dir: Path | str | None = None,
    *,
    configs: tuple[str, ...] = PAPER_CONFIGS,
    plot: bool = True,
) -> pd.DataFrame:
    """Run the paper's configs; with ``out_dir``, write each run and the tables there.

    Returns one ``paper`` row and one ``curvtrack`` row per config (columns ``config``,
    ``label``, ``source`` and the figures of merit; integers as nullable ``Int64``, missing
    where the paper reports nothing). In ``out_dir``: ``reproduction.csv``,
    ``reproduction.md`` and a subfolder per config written by :func:`write_run`.
    """
    import pandas as pd

    from curvtrack.config import load_track_config, packaged_config, run_track

    out = None if out_dir is None else Path(out_dir)
    rows: list[dict[str, Any]] = []
    for name in configs:
        config = load_track_config(packaged_config(name))
        result = run_track(config)
        if out is not None:
            write_run(result, out / name, config=config.resolved(), plot=plot)
        paper = PAPER_FIGURES.get(name)
        label = paper.label if paper is not None else name
        base = {"config": name, "label": label}
        if paper is not None:
            reported = {key: getattr(paper, key) for key, _, _ in _COLUMNS}
            rows.append({**base, "source": "paper", **reported})
        rows.append({**base, "source": "curvtrack", **_curvtrack_row(result)})
    table = pd.DataFrame(rows, columns=["config", "label", "source", *(k for k, _, _ in _COLUMNS)])
    table = table.astype(dict.fromkeys(_INT_COLUMNS, "Int64"))
    table = table.astype({"max_position_error": "float64", "overshoot_pct": "float64"})
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        table.to_csv(out / "reproduction.csv", index=False)
        (out / "reproduction.md").write_text(reproduction_markdown(table), encoding="utf-8")
    return table


def _cell(value: Any, fmt: str) -> str:
    import pandas as pd

    if value is None or pd.isna(value):
        return NOT_REPORTED
    return format(value, fmt)


def reproduction_markdown(table: pd.DataFrame) -> str:
    """The reproduction table in Markdown: per config the paper's row, then curvtrack's."""
    headers = ["run", "source", *(header for _, header, _ in _COLUMNS)]
    lines = [
        "| " + " | ".join(headers) + " |",
        "|" + "|".join([":--", ":--", *("--:" for _ in _COLUMNS)]) + "|",
    ]
    previous = None
    for row in table.to_dict(orient="records"):
        config = str(row["config"])
        run = f"{row['label']} (`{config}`)" if config != previous else ""
        previous = config
        cells = [_cell(row[key], fmt) for key, _, fmt in _COLUMNS]
        lines.append("| " + " | ".join([run, str(row["source"]), *cells]) + " |")
    notes = [
        f"{PAPER_FIGURES[name].label}: {PAPER_FIGURES[name].note}."
        for name in dict.fromkeys(str(c) for c in table["config"])
        if name in PAPER_FIGURES and PAPER_FIGURES[name].note
    ]
    legend = (
        f"{NOT_REPORTED}: not reported by the paper. Speed-ratio calculations include the "
        "initial one at step 0."
    )
    return "\n".join([*lines, "", legend, *(f"- {note}" for note in notes)]) + "\n"
