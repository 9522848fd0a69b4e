"""Comparison figures of a sweep's results table: their data against hand computations,
then the drawing."""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from curvtrack.mechanisms import RRArm
from curvtrack.paths import PolynomialPath
from curvtrack.results import TrackResult
from curvtrack.settings import TrackerSettings
from curvtrack.sweep.plots import (
    MAX_GRID_LEVELS,
    MainEffect,
    heatmap_data,
    main_effects_data,
    overlay_data,
    pareto_data,
    pareto_mask,
    plot_heatmap,
    plot_main_effects,
    plot_overlay,
    plot_pareto,
    write_sweep_figures,
)
from curvtrack.tracker import track

matplotlib.use("Agg")

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
POS = "tracker.position_error_limit"
CURV = "tracker.curvature_limit"
TANGENT = "tracker.approach_tangent"
#: The metric columns the synthetic tables fill (the engine's table has more).
METRICS = ("steps", "corrections", "max_position_error", "rms_position_error")


def _table(rows: Sequence[dict[str, Any]]) -> pd.DataFrame:
    """A results table: each row's given columns, the rest filled like the engine does.

    A row with ``status="failed"`` gets NaN metrics unless it names them (to check that
    failed rows are left out even when they carry numbers).
    """
    full = []
    for k, row in enumerate(rows):
        failed = row.get("status") == "failed"
        base: dict[str, Any] = {
            "run_id": f"r{k:03d}",
            "path": "paper",
            "status": "ok",
            "error": "boom" if failed else "",
            "wall_time_s": 0.01,
            "termination": "" if failed else "workspace_boundary",
        }
        base.update(dict.fromkeys(METRICS, math.nan if failed else 1.0))
        base.update(row)
        full.append(base)
    return pd.DataFrame(full)


def _effect(effects: list[MainEffect], parameter: str, metric: str) -> MainEffect:
    (found,) = [e for e in effects if e.parameter == parameter and e.metric == metric]
    return found


# -- main effects ---------------------------------------------------------------------------


@pytest.fixture
def grid_table() -> pd.DataFrame:
    """A 2 x 2 grid over two paths, plus failed runs that must not count."""
    rows = [
        {POS: 3.0, TANGENT: "current", "steps": 100, "max_position_error": 3.5, "path": "a"},
        {POS: 3.0, TANGENT: "current", "steps": 120, "max_position_error": 3.1, "path": "b"},
        {POS: 3.0, TANGENT: "desired", "steps": 90, "max_position_error": 4.0, "path": "a"},
        {POS: 3.0, TANGENT: "desired", "steps": 110, "max_position_error": 3.6, "path": "b"},
        {POS: 10.0, TANGENT: "current", "steps": 60, "max_position_error": 11.0, "path": "a"},
        {POS: 10.0, TANGENT: "current", "steps": 70, "max_position_error": 12.0, "path": "b"},
        {POS: 10.0, TANGENT: "desired", "steps": 50, "max_position_error": 10.5, "path": "a"},
        {POS: 10.0, TANGENT: "desired", "status": "failed", "path": "b"},
        # A failed row that carries numbers anyway: still left out.
        {POS: 10.0, TANGENT: "desired", "status": "failed", "steps": 9999, "path": "b"},
    ]
    return _table(rows)


def test_main_effect_means_equal_the_hand_computation(grid_table: pd.DataFrame) -> None:
    effects = main_effects_data(grid_table, [POS, TANGENT], metrics=("steps", "max_position_error"))
    assert [(e.parameter, e.metric) for e in effects] == [
        (POS, "steps"),
        (POS, "max_position_error"),
        (TANGENT, "steps"),
        (TANGENT, "max_position_error"),
    ]
    pos = _effect(effects, POS, "steps")
    assert not pos.categorical
    assert not pos.binned
    assert pos.x == (3.0, 10.0)
    assert pos.labels == ("3", "10")
    assert pos.mean == pytest.approx(((100 + 120 + 90 + 110) / 4, (60 + 70 + 50) / 3))
    assert pos.minimum == (90.0, 50.0)
    assert pos.maximum == (120.0, 70.0)
    assert pos.count == (4, 3)
    assert pos.failed == (0, 2)
    assert pos.std == pytest.approx((np.std([100, 120, 90, 110], ddof=1), 10.0))

    tangent = _effect(effects, TANGENT, "max_position_error")
    assert tangent.categorical
    assert tangent.labels == ("current", "desired")
    assert tangent.x == (0.0, 1.0)
    assert tangent.mean == pytest.approx(((3.5 + 3.1 + 11.0 + 12.0) / 4, (4.0 + 3.6 + 10.5) / 3))
    assert tangent.count == (4, 3)
    assert tangent.failed == (0, 2)


def test_pending_rows_are_neither_ok_nor_failed() -> None:
    df = _table(
        [
            {POS: 1.0, "steps": 10},
            {POS: 1.0, "status": "pending", "steps": 500},
            {POS: 2.0, "status": "failed"},
        ]
    )
    (effect,) = main_effects_data(df, [POS], metrics=("steps",))
    assert effect.count == (1, 0)
    assert effect.failed == (0, 1)
    assert effect.mean[0] == 10.0


def test_object_column_of_numbers_is_numeric() -> None:
    df = _table([{POS: 3}, {POS: 10.0}, {POS: None}])
    df[POS] = pd.Series([3, 10.0, None], dtype=object)
    (effect,) = main_effects_data(df, [POS], metrics=("steps",))
    assert not effect.categorical
    assert effect.x == (3.0, 10.0)
    assert effect.count == (1, 1)  # the row without a value is left out


def test_nullable_integer_metrics_as_the_engine_writes_them(grid_table: pd.DataFrame) -> None:
    df = grid_table.copy()
    df.loc[df["status"] == "failed", "steps"] = np.nan
    df["steps"] = pd.array(df["steps"], dtype="Int64")
    assert df["steps"].isna().sum() == 2
    plain = main_effects_data(grid_table, [POS], metrics=("steps",))
    assert main_effects_data(df, [POS], metrics=("steps",)) == plain
    assert heatmap_data(df, POS, TANGENT, "steps") == heatmap_data(
        grid_table, POS, TANGENT, "steps"
    )
    assert pareto_data(df) == pareto_data(grid_table)


def test_default_metrics() -> None:
    df = _table([{POS: 1.0}, {POS: 2.0}])
    effects = main_effects_data(df, [POS])
    assert [e.metric for e in effects] == ["steps", "corrections", "max_position_error"]


def test_level_where_every_run_failed_has_no_statistics() -> None:
    df = _table(
        [
            {POS: 1.0, "steps": 10},
            {POS: 2.0, "status": "failed"},
            {POS: 2.0, "status": "failed"},
        ]
    )
    (effect,) = main_effects_data(df, [POS], metrics=("steps",))
    assert effect.x == (1.0, 2.0)
    assert effect.count == (1, 0)
    assert effect.failed == (0, 2)
    assert effect.mean[0] == 10.0
    assert math.isnan(effect.mean[1])
    assert math.isnan(effect.std[0])  # a single run has no spread


@pytest.mark.parametrize("bins", [1, 4, 8, 10])
def test_many_valued_parameter_is_binned_counting_every_ok_row_once(bins: int) -> None:
    rng = np.random.default_rng(7)
    values = rng.uniform(0.0005, 0.005, size=97)
    steps = rng.integers(50, 500, size=97)
    failed = rng.random(97) < 0.1
    df = _table(
        [
            {CURV: float(v), "steps": int(s), **({"status": "failed"} if f else {})}
            for v, s, f in zip(values, steps, failed, strict=True)
        ]
    )
    (effect,) = main_effects_data(df, [CURV], metrics=("steps",), bins=bins)
    assert effect.binned
    assert len(effect.x) == len(effect.mean) == len(effect.count) == bins
    assert len(effect.bin_edges) == bins + 1
    assert sum(effect.count) == int(np.sum(~failed))
    assert sum(effect.failed) == int(np.sum(failed))
    edges = np.asarray(effect.bin_edges)
    np.testing.assert_allclose(effect.x, 0.5 * (edges[:-1] + edges[1:]))
    assert edges[0] == values.min()
    assert edges[-1] == values.max()
    # Each ok row falls in exactly one bin, and the bins' means are those of their rows.
    ok_values, ok_steps = values[~failed], steps[~failed].astype(float)
    for k in range(bins):
        last = k == bins - 1
        inside = (ok_values >= edges[k]) & (
            (ok_values <= edges[k + 1]) if last else (ok_values < edges[k + 1])
        )
        assert effect.count[k] == int(np.sum(inside))
        assert effect.mean[k] == pytest.approx(np.mean(ok_steps[inside]))


def test_twelve_distinct_values_are_levels_thirteen_are_binned() -> None:
    twelve = _table([{POS: float(v)} for v in range(MAX_GRID_LEVELS)])
    thirteen = _table([{POS: float(v)} for v in range(MAX_GRID_LEVELS + 1)])
    (kept,) = main_effects_data(twelve, [POS], metrics=("steps",))
    (binned,) = main_effects_data(thirteen, [POS], metrics=("steps",), bins=4)
    assert not kept.binned
    assert kept.x == tuple(float(v) for v in range(MAX_GRID_LEVELS))
    assert kept.bin_edges == ()
    assert binned.binned
    assert len(binned.x) == 4
    assert sum(binned.count) == MAX_GRID_LEVELS + 1


def test_wide_positive_range_asks_for_a_log_axis() -> None:
    df = _table([{CURV: v} for v in (1e-4, 1e-3, 1e-2)] + [{CURV: 5e-3}])
    (effect,) = main_effects_data(df, [CURV], metrics=("steps",))
    assert effect.log_x
    (narrow,) = main_effects_data(_table([{POS: 1.0}, {POS: 5.0}]), [POS], metrics=("steps",))
    assert not narrow.log_x
    # Two levels three decades apart are enough.
    (two,) = main_effects_data(_table([{CURV: 1e-3}, {CURV: 1.0}]), [CURV], metrics=("steps",))
    assert two.log_x


def test_a_level_of_two_runs_has_their_sample_spread() -> None:
    """|a - b| / sqrt(2), the standard deviation of two values with ddof 1 (by hand)."""
    df = _table([{POS: 3.0, "steps": 1}, {POS: 3.0, "steps": 3}, {POS: 5.0, "steps": 7}])
    (effect,) = main_effects_data(df, [POS], metrics=("steps",))
    assert effect.std[0] == pytest.approx(math.sqrt(2.0), rel=1e-12)
    assert effect.count == (2, 1)


@pytest.mark.parametrize("values", [["a", None, "b"], [True, 2.0, 3.0]])
def test_an_object_column_of_texts_or_booleans_is_categorical(values: list[Any]) -> None:
    df = _table([{POS: v} for v in values])
    df[POS] = pd.Series(values, dtype=object)
    (effect,) = main_effects_data(df, [POS], metrics=("steps",))
    assert effect.categorical


def test_a_boolean_value_is_labelled_by_its_name() -> None:
    from curvtrack.sweep.plots import format_value

    assert [format_value(v) for v in (True, np.bool_(False), 3.0, 0.0009)] == [
        "True",
        "False",
        "3",
        "0.0009",
    ]


def test_missing_column_is_reported() -> None:
    with pytest.raises(ValueError, match=r"must have the columns \['tracker.nope'\]"):
        main_effects_data(_table([{POS: 1.0}]), ["tracker.nope"])


def test_plot_data_is_frozen(grid_table: pd.DataFrame) -> None:
    effect = main_effects_data(grid_table, [POS])[0]
    with pytest.raises(dataclasses.FrozenInstanceError, match="cannot assign to field 'mean'"):
        effect.mean = ()  # type: ignore[misc]
    with pytest.raises(TypeError, match=r"takes 1 positional argument but 3 were given"):
        MainEffect("p", "m")  # type: ignore[misc]


# -- heatmap --------------------------------------------------------------------------------


def test_heatmap_pivot_equals_the_hand_values(grid_table: pd.DataFrame) -> None:
    grid = heatmap_data(grid_table, POS, TANGENT, "steps")
    assert grid is not None
    assert grid.x_labels == ("3", "10")
    assert grid.y_labels == ("current", "desired")
    # Rows: tangent; columns: position error limit; the mean over both paths.
    assert grid.values == (((100 + 120) / 2, (60 + 70) / 2), ((90 + 110) / 2, 50.0))
    assert grid.counts == ((2, 2), (2, 1))
    assert grid.failed == ((0, 0), (0, 2))


def test_heatmap_averages_over_other_parameters() -> None:
    rows = [
        {POS: p, CURV: c, TANGENT: t, "steps": 10 * p + 1000 * c + (5 if t == "desired" else 0)}
        for p, c, t in itertools.product((1.0, 2.0), (0.001, 0.002), ("current", "desired"))
    ]
    grid = heatmap_data(_table(rows), CURV, POS, "steps")
    assert grid is not None
    expected = [[10 * p + 1000 * c + 2.5 for c in (0.001, 0.002)] for p in (1.0, 2.0)]
    np.testing.assert_allclose(grid.values, expected)
    assert grid.counts == ((2, 2), (2, 2))


def test_cell_without_ok_runs_is_nan() -> None:
    rows = [
        {POS: 1.0, TANGENT: "current", "steps": 5},
        {POS: 2.0, TANGENT: "current", "steps": 7},
        {POS: 1.0, TANGENT: "desired", "steps": 9},
        {POS: 2.0, TANGENT: "desired", "status": "failed"},
    ]
    grid = heatmap_data(_table(rows), POS, TANGENT, "steps")
    assert grid is not None
    assert grid.values[0] == (5.0, 7.0)
    assert grid.values[1][0] == 9.0
    assert math.isnan(grid.values[1][1])
    assert grid.failed[1][1] == 1


def test_heatmap_is_none_off_a_grid() -> None:
    rows = [{POS: float(k), CURV: 0.001 * (k % 3), "steps": k} for k in range(MAX_GRID_LEVELS + 1)]
    df = _table(rows)
    assert heatmap_data(df, POS, CURV, "steps") is None
    assert heatmap_data(df, CURV, POS, "steps") is None
    # Failed runs count towards the design: 12 ok values plus a failed 13th is no grid.
    rows[-1]["status"] = "failed"
    assert heatmap_data(_table(rows), POS, CURV, "steps") is None


def test_heatmap_needs_two_parameters(grid_table: pd.DataFrame) -> None:
    with pytest.raises(ValueError, match=r"`x != y` must hold"):
        heatmap_data(grid_table, POS, POS, "steps")


# -- trade-off ------------------------------------------------------------------------------


def _brute_force_front(values: np.ndarray) -> np.ndarray:
    n = len(values)
    front = np.ones(n, dtype=bool)
    for i in range(n):
        if np.isnan(values[i]).any():
            front[i] = False
            continue
        for j in range(n):
            if np.isnan(values[j]).any():
                continue
            if np.all(values[j] <= values[i]) and np.any(values[j] < values[i]):
                front[i] = False
                break
    return front


@pytest.mark.parametrize(("n", "k", "seed"), [(1, 2, 0), (40, 2, 1), (200, 2, 2), (150, 3, 3)])
def test_pareto_mask_equals_brute_force_with_ties_and_duplicates(n: int, k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    values = rng.integers(0, 8, size=(n, k)).astype(float)  # few values: many ties
    if n > 5:
        values[n // 2] = values[0]  # an exact duplicate
        values[3, 0] = np.nan
    np.testing.assert_array_equal(pareto_mask(values), _brute_force_front(values))


def test_pareto_mask_on_continuous_data_and_one_column() -> None:
    rng = np.random.default_rng(11)
    values = rng.normal(size=(300, 2))
    np.testing.assert_array_equal(pareto_mask(values), _brute_force_front(values))
    column = np.array([[3.0], [1.0], [2.0], [1.0]])
    np.testing.assert_array_equal(pareto_mask(column), [False, True, False, True])


def test_pareto_mask_edge_cases() -> None:
    assert pareto_mask(np.empty((0, 2))).shape == (0,)
    np.testing.assert_array_equal(pareto_mask([[np.nan, 1.0], [np.nan, 0.0]]), [False, False])
    # Equal points: neither dominates the other.
    np.testing.assert_array_equal(pareto_mask([[1.0, 1.0], [1.0, 1.0]]), [True, True])
    # Equal in one coordinate, better in the other: dominated.
    np.testing.assert_array_equal(pareto_mask([[1.0, 2.0], [1.0, 1.0]]), [False, True])
    with pytest.raises(ValueError, match=r"n x k array"):
        pareto_mask(np.array([1.0, 2.0]))


@pytest.fixture
def tradeoff_table() -> pd.DataFrame:
    points = [
        # (steps, max error, pos limit, curvature limit)
        (100, 2.0, 1.0, 0.0005),  # front
        (80, 3.0, 2.0, 0.0005),  # front
        (80, 4.0, 3.0, 0.0005),  # dominated by (80, 3)
        (60, 6.0, 5.0, 0.001),  # front
        (60, 6.0, 5.0, 0.0015),  # duplicate of a front point: front
        (90, 6.0, 4.0, 0.001),  # dominated
        (120, 2.0, 1.0, 0.002),  # dominated by (100, 2): equal error, more steps
        (40, 10.0, 10.0, 0.0009),  # front
    ]
    rows: list[dict[str, Any]] = [
        {"steps": s, "max_position_error": e, POS: p, CURV: c} for s, e, p, c in points
    ]
    rows.append({POS: 0.5, CURV: 0.0001, "status": "failed"})
    return _table(rows)


def test_front_of_a_hand_made_set(tradeoff_table: pd.DataFrame) -> None:
    data = pareto_data(tradeoff_table, label_by=[POS, CURV])
    assert (data.x, data.y) == ("steps", "max_position_error")
    assert len(data.points) == 8  # the failed run is not a point
    assert [(p.x, p.y) for p in data.front] == [
        (40, 10.0),
        (60, 6.0),
        (60, 6.0),
        (80, 3.0),
        (100, 2.0),
    ]
    assert [p.run_id for p in data.front] == ["r007", "r003", "r004", "r001", "r000"]
    assert [(p.x, p.y) for p in data.points] == sorted((p.x, p.y) for p in data.points)
    dominated = {p.run_id for p in data.points if not p.on_front}
    assert dominated == {"r002", "r005", "r006"}
    assert data.labelled == data.front


def test_labels_use_the_shortened_parameter_names(tradeoff_table: pd.DataFrame) -> None:
    data = pareto_data(tradeoff_table, label_by=[POS, CURV])
    labels = {p.run_id: p.label for p in data.points}
    assert labels["r007"] == "position_error_limit=10, curvature_limit=0.0009"
    assert labels["r000"] == "position_error_limit=1, curvature_limit=0.0005"
    assert all("tracker." not in label for label in labels.values())
    unlabelled = pareto_data(tradeoff_table)
    assert [p.label for p in unlabelled.front] == [p.run_id for p in unlabelled.front]


def test_colliding_short_names_keep_the_full_key() -> None:
    df = _table([{"tracker.limit": 1.0, "arm.limit": 2.0, "tracker.approach_tangent": "current"}])
    (point,) = pareto_data(df, label_by=["tracker.limit", "arm.limit", TANGENT]).points
    assert point.label == "tracker.limit=1, arm.limit=2, approach_tangent=current"


def test_labels_name_the_path_when_runs_have_several() -> None:
    df = _table(
        [
            {POS: 1.0, "path": "sine", "steps": 1, "max_position_error": 2.0},
            {POS: 2.0, "path": "paper", "steps": 2, "max_position_error": 1.0},
        ]
    )
    data = pareto_data(df, label_by=[POS])
    assert [p.label for p in data.points] == [
        "sine: position_error_limit=1",
        "paper: position_error_limit=2",
    ]


def test_at_most_twelve_front_points_are_labelled() -> None:
    rows = [{POS: float(k), "steps": k, "max_position_error": 100.0 - k} for k in range(30)]
    data = pareto_data(_table(rows), label_by=[POS])
    assert len(data.front) == 30
    assert len(data.labelled) == 12
    assert data.labelled[0] == data.front[0]
    assert data.labelled[-1] == data.front[-1]
    assert set(data.labelled) <= set(data.front)
    assert pareto_data(_table(rows), max_labels=0).labelled == ()
    one = pareto_data(_table(rows), label_by=[POS], max_labels=1)
    assert one.labelled == (data.front[0],)  # the front's first point alone


def test_other_metrics_can_be_traded(tradeoff_table: pd.DataFrame) -> None:
    data = pareto_data(tradeoff_table, x="corrections", y="rms_position_error")
    # Every ok run has corrections = rms = 1: all equal, so all non-dominated.
    assert len(data.front) == len(data.points) == 8


# -- overlay --------------------------------------------------------------------------------


@pytest.fixture
def runs(paper_arm: RRArm, paper_path: PolynomialPath) -> dict[str, TrackResult]:
    lam0, mu0 = math.radians(-10.0), math.radians(20.0)
    return {
        "paper settings": track(paper_arm, paper_path, TrackerSettings(), lam0, mu0),
        "best": track(paper_arm, paper_path, TrackerSettings(position_error_limit=3.0), lam0, mu0),
    }


def test_overlay_data_equals_the_runs_logs(
    runs: dict[str, TrackResult], paper_path: PolynomialPath
) -> None:
    data = overlay_data(runs)
    assert [run.label for run in data.runs] == ["paper settings", "best"]
    assert len({run.color for run in data.runs}) == 2
    for run, result in zip(data.runs, runs.values(), strict=True):
        log = result.log
        assert run.steps == tuple(log.step)
        np.testing.assert_allclose(run.lambda_deg, np.degrees(log.lam), rtol=0, atol=1e-12)
        np.testing.assert_allclose(run.mu_deg, np.degrees(log.mu), rtol=0, atol=1e-12)
        assert run.position_error == tuple(log.position_error)
        assert run.x == tuple(log.x)
        assert run.y == tuple(log.y)
        flagged = [k for k, c in enumerate(log.correction) if c]
        assert run.correction_steps == tuple(log.step[k] for k in flagged)
        assert run.correction_error == tuple(log.position_error[k] for k in flagged)
        assert run.correction_x == tuple(log.x[k] for k in flagged)
        assert len(run.correction_steps) == result.summary.corrections
        assert run.path_name == "paper"
    assert [run.limit for run in data.runs] == [10.0, 3.0]
    # Both runs track the same path: it is drawn once.
    (desired,) = data.desired
    x, y = paper_path.sample(len(desired.x))
    assert desired.x == tuple(x)
    assert desired.y == tuple(y)


def test_overlay_needs_a_run() -> None:
    with pytest.raises(ValueError, match=r"at least one run"):
        overlay_data({})


# -- drawing --------------------------------------------------------------------------------


def _line(ax: Any, label: str) -> Any:
    lines = [line for line in ax.get_lines() if line.get_label() == label]
    assert len(lines) == 1, [line.get_label() for line in ax.get_lines()]
    return lines[0]


def test_plot_main_effects_draws_the_means(grid_table: pd.DataFrame) -> None:
    metrics = ("steps", "corrections", "max_position_error")
    effects = main_effects_data(grid_table, [POS, TANGENT], metrics=metrics)
    fig = plot_main_effects(effects)
    assert isinstance(fig, Figure)
    axes = [ax for ax in fig.axes if ax.get_lines()]
    assert len(axes) == len(effects) == 6
    grid = np.array(fig.axes).reshape(3, 2)  # one row per metric, one column per parameter
    for effect in effects:
        row, col = metrics.index(effect.metric), [POS, TANGENT].index(effect.parameter)
        mean = _line(grid[row, col], "mean")
        np.testing.assert_array_equal(mean.get_xdata(), effect.x)
        np.testing.assert_array_equal(mean.get_ydata(), effect.mean)
    assert grid[0, 0].get_title() == "position_error_limit"
    assert [t.get_text() for t in grid[2, 1].get_xticklabels()] == ["current", "desired"]


def test_plot_main_effects_without_parameters() -> None:
    fig = plot_main_effects([])
    assert [t.get_text() for t in fig.axes[0].texts] == ["no varied parameters"]


def test_plot_main_effects_says_when_no_run_is_ok(grid_table: pd.DataFrame) -> None:
    """A study whose every run failed drew blank axes, with no word of why."""
    failed = grid_table.assign(status="failed")
    fig = plot_main_effects(main_effects_data(failed, [POS, TANGENT], metrics=("steps",)))
    assert [[t.get_text() for t in ax.texts] for ax in fig.axes] == [["no ok runs"]] * 2
    ok = plot_main_effects(main_effects_data(grid_table, [POS], metrics=("steps",)))
    assert not ok.axes[0].texts


def test_plot_heatmap_draws_the_grid(grid_table: pd.DataFrame) -> None:
    grid = heatmap_data(grid_table, POS, TANGENT, "max_position_error")
    assert grid is not None
    fig = plot_heatmap(grid)
    ax = fig.axes[0]
    (image,) = ax.get_images()
    np.testing.assert_allclose(np.ma.filled(image.get_array(), np.nan), grid.values)
    texts = [t.get_text() for t in ax.texts]
    assert texts == ["3.3", "11.5", "3.8", "10.5"]
    assert len(fig.axes) == 2  # the colour bar


def test_plot_heatmap_marks_failed_cells() -> None:
    rows = [
        {POS: 1.0, TANGENT: "current", "steps": 5},
        {POS: 2.0, TANGENT: "current", "status": "failed"},
    ]
    grid = heatmap_data(_table(rows), POS, TANGENT, "steps")
    assert grid is not None
    texts = [t.get_text() for t in plot_heatmap(grid).axes[0].texts]
    assert texts == ["5", "failed"]


def test_plot_pareto_draws_the_front_as_a_step_line(tradeoff_table: pd.DataFrame) -> None:
    data = pareto_data(tradeoff_table, label_by=[POS, CURV])
    fig = plot_pareto(data)
    ax = fig.axes[0]
    every = _line(ax, "runs (8)")
    np.testing.assert_array_equal(every.get_xdata(), [p.x for p in data.points])
    np.testing.assert_array_equal(every.get_ydata(), [p.y for p in data.points])
    front = _line(ax, "non-dominated front")
    assert front.get_drawstyle() == "steps-post"
    np.testing.assert_array_equal(front.get_xdata(), [p.x for p in data.front])
    np.testing.assert_array_equal(front.get_ydata(), [p.y for p in data.front])
    assert [t.get_text() for t in ax.texts] == [p.label for p in data.labelled]


def test_plot_pareto_with_no_ok_run() -> None:
    data = pareto_data(_table([{POS: 1.0, "status": "failed"}]), label_by=[POS])
    assert data.points == data.front == ()
    assert isinstance(plot_pareto(data), Figure)


def test_plot_overlay_draws_each_run(runs: dict[str, TrackResult]) -> None:
    data = overlay_data(runs)
    fig = plot_overlay(data)
    by_title = {ax.get_title(loc="left")[:3]: ax for ax in fig.axes}
    joints, error, plane = by_title["(a)"], by_title["(b)"], by_title["(c)"]
    for run in data.runs:
        lines = [line for line in joints.get_lines() if line.get_color() == run.color]
        lam, mu = lines
        np.testing.assert_array_equal(lam.get_xdata(), run.steps)
        np.testing.assert_array_equal(lam.get_ydata(), run.lambda_deg)
        np.testing.assert_array_equal(mu.get_ydata(), run.mu_deg)
        err, limit, marks = [line for line in error.get_lines() if line.get_color() == run.color]
        np.testing.assert_array_equal(err.get_ydata(), run.position_error)
        np.testing.assert_array_equal(limit.get_ydata(), [run.limit, run.limit])
        np.testing.assert_array_equal(marks.get_xdata(), run.correction_steps)
        np.testing.assert_array_equal(marks.get_ydata(), run.correction_error)
        generated = _line(plane, run.label)
        np.testing.assert_array_equal(generated.get_xdata(), run.x)
        np.testing.assert_array_equal(generated.get_ydata(), run.y)
    desired = _line(plane, "desired: paper")
    np.testing.assert_array_equal(desired.get_xdata(), data.desired[0].x)


# -- files ----------------------------------------------------------------------------------


def _assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert len(data) > 1000
    assert data.startswith(PNG_SIGNATURE)


def test_write_sweep_figures_on_a_two_parameter_grid(
    grid_table: pd.DataFrame, tmp_path: Path
) -> None:
    out = tmp_path / "figures"
    written = write_sweep_figures(grid_table, [POS, TANGENT], out)
    assert written == [
        out / "fig_main_effects.png",
        out / "fig_heatmap.png",
        out / "fig_pareto.png",
    ]
    for path in written:
        _assert_png(path)


def test_write_sweep_figures_without_a_grid(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    rows = [
        {
            POS: float(rng.uniform(1, 10)),
            CURV: float(rng.uniform(5e-4, 5e-3)),
            "steps": int(rng.integers(50, 300)),
            "max_position_error": float(rng.uniform(1, 12)),
        }
        for _ in range(40)
    ]
    written = write_sweep_figures(_table(rows), [POS, CURV], tmp_path)
    assert [p.name for p in written] == ["fig_main_effects.png", "fig_pareto.png"]
    for path in written:
        _assert_png(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig_main_effects.png", "fig_pareto.png"]


def test_write_sweep_figures_with_three_parameters(tmp_path: Path) -> None:
    rows = [
        {POS: p, CURV: c, TANGENT: t, "steps": 100 * p, "max_position_error": 3 * c * 1000}
        for p, c, t in itertools.product((1.0, 2.0), (0.001, 0.002), ("current", "desired"))
    ]
    written = write_sweep_figures(_table(rows), [POS, CURV, TANGENT], tmp_path)
    assert [p.name for p in written] == ["fig_main_effects.png", "fig_pareto.png"]


def test_overlay_saves_as_png(runs: dict[str, TrackResult], tmp_path: Path) -> None:
    target = tmp_path / "overlay.png"
    plot_overlay(overlay_data(runs)).savefig(target)
    _assert_png(target)


def test_importing_the_plots_does_not_import_matplotlib_or_pandas() -> None:
    import subprocess
    import sys

    code = (
        "import sys, curvtrack.sweep.plots; "
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported'; "
        "assert 'pandas' not in sys.modules, 'pandas imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
