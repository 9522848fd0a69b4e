"""Comparison figures of a sweep's results table (one row per run).

Every figure has a ``*_data`` function that computes what is drawn and a ``plot_*``
function that only draws it, so tests check the content without drawing. matplotlib is
imported only when drawing; figures are :class:`matplotlib.figure.Figure` objects made
without pyplot, so nothing global is opened or has to be closed.

The results table has the columns ``run_id``, ``path``, one column per varied parameter
(named by its dotted key; categorical parameters are strings), ``status`` (``"ok"`` or
``"failed"``), ``error``, ``wall_time_s`` and the metrics (``steps``, ``corrections``,
``max_position_error``, ...). Failed rows have NaN metrics; statistics use the ok rows only.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from numpy.typing import ArrayLike, NDArray

    from curvtrack.results import TrackResult

__all__ = [
    "MAX_GRID_LEVELS",
    "DesiredCurve",
    "HeatmapData",
    "MainEffect",
    "OverlayData",
    "OverlayRun",
    "ParetoData",
    "ParetoPoint",
    "heatmap_data",
    "main_effects_data",
    "overlay_data",
    "pareto_data",
    "pareto_mask",
    "plot_heatmap",
    "plot_main_effects",
    "plot_overlay",
    "plot_pareto",
    "write_sweep_figures",
]

#: A numeric parameter with more distinct values than this is not on a grid: the main
#: effects bin it into quantile bins and the heatmap declines it.
MAX_GRID_LEVELS = 12
#: Quantile bins of a many-valued numeric parameter in the main effects.
DEFAULT_BINS = 8
#: Front points labelled in the trade-off figure at the most.
MAX_PARETO_LABELS = 12

DEFAULT_METRICS = ("steps", "corrections", "max_position_error")

_COLORS = (
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:gray",
    "tab:olive",
    "tab:cyan",
)

_METRIC_LABELS = {
    "steps": "steps",
    "corrections": "corrections",
    "corrections_lambda": r"corrections ($\lambda$ driving)",
    "corrections_mu": r"corrections ($\mu$ driving)",
    "switches": "switches of the driving variable",
    "max_position_error": "max position error (mm)",
    "overshoot_pct": "overshoot of the limit (%)",
    "rms_position_error": "RMS position error (mm)",
    "max_tangential_error_deg": "max tangential error (deg)",
    "coverage": "coverage",
    "wall_time_s": "wall time (s)",
}


def metric_label(metric: str) -> str:
    """An axis label for a metric column (the column name when it is not a known one)."""
    return _METRIC_LABELS.get(metric, metric)


# -- the table ----------------------------------------------------------------------------


def _require_columns(df: pd.DataFrame, columns: Iterable[str]) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(
            f"The results table must have the columns {missing!r}, but has {list(df.columns)!r}."
        )


def _status_is(df: pd.DataFrame, status: str) -> NDArray[np.bool_]:
    _require_columns(df, ["status"])
    return np.asarray(df["status"].astype(str) == status, dtype=bool)


def _ok_mask(df: pd.DataFrame) -> NDArray[np.bool_]:
    """The ok runs: the only ones statistics use (not failed ones, nor pending ones)."""
    return _status_is(df, "ok")


def _floats(column: pd.Series) -> NDArray[np.float64]:
    """A numeric column as floats, missing values as NaN."""
    return np.asarray(column.to_numpy(dtype=float, na_value=np.nan), dtype=float)


def _is_numeric(column: pd.Series) -> bool:
    from pandas.api.types import is_bool_dtype, is_numeric_dtype, is_object_dtype

    if is_object_dtype(column.dtype):  # plain Python numbers, maybe with None
        values = column.dropna().to_numpy(dtype=object)
        return len(values) > 0 and all(
            isinstance(v, int | float | np.integer | np.floating)
            and not isinstance(v, bool | np.bool_)
            for v in values
        )
    return bool(is_numeric_dtype(column.dtype) and not is_bool_dtype(column.dtype))


def format_value(value: object) -> str:
    """A parameter value as a short string: ``3.0 -> "3"``, ``0.0009 -> "0.0009"``."""
    if isinstance(value, bool | np.bool_):
        return str(bool(value))
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return format(float(value), ".4g")
    return str(value)


def short_names(keys: Sequence[str]) -> dict[str, str]:
    """Each dotted key's last component, or the full key where two would collide."""
    last = [key.rsplit(".", 1)[-1] for key in keys]
    return {
        key: name if last.count(name) == 1 else key for key, name in zip(keys, last, strict=True)
    }


@dataclass(frozen=True, kw_only=True, slots=True)
class _Levels:
    """The levels of one parameter column and each row's level (``-1``: missing value)."""

    index: NDArray[np.intp]
    labels: tuple[str, ...]
    x: tuple[float, ...]
    categorical: bool
    bin_edges: tuple[float, ...]


def _levels(column: pd.Series, *, bins: int | None) -> _Levels | None:
    """The levels of ``column``; a many-valued numeric one is binned, or None if no ``bins``."""
    if not _is_numeric(column):
        present = column.notna().to_numpy(dtype=bool)
        text = [str(v) for v in column.to_numpy(dtype=object)]
        labels = sorted({t for t, p in zip(text, present, strict=True) if p})
        lookup = {label: k for k, label in enumerate(labels)}
        index = np.array(
            [lookup[t] if p else -1 for t, p in zip(text, present, strict=True)], dtype=np.intp
        )
        return _Levels(
            index=index,
            labels=tuple(labels),
            x=tuple(float(k) for k in range(len(labels))),
            categorical=True,
            bin_edges=(),
        )
    values = _floats(column)
    present = ~np.isnan(values)
    distinct = np.unique(values[present])
    index = np.full(values.shape, -1, dtype=np.intp)
    if len(distinct) <= MAX_GRID_LEVELS:
        index[present] = np.searchsorted(distinct, values[present])
        return _Levels(
            index=index,
            labels=tuple(format_value(v) for v in distinct),
            x=tuple(float(v) for v in distinct),
            categorical=False,
            bin_edges=(),
        )
    if bins is None:
        return None
    edges = np.unique(np.quantile(values[present], np.linspace(0, 1, bins + 1)))
    raw = np.clip(np.searchsorted(edges, values[present], side="right") - 1, 0, len(edges) - 2)
    # Drop bins no row falls in (possible only with heavily tied values) and renumber.
    used = np.unique(raw)
    index[present] = np.searchsorted(used, raw)
    lo, hi = edges[used], edges[used + 1]
    return _Levels(
        index=index,
        labels=tuple(f"{format_value(a)}-{format_value(b)}" for a, b in zip(lo, hi, strict=True)),
        x=tuple(float(v) for v in 0.5 * (lo + hi)),
        categorical=False,
        bin_edges=tuple(float(v) for v in np.append(lo, hi[-1])),
    )


# -- main effects -------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True, slots=True)
class MainEffect:
    """One metric's statistics over the ok runs, grouped by one parameter's level.

    Levels are sorted (numbers by value, strings alphabetically). A numeric parameter's
    level is at its value, a binned one's at the bin centre (``bin_edges`` has one more
    entry than the levels: bin ``k`` is ``[bin_edges[k], bin_edges[k + 1])``, the last one
    closed); a categorical one's at ``0, 1, ...``. A level with no ok run (all its runs
    failed) has ``count == 0`` and NaN statistics; ``std`` is NaN for a single run.
    """

    parameter: str
    metric: str
    categorical: bool
    binned: bool
    labels: tuple[str, ...]
    x: tuple[float, ...]
    bin_edges: tuple[float, ...]
    mean: tuple[float, ...]
    std: tuple[float, ...]
    minimum: tuple[float, ...]
    maximum: tuple[float, ...]
    #: Ok runs with a finite metric value at each level.
    count: tuple[int, ...]
    #: Failed runs at each level.
    failed: tuple[int, ...]
    #: Whether the x axis is best drawn logarithmic (positive values over two decades).
    log_x: bool


def _stats(values: NDArray[np.float64]) -> tuple[float, float, float, float, int]:
    """Mean, std (ddof 1), min, max and count of the finite ``values``; NaN when empty."""
    v = values[np.isfinite(values)]
    n = len(v)
    if n == 0:
        return math.nan, math.nan, math.nan, math.nan, 0
    std = float(np.std(v, ddof=1)) if n > 1 else math.nan
    return float(np.mean(v)), std, float(np.min(v)), float(np.max(v)), n


def main_effects_data(
    df: pd.DataFrame,
    parameters: Sequence[str],
    metrics: Sequence[str] = DEFAULT_METRICS,
    *,
    bins: int = DEFAULT_BINS,
) -> list[MainEffect]:
    """The main effect of each parameter on each metric, parameter-major order.

    The levels are those of all rows (so a level where every run failed still shows, with
    no ok run); a numeric parameter with more than :data:`MAX_GRID_LEVELS` distinct values
    is cut into ``bins`` quantile bins. Rows missing the parameter's value are left out.
    """
    if bins < 1:
        raise ValueError(f"`bins >= 1` must hold, but got bins={bins!r}.")
    _require_columns(df, [*parameters, *metrics])
    ok, failed_rows = _ok_mask(df), _status_is(df, "failed")
    effects = []
    for parameter in parameters:
        levels = _levels(df[parameter], bins=bins)
        assert levels is not None  # bins is given
        n_levels = len(levels.labels)
        failed = tuple(int(np.sum((levels.index == k) & failed_rows)) for k in range(n_levels))
        x = np.asarray(levels.x)
        log_x = bool(
            not levels.categorical and n_levels > 1 and x.min() > 0 and x.max() / x.min() >= 100
        )
        for metric in metrics:
            values = _floats(df[metric])
            stats = [_stats(values[(levels.index == k) & ok]) for k in range(n_levels)]
            effects.append(
                MainEffect(
                    parameter=parameter,
                    metric=metric,
                    categorical=levels.categorical,
                    binned=bool(levels.bin_edges),
                    labels=levels.labels,
                    x=levels.x,
                    bin_edges=levels.bin_edges,
                    mean=tuple(s[0] for s in stats),
                    std=tuple(s[1] for s in stats),
                    minimum=tuple(s[2] for s in stats),
                    maximum=tuple(s[3] for s in stats),
                    count=tuple(s[4] for s in stats),
                    failed=failed,
                    log_x=log_x,
                )
            )
    return effects


def _unique(items: Iterable[str]) -> list[str]:
    return list(dict.fromkeys(items))


def _note(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


def plot_main_effects(data: Sequence[MainEffect]) -> Figure:
    """Draw the main effects: one row per metric, one column per parameter.

    Each panel shows the mean over the ok runs at each level (line and markers; markers
    only for a categorical parameter) and a whisker from the minimum to the maximum.
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    if not data:
        fig = Figure(figsize=(5.0, 3.0), layout="constrained")
        _note(fig.add_subplot(), "no varied parameters")
        return fig
    parameters = _unique(e.parameter for e in data)
    metrics = _unique(e.metric for e in data)
    names = short_names(parameters)
    nrows, ncols = len(metrics), len(parameters)
    fig = Figure(figsize=(0.5 + 3.0 * ncols, 0.5 + 2.4 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, sharey="row", squeeze=False)
    for effect in data:
        row, col = metrics.index(effect.metric), parameters.index(effect.parameter)
        ax = axes[row][col]
        if not effect.labels:
            _note(ax, "no runs")
        elif not any(effect.count):  # every run at every level failed: say so, not blank
            _note(ax, "no ok runs")
        ax.vlines(effect.x, effect.minimum, effect.maximum, color="tab:blue", alpha=0.35, lw=3)
        ax.plot(
            effect.x,
            effect.mean,
            color="tab:blue",
            marker="o",
            ms=4,
            ls="none" if effect.categorical else "-",
            label="mean",
        )
        if effect.categorical:
            ax.set_xticks(effect.x, effect.labels, rotation=30, ha="right")
            ax.set_xlim(-0.5, len(effect.x) - 0.5)
        elif effect.log_x:
            ax.set_xscale("log")
        else:
            ax.xaxis.set_major_locator(MaxNLocator(nbins=4))
        if row == 0:
            ax.set_title(names[effect.parameter], fontsize="medium")
        if row == nrows - 1:
            ax.set_xlabel(effect.parameter + (" (quantile bins)" if effect.binned else ""))
        if col == 0:
            ax.set_ylabel(metric_label(effect.metric))
        ax.grid(True, lw=0.3)
    fig.suptitle("Main effects: mean over ok runs, bars from min to max")
    return fig


# -- heatmap ------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True, slots=True)
class HeatmapData:
    """A metric's mean over the ok runs on a grid of two parameters.

    ``values[i][j]`` is at ``y_labels[i]``, ``x_labels[j]`` (the mean over paths and over
    any other parameter); NaN where the cell has no ok run.
    """

    x: str
    y: str
    metric: str
    x_labels: tuple[str, ...]
    y_labels: tuple[str, ...]
    values: tuple[tuple[float, ...], ...]
    #: Ok runs with a finite metric value in each cell.
    counts: tuple[tuple[int, ...], ...]
    #: Failed runs in each cell.
    failed: tuple[tuple[int, ...], ...]


def heatmap_data(df: pd.DataFrame, x: str, y: str, metric: str) -> HeatmapData | None:
    """The grid of ``metric`` over ``x`` and ``y``; None when either is not on a grid.

    A parameter is on a grid when it is categorical or has at most
    :data:`MAX_GRID_LEVELS` distinct values (over all rows, failed and pending ones too).
    """
    if x == y:
        raise ValueError(f"`x != y` must hold, but got x=y={x!r}.")
    _require_columns(df, [x, y, metric])
    ok, failed_rows = _ok_mask(df), _status_is(df, "failed")
    xl, yl = _levels(df[x], bins=None), _levels(df[y], bins=None)
    if xl is None or yl is None:
        return None
    if xl.categorical and len(xl.labels) > MAX_GRID_LEVELS:
        return None
    if yl.categorical and len(yl.labels) > MAX_GRID_LEVELS:
        return None
    values = _floats(df[metric])
    finite = np.isfinite(values)
    rows_v, rows_n, rows_f = [], [], []
    for i in range(len(yl.labels)):
        cells_v, cells_n, cells_f = [], [], []
        for j in range(len(xl.labels)):
            cell = (yl.index == i) & (xl.index == j)
            picked = values[cell & ok & finite]
            cells_v.append(float(np.mean(picked)) if len(picked) else math.nan)
            cells_n.append(len(picked))
            cells_f.append(int(np.sum(cell & failed_rows)))
        rows_v.append(tuple(cells_v))
        rows_n.append(tuple(cells_n))
        rows_f.append(tuple(cells_f))
    return HeatmapData(
        x=x,
        y=y,
        metric=metric,
        x_labels=xl.labels,
        y_labels=yl.labels,
        values=tuple(rows_v),
        counts=tuple(rows_n),
        failed=tuple(rows_f),
    )


def plot_heatmap(data: HeatmapData) -> Figure:
    """Draw the grid as coloured cells annotated with their values, and a colour bar.

    A cell without an ok run is blank, marked ``failed`` when its runs failed.
    """
    from matplotlib.figure import Figure

    values = np.array(data.values, dtype=float).reshape(len(data.y_labels), len(data.x_labels))
    finite = np.isfinite(values)
    lo = float(values[finite].min()) if finite.any() else 0.0
    hi = float(values[finite].max()) if finite.any() else 1.0
    fig = Figure(
        figsize=(2.0 + 0.9 * len(data.x_labels), 1.5 + 0.6 * len(data.y_labels)),
        layout="constrained",
    )
    ax = fig.add_subplot()
    image = ax.imshow(
        np.ma.masked_invalid(values),
        origin="lower",
        aspect="auto",
        cmap="viridis",
        vmin=lo,
        vmax=hi if hi > lo else lo + 1.0,
    )
    fig.colorbar(image, ax=ax, label=metric_label(data.metric))
    for i, j in np.ndindex(values.shape):
        if finite[i, j]:
            v = float(values[i, j])
            # viridis is light at the top of the range: dark text there, light below.
            light = hi > lo and (v - lo) / (hi - lo) > 0.5
            text, color = format(v, ".3g"), "black" if light else "white"
        else:
            text, color = ("failed" if data.failed[i][j] else ""), "tab:red"
        ax.text(j, i, text, ha="center", va="center", fontsize="small", color=color)
    names = short_names([data.x, data.y])
    ax.set_xticks(range(len(data.x_labels)), data.x_labels)
    ax.set_yticks(range(len(data.y_labels)), data.y_labels)
    ax.set_xlabel(data.x)
    ax.set_ylabel(data.y)
    ax.set_title(
        f"{metric_label(data.metric)}: mean over ok runs by {names[data.x]} and {names[data.y]}",
        fontsize="medium",
    )
    return fig


# -- trade-off ----------------------------------------------------------------------------


def pareto_mask(values: ArrayLike) -> NDArray[np.bool_]:
    """Which rows of the ``n x k`` array are non-dominated, every column minimised.

    Row ``a`` dominates row ``b`` when ``a <= b`` in every column and ``a < b`` in one, so
    equal rows do not dominate each other: duplicates of a front point are all on the front.
    A row with a NaN is never on the front and dominates nothing.
    """
    v = np.asarray(values, dtype=float)
    if v.ndim != 2 or v.shape[1] < 1:
        raise ValueError(f"`values` must be an n x k array with k >= 1, but got {v.shape}.")
    mask = np.zeros(v.shape[0], dtype=bool)
    valid = np.flatnonzero(~np.isnan(v).any(axis=1))
    if len(valid) == 0:
        return mask
    # Distinct rows in lexicographic order: no row is dominated by a later one, so the
    # first remaining row is always on the front; drop the rows it dominates and repeat.
    unique, inverse = np.unique(v[valid], axis=0, return_inverse=True)
    on_front = np.zeros(len(unique), dtype=bool)
    remaining = np.arange(len(unique))
    while len(remaining):
        top = remaining[0]
        on_front[top] = True
        keep = np.any(unique[remaining] < unique[top], axis=1)
        remaining = remaining[keep]
    mask[valid] = on_front[inverse.reshape(-1)]
    return mask


@dataclass(frozen=True, kw_only=True, slots=True)
class ParetoPoint:
    """One ok run in the trade-off figure."""

    run_id: str
    x: float
    y: float
    label: str
    on_front: bool


@dataclass(frozen=True, kw_only=True, slots=True)
class ParetoData:
    """Every ok run as a point of two metrics, both minimised, and the non-dominated ones."""

    x: str
    y: str
    #: Every ok run with finite ``x`` and ``y``, sorted by ``x``, then ``y``, then run id.
    points: tuple[ParetoPoint, ...]
    #: The non-dominated points, sorted the same way (``x`` up, so ``y`` down).
    front: tuple[ParetoPoint, ...]
    #: The front points to label: all of them, or evenly spread ones when too many.
    labelled: tuple[ParetoPoint, ...]


def _run_labels(ok_rows: pd.DataFrame, label_by: Sequence[str]) -> list[str]:
    names = short_names(label_by)
    paths = ok_rows["path"].astype(str).tolist() if "path" in ok_rows.columns else []
    prefix = len(set(paths)) > 1
    run_ids = ok_rows["run_id"].astype(str).tolist()
    columns = {key: ok_rows[key].to_numpy(dtype=object) for key in label_by}
    labels = []
    for k, run_id in enumerate(run_ids):
        parts = [f"{names[key]}={format_value(columns[key][k])}" for key in label_by]
        text = ", ".join(parts) if parts else run_id
        labels.append(f"{paths[k]}: {text}" if prefix else text)
    return labels


def pareto_data(
    df: pd.DataFrame,
    x: str = "steps",
    y: str = "max_position_error",
    label_by: Sequence[str] = (),
    *,
    max_labels: int = MAX_PARETO_LABELS,
) -> ParetoData:
    """The trade-off of ``x`` against ``y`` over the ok runs, both minimised.

    Each point's label is ``"name=value, ..."`` over ``label_by`` (dotted keys shortened
    to their last component), prefixed by the path's name when the runs have several
    paths; the run id when ``label_by`` is empty. Points are runs, not aggregated.
    """
    if max_labels < 0:
        raise ValueError(f"`max_labels >= 0` must hold, but got max_labels={max_labels!r}.")
    _require_columns(df, ["run_id", x, y, *label_by])
    xs, ys = _floats(df[x]), _floats(df[y])
    keep = _ok_mask(df) & np.isfinite(xs) & np.isfinite(ys)
    rows = df[keep]
    labels = _run_labels(rows, label_by)
    xs, ys = xs[keep], ys[keep]
    run_ids = rows["run_id"].astype(str).tolist()
    front = pareto_mask(np.column_stack([xs, ys]))
    order = sorted(range(len(run_ids)), key=lambda k: (xs[k], ys[k], run_ids[k]))
    points = tuple(
        ParetoPoint(
            run_id=run_ids[k],
            x=float(xs[k]),
            y=float(ys[k]),
            label=labels[k],
            on_front=bool(front[k]),
        )
        for k in order
    )
    on_front = tuple(p for p in points if p.on_front)
    if len(on_front) <= max_labels:
        labelled = on_front
    elif max_labels == 0:
        labelled = ()
    else:
        picks = np.unique(np.round(np.linspace(0, len(on_front) - 1, max_labels)).astype(int))
        labelled = tuple(on_front[k] for k in picks)
    return ParetoData(x=x, y=y, points=points, front=on_front, labelled=labelled)


def _wrap_label(label: str, per_line: int = 3) -> str:
    parts = label.split(", ")
    return ",\n".join(", ".join(parts[k : k + per_line]) for k in range(0, len(parts), per_line))


def plot_pareto(data: ParetoData) -> Figure:
    """Draw every run, the front as a step line, and labels on (some of) the front points."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(
        [p.x for p in data.points],
        [p.y for p in data.points],
        ls="none",
        marker="o",
        ms=4,
        color="0.6",
        label=f"runs ({len(data.points)})",
    )
    fx, fy = [p.x for p in data.front], [p.y for p in data.front]
    ax.step(fx, fy, where="post", color="tab:red", lw=1.2, label="non-dominated front")
    ax.plot(fx, fy, ls="none", marker="o", ms=6, color="tab:red")
    for k, point in enumerate(data.labelled):
        note = ax.annotate(
            # Long labels (many varied parameters) wrap after every third setting.
            _wrap_label(point.label),
            (point.x, point.y),
            xytext=(6, 6 if k % 2 == 0 else -12),
            textcoords="offset points",
            fontsize="x-small",
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.8", "alpha": 0.8},
        )
        # Labels may run past the axes; they must not squeeze the axes to nothing.
        note.set_in_layout(False)
    if not data.points:
        _note(ax, "no ok runs")
    ax.set_xlabel(metric_label(data.x))
    ax.set_ylabel(metric_label(data.y))
    ax.set_title(
        f"Trade-off: {len(data.front)} non-dominated of {len(data.points)} ok runs "
        "(both minimised)",
        fontsize="medium",
    )
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper right", fontsize="small")
    return fig


# -- overlay of chosen runs -----------------------------------------------------------------


@dataclass(frozen=True, kw_only=True, slots=True)
class OverlayRun:
    """One labelled run of the overlay (angles in degrees, lengths in mm)."""

    label: str
    color: str
    steps: tuple[int, ...]
    lambda_deg: tuple[float, ...]
    mu_deg: tuple[float, ...]
    position_error: tuple[float, ...]
    limit: float
    correction_steps: tuple[int, ...]
    correction_error: tuple[float, ...]
    #: The generated path: point C at each step.
    x: tuple[float, ...]
    y: tuple[float, ...]
    correction_x: tuple[float, ...]
    correction_y: tuple[float, ...]
    path_name: str


@dataclass(frozen=True, kw_only=True, slots=True)
class DesiredCurve:
    """A desired path, sampled for drawing."""

    name: str
    x: tuple[float, ...]
    y: tuple[float, ...]


@dataclass(frozen=True, kw_only=True, slots=True)
class OverlayData:
    """Chosen runs overlaid, in the order given, and their desired paths (each once)."""

    runs: tuple[OverlayRun, ...]
    desired: tuple[DesiredCurve, ...]


def overlay_data(results: Mapping[str, TrackResult]) -> OverlayData:
    """The data of :func:`plot_overlay`: each labelled run's log, one colour per run."""
    if not results:
        raise ValueError("`results` must hold at least one run, but is empty.")
    from curvtrack.visualization import joints_error_plot_data, path_plot_data

    runs = []
    desired: dict[tuple[str, tuple[float, ...], tuple[float, ...]], DesiredCurve] = {}
    for k, (label, result) in enumerate(results.items()):
        # The single-run figures' data (Figs. 6 and 7), so the overlay agrees with them.
        joints, plane = joints_error_plot_data(result), path_plot_data(result)
        runs.append(
            OverlayRun(
                label=label,
                color=_COLORS[k % len(_COLORS)],
                steps=joints.steps,
                lambda_deg=joints.lambda_deg,
                mu_deg=joints.mu_deg,
                position_error=joints.position_error,
                limit=joints.limit,
                correction_steps=joints.correction_steps,
                correction_error=joints.correction_error,
                x=plane.generated_x,
                y=plane.generated_y,
                correction_x=plane.correction_x,
                correction_y=plane.correction_y,
                path_name=result.path.name,
            )
        )
        key = (result.path.name, plane.desired_x, plane.desired_y)
        desired.setdefault(key, DesiredCurve(name=key[0], x=key[1], y=key[2]))
    return OverlayData(runs=tuple(runs), desired=tuple(desired.values()))


def plot_overlay(data: OverlayData) -> Figure:
    """Draw the chosen runs over each other, Fig. 7-style, one colour per run.

    (a) lambda (solid) and mu (dashed) against the increment number; (b) the position
    error with each run's limit (dotted) and its correction points (open circles); (c) the
    generated paths in the plane over the desired path (black).
    """
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    fig = Figure(figsize=(13.0, 7.5), layout="constrained")
    axes = fig.subplot_mosaic([["joints", "plane"], ["error", "plane"]], width_ratios=[1.2, 1.0])
    ax_j, ax_e, ax_p = axes["joints"], axes["error"], axes["plane"]
    ax_e.sharex(ax_j)
    for curve in data.desired:
        ax_p.plot(
            curve.x, curve.y, color="black", lw=2.0, alpha=0.5, label=f"desired: {curve.name}"
        )
    for run in data.runs:
        ax_j.plot(run.steps, run.lambda_deg, color=run.color, ls="-", label=run.label)
        ax_j.plot(run.steps, run.mu_deg, color=run.color, ls="--")
        ax_e.plot(run.steps, run.position_error, color=run.color, lw=1.2, label=run.label)
        ax_e.axhline(run.limit, color=run.color, ls=":", lw=1.0)
        ax_e.plot(
            run.correction_steps,
            run.correction_error,
            ls="none",
            marker="o",
            mfc="none",
            color=run.color,
        )
        ax_p.plot(run.x, run.y, color=run.color, lw=1.2, ls="--", label=run.label)
        ax_p.plot(run.correction_x, run.correction_y, ls="none", marker="x", ms=5, color=run.color)
    keys = [
        Line2D([], [], color="0.3", ls="-", label=r"$\lambda$"),
        Line2D([], [], color="0.3", ls="--", label=r"$\mu$"),
    ]
    run_handles, _ = ax_j.get_legend_handles_labels()
    ax_j.legend(handles=[*run_handles, *keys], loc="best", fontsize="small")
    ax_j.set_ylabel("joint angle (deg)")
    ax_j.set_title("(a) joint trajectories", loc="left", fontsize="medium")
    ax_e.legend(
        handles=[
            *ax_e.get_legend_handles_labels()[0],
            Line2D([], [], color="0.3", ls=":", label="permissible position error"),
            Line2D([], [], color="0.3", ls="none", marker="o", mfc="none", label="corrections"),
        ],
        loc="upper right",
        fontsize="small",
    )
    ax_e.set_xlabel("increment number")
    ax_e.set_ylabel("position error (mm)")
    ax_e.set_ylim(bottom=0.0)
    ax_e.set_title("(b) position error", loc="left", fontsize="medium")
    ax_p.set_aspect("equal", adjustable="datalim")
    ax_p.set_xlabel("x (mm)")
    ax_p.set_ylabel("y (mm)")
    ax_p.set_title("(c) generated paths (x: corrections)", loc="left", fontsize="medium")
    ax_p.legend(loc="best", fontsize="small")
    for ax in (ax_j, ax_e, ax_p):
        ax.grid(True, lw=0.3)
    fig.suptitle("Chosen runs compared")
    return fig


# -- all figures of a sweep -----------------------------------------------------------------


def write_sweep_figures(
    df: pd.DataFrame,
    parameters: Sequence[str],
    out_dir: str | Path,
    *,
    heatmap_metric: str = "steps",
    dpi: int = 150,
) -> list[Path]:
    """Write the sweep's comparison figures into ``out_dir``; the paths written, in order.

    ``fig_main_effects.png``; ``fig_heatmap.png`` (of ``heatmap_metric``) only when exactly
    two parameters vary, both on a grid; ``fig_pareto.png`` (steps against the maximum
    position error, front points labelled by the parameters).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures: list[tuple[str, Figure]] = [
        ("fig_main_effects.png", plot_main_effects(main_effects_data(df, parameters)))
    ]
    if len(parameters) == 2:
        grid = heatmap_data(df, parameters[0], parameters[1], heatmap_metric)
        if grid is not None:
            figures.append(("fig_heatmap.png", plot_heatmap(grid)))
    figures.append(("fig_pareto.png", plot_pareto(pareto_data(df, label_by=parameters))))
    written = []
    for name, fig in figures:
        path = out / name
        fig.savefig(path, dpi=dpi)
        written.append(path)
    return written
