"""Designs of a study: grids, seeded samples, lists, and their validation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from curvtrack.sweep import designs
from curvtrack.sweep.designs import (
    MAX_RUNS,
    Categorical,
    GridDesign,
    ListDesign,
    QMCDesign,
    RandomDesign,
    Range,
    StudyError,
    parse_design,
    parse_parameter,
    round_significant,
)


def test_grid_is_the_cartesian_product() -> None:
    params = [
        parse_parameter("a", [3, 5, 10]),
        parse_parameter("b", {"low": 0.0005, "high": 0.003, "log": True, "num": 4}),
        parse_parameter("c", {"low": 0.5, "high": 1.5, "step": 0.25}),
    ]
    points = GridDesign().points(params)
    assert len(points) == 3 * 4 * 5
    assert len({tuple(p.values()) for p in points}) == 60
    b = sorted({p["b"] for p in points})
    # log-spaced: constant ratio, ends included
    assert b[0] == pytest.approx(0.0005)
    assert b[-1] == pytest.approx(0.003)
    ratios = [b[k + 1] / b[k] for k in range(3)]
    assert ratios == pytest.approx([6 ** (1 / 3)] * 3, rel=1e-9)
    assert sorted({p["c"] for p in points}) == [0.5, 0.75, 1.0, 1.25, 1.5]
    assert [p["a"] for p in points[:20]] == [3] * 20  # the first parameter varies slowest


def test_step_grid_includes_high_only_when_on_the_step() -> None:
    assert Range(name="x", low=0.0, high=1.0, step=0.3).grid() == [0.0, 0.3, 0.6, 0.9]
    assert Range(name="x", low=0.5, high=3.0, step=0.25).grid()[-1] == 3.0


def test_integer_ranges_round() -> None:
    values = Range(name="max_steps", low=10, high=20, num=4, integer=True).grid()
    assert values == [10, 13, 17, 20]
    assert all(isinstance(v, int) for v in values)


@pytest.mark.parametrize("design", [RandomDesign, QMCDesign])
def test_sampled_designs_are_reproducible_and_in_range(design: type) -> None:
    params = [
        Range(name="a", low=1.0, high=4.0),
        Range(name="b", low=1e-4, high=1e-2, log=True),
        Range(name="c", low=0.5, high=3.0, step=0.25),
        Categorical(name="d", values=("current", "desired")),
    ]
    first = design(samples=64, seed_value=3).points(params)
    again = design(samples=64, seed_value=3).points(params)
    other = design(samples=64, seed_value=4).points(params)
    assert first == again
    assert first != other
    assert all(1.0 <= p["a"] <= 4.0 for p in first)
    assert all(1e-4 <= p["b"] <= 1e-2 for p in first)
    assert all(math.isclose((p["c"] - 0.5) / 0.25, round((p["c"] - 0.5) / 0.25)) for p in first)
    assert {p["d"] for p in first} == {"current", "desired"}
    # log-uniform: about half of the samples below the geometric mean 1e-3
    below = sum(p["b"] < 1e-3 for p in first)
    assert 16 < below < 48


def test_lhs_stratifies_each_dimension() -> None:
    """Latin hypercube: exactly one sample in each of n equal strata per parameter."""
    n = 20
    params = [Range(name="a", low=0.0, high=1.0), Range(name="b", low=0.0, high=1.0)]
    points = QMCDesign(samples=n, seed_value=1, method="lhs").points(params)
    for key in ("a", "b"):
        strata = sorted(math.floor(p[key] * n) for p in points)
        assert strata == list(range(n))


def test_sobol_fills_the_square_better_than_chance() -> None:
    params = [Range(name="a", low=0.0, high=1.0), Range(name="b", low=0.0, high=1.0)]
    points = QMCDesign(samples=64, seed_value=0, method="sobol").points(params)
    # A scrambled Sobol net of 64 points puts exactly 4 in each cell of a 4 x 4 grid.
    cells = [(math.floor(p["a"] * 4), math.floor(p["b"] * 4)) for p in points]
    assert all(cells.count(c) == 4 for c in itertools.product(range(4), repeat=2))


def test_list_design_takes_explicit_runs() -> None:
    d = parse_design({"type": "list", "runs": [{"a": 1}, {"a": 2, "b": "x"}]})
    assert isinstance(d, ListDesign)
    assert d.points([]) == [{"a": 1}, {"a": 2, "b": "x"}]


@pytest.mark.parametrize(
    ("name", "spec", "message"),
    [
        ("p", {"low": 5, "high": 1, "num": 3}, r"parameters\.p: `low <= high` must hold"),
        # Was reported as an option, `--set tracker..x`.
        (
            "tracker..x",
            [1, 2],
            r"^parameters\.tracker\.\.x: malformed key: expected dotted\.key with non-empty parts$",
        ),
        # Its values were infinite and NaN.
        (
            "p",
            {"low": -1e308, "high": 1e308, "num": 3},
            r"^parameters\.p: `high - low` must be finite, but got \(low=-1e\+308, high=1e\+308\)$",
        ),
        ("p", [], r"parameters\.p: the list of values is empty"),
        (
            "p",
            {"low": 0.0, "high": 1.0, "log": True},
            r"parameters\.p: a log range needs `low > 0`",
        ),
        ("p", {"low": 1, "high": 2, "num": 3, "step": 0.5}, r"give `num` or `step`, not both"),
        ("p", {"low": 1, "high": 2, "stp": 0.5}, r"unknown key 'stp'; valid keys: high, int, log"),
        ("p", {"high": 2}, r"a range needs `low`"),
        ("p", {"low": "a", "high": 2}, r"parameters\.p\.low: must be a number"),
        ("p", 3, r"parameters\.p: must be a list of values or a range"),
        ("p", [1, [2]], r"values must be finite numbers or strings"),
        ("p", {"low": 1, "high": 2, "step": -1}, r"`step` must be a finite number > 0"),
        (
            "p",
            {"low": 1, "high": 2, "step": 0},
            r"`step` must be a finite number > 0, but got step=0",
        ),
        # The options of the wrong type.
        ("p", {"low": 1, "high": 2, "num": True}, r"^parameters\.p\.num: must be a whole number"),
        ("p", {"low": 1, "high": 2, "num": 2.5}, r"^parameters\.p\.num: must be a whole number"),
        ("p", {"low": 1, "high": 2, "log": "yes"}, r"^parameters\.p\.log: must be true or false"),
        ("p", {"low": 1, "high": 2, "int": 1}, r"^parameters\.p\.int: must be true or false"),
        ("p", {"low": 1, "high": 2, "step": True}, r"^parameters\.p\.step: must be a number"),
        # An infinite step made one value, NaN.
        (
            "p",
            {"low": 3, "high": 10, "step": math.inf},
            r"^parameters\.p: `step` must be a finite number > 0, but got step=inf$",
        ),
        # An integer past the floats' range raised OverflowError.
        (
            "p",
            {"low": 3, "high": 10**320, "num": 3},
            r"^parameters\.p\.high: must be within the floats' range \(about 1\.8e308\), but "
            r"got an integer of 321 digits$",
        ),
        (
            "p",
            {"low": 1000, "high": 5000, "int": True, "step": 0.5},
            r"parameters\.p: an integer range \(`int: true`\) needs whole-number `low`, "
            r"`high` and `step`, but got \(low=1000\.0, high=5000\.0, step=0\.5\)",
        ),
        (
            "p",
            {"low": 0.5, "high": 5000, "int": True, "log": True},
            r"an integer range .* but got \(low=0\.5, high=5000\.0, step=None\)",
        ),
    ],
)
def test_bad_parameters(name: str, spec: object, message: str) -> None:
    with pytest.raises(StudyError, match=message):
        parse_parameter(name, spec)


def test_grid_needs_num_or_step() -> None:
    with pytest.raises(
        StudyError,
        match=r"a grid needs `num` or `step` for a range, but got neither \(low=1\.0, high=2\.0\)$",
    ):
        GridDesign().points([parse_parameter("p", {"low": 1, "high": 2})])


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ({"type": "factorial"}, r"design\.type: unknown design 'factorial'; valid types: grid"),
        ({"type": "sobol", "samples": "many"}, r"design\.samples: must be an integer"),
        # It said "must be an integer, but got None".
        ({"type": "random"}, r"^design\.samples: required key missing for type random$"),
        ({"type": "sobol", "samples": 0}, r"`samples >= 1` must hold"),
        (
            {"type": "random", "samples": 3, "seed": -1},
            r"design\.seed: `seed >= 0` must hold, but got seed=-1",
        ),
        ({"type": "sobol", "samples": 4, "seed": -2}, r"design\.seed: `seed >= 0` must hold"),
        ({"type": "grid", "samples": 4}, r"unknown key 'samples' for type grid"),
        ({"type": "list", "runs": []}, r"a list design needs at least one run"),
        ({"type": "list", "runs": [1]}, r"design\.runs: must be a list of mappings"),
        # A list as the type, and a key that is not text, raised TypeError and
        # AttributeError.
        ({"type": ["grid"]}, r"^design\.type: unknown design \['grid'\]; valid types: grid"),
        (
            {"type": "list", "runs": [{"tracker.theta_gain": 0.5}, {1: 2}]},
            r"^design\.runs\[1\]: keys must be dotted config keys \(text\), but got 1$",
        ),
        ("grid", r"design: must be a mapping with a `type`"),
    ],
)
def test_bad_designs(spec: object, message: str) -> None:
    with pytest.raises(StudyError, match=message):
        parse_design(spec)


def _one_value(p: Range, u: float) -> float | int:
    """A range's value at ``u``, one value at a time with Python floats."""
    if p.log:
        value = math.exp(math.log(p.low) + u * (math.log(p.high) - math.log(p.low)))
    else:
        value = p.low + u * (p.high - p.low)
    if p.step is not None:
        count = math.floor((p.high - p.low) / p.step + 1e-9)
        value = p.low + min(round((value - p.low) / p.step), count) * p.step
    return round(value) if p.integer else float(f"{value:.12g}")


@pytest.mark.parametrize(
    "parameter",
    [
        Range(name="a", low=3.0, high=15.0),
        Range(name="b", low=1e-4, high=1e-2, log=True),
        Range(name="c", low=1.0, high=9.0, step=0.5),
        Range(name="d", low=20.0, high=400.0, integer=True),
        Range(name="e", low=0.0, high=12.0, step=3.0, integer=True),
        Range(name="f", low=0.1, high=0.1),
    ],
    ids=lambda p: p.name,
)
def test_a_columns_values_are_each_points_value(parameter: Range) -> None:
    """``from_units`` on an array gives what the formula gives one value at a time, to
    the bit: at random points, the ends, and the halfway points of a step grid."""
    rng = np.random.default_rng(4)
    units = np.concatenate([rng.random(4000), [0.0, 1.0, 0.5, 0.25, 0.125, 1.0 / 16]])
    expected = [_one_value(parameter, u) for u in units.tolist()]
    found = parameter.from_units(units)
    assert found == expected
    assert [type(v) for v in found] == [type(v) for v in expected]


def test_rounding_to_12_digits_is_the_text_routes_to_the_bit() -> None:
    """Brute force against ``float(f"{v:.12g}")``: values of every sign and decade
    (subnormal to 1e300), values one unit from their decade's edges, values whose 13th
    digit is a 5 (the rounding's halfway cases), and the special values."""
    rng = np.random.default_rng(12)
    decades = 10.0 ** np.arange(-40, 41, dtype=float)
    values = np.concatenate(
        [
            rng.uniform(-1, 1, 100_000) * 10.0 ** rng.integers(-300, 300, 100_000),
            rng.uniform(0, 20, 100_000),
            np.round(rng.uniform(0, 20, 100_000), 12) + 5e-13,  # ...d5: near half a unit
            decades,
            np.nextafter(decades, 0.0),
            np.nextafter(decades, np.inf),
            [0.0, -0.0, math.nan, math.inf, -math.inf, 5e-324, 999999999999.5, 9.999999999995],
        ]
    )
    expected = np.array([float(f"{v:.12g}") for v in values.tolist()])
    found = round_significant(values)
    assert all(type(v) is float for v in found)
    assert np.array_equal(np.array(found).view(np.int64), expected.view(np.int64))


@pytest.mark.parametrize(
    "design",
    [
        GridDesign(),
        RandomDesign(samples=50, seed_value=2),
        QMCDesign(samples=32, seed_value=2),
        QMCDesign(samples=20, seed_value=2, method="lhs"),
        ListDesign(runs=({"b": 1.0}, {"a": 2.0, "c": 1})),
    ],
    ids=lambda d: type(d).__name__ + getattr(d, "method", ""),
)
def test_a_design_that_says_so_gives_every_point_the_parameters_as_keys(design: object) -> None:
    """The expansion takes a design's word for its points' keys (it does not look at
    each point): the word must hold."""
    params = [
        parse_parameter("c", {"low": 0.5, "high": 1.5, "step": 0.25}),
        parse_parameter("a", [3, 5]),
    ]
    points = design.points(params)  # type: ignore[attr-defined]
    same = all(tuple(point) == ("c", "a") for point in points)
    assert design.keys_are_parameters is same  # type: ignore[attr-defined]


@pytest.mark.parametrize("count", [1, 2, 3, 4, 6])
def test_points_from_columns_are_each_rows_mapping_in_the_names_order(count: int) -> None:
    from curvtrack.sweep.designs import _points_of

    names = [f"tracker.k{j}" for j in range(count)]
    columns: list[list[object]] = [[j * 10 + i for i in range(7)] for j in range(count)]
    points = _points_of(names, columns)  # type: ignore[arg-type]
    expected = [dict(zip(names, row, strict=True)) for row in zip(*columns, strict=True)]
    assert points == expected
    assert all(list(point) == names for point in points)


def test_a_categoricals_column_is_each_points_value() -> None:
    values = ("x", "y", 3, 0.5)
    parameter = Categorical(name="k", values=values)
    units = np.concatenate([np.random.default_rng(5).random(1000), [0.0, 0.25, 0.999999]])
    expected = [values[min(int(u * len(values)), len(values) - 1)] for u in units.tolist()]
    assert parameter.from_units(units) == expected


def test_a_design_is_counted_against_the_runs_a_sweep_holds(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Counted without making the points, exactly at the limit: a grid's product of
    sizes (a step's count included), a sampled design's samples, a list's runs, times the
    paths; a range with no grid is not counted (making the points says why)."""
    assert MAX_RUNS == 5_000_000
    monkeypatch.setattr(designs, "MAX_RUNS", 100)
    ten = Range(name="a", low=0.0, high=9.0, step=1.0)  # 0, 1, ..., 9
    assert ten.grid_size() == len(ten.grid()) == 10
    grid = GridDesign()
    assert grid.size_problem([ten, Categorical(name="b", values=tuple(range(10)))], 1) is None
    message = grid.size_problem([ten, Range(name="b", low=0.0, high=1.0, num=5)], 3)
    assert message == (
        "parameters: the study would have 150 runs (a grid of a 10, b 5 values, on 3 paths), "
        "more than the 100 a sweep holds (it keeps every run's summary row in memory, some "
        "3.5 kB a run); split it into several studies"
    )
    assert grid.size_problem([ten, Range(name="b", low=0.0, high=1.0)], 50) is None
    assert RandomDesign(samples=50).size_problem([ten], 2) is None
    assert RandomDesign(samples=51).size_problem([ten], 2) == (
        "design.samples: the study would have 102 runs (51 samples on 2 paths), more than the "
        "100 a sweep holds (it keeps every run's summary row in memory, some 3.5 kB a run); "
        "split it into several studies"
    )
    assert QMCDesign(samples=101, method="lhs").size_problem([ten], 1) is not None
    runs = ListDesign(runs=tuple({"a": k} for k in range(101)))
    assert runs.size_problem([], 1) is not None
    assert runs.size_problem([], 1).startswith("design.runs: the study would have 101 runs")
    assert ListDesign(runs=runs.runs[:100]).size_problem([], 1) is None


@pytest.mark.parametrize(
    ("low", "step"), [(3.0, 1e-320), (3.0, 1e-30), (3.0, 6.9e-16), (-4.0, 1.3e-14)]
)
def test_a_step_too_small_to_count_its_values_is_refused(low: float, step: float) -> None:
    """A sampled design's quantisation overflowed (``floor(inf)``) and Optuna's decimal
    arithmetic failed on such steps, with tracebacks. The bound is of the span: from
    -4 to 10 mm, 14 mm over 1e15 steps (a span of the sum, 6 mm, would pass 1.3e-14)."""
    with pytest.raises(
        StudyError,
        match=rf"^parameters\.a: `step >= \(high - low\) / 1e15` must hold, but got "
        rf"\(low={low}, high=10\.0, step={step}\)$",
    ):
        Range(name="a", low=low, high=10.0, step=step)


def test_a_step_at_the_bound_counts_its_values_without_overflow() -> None:
    fine = Range(name="a", low=0.0, high=1.0, step=1e-15)
    assert fine.grid_size() in (10**15, 10**15 + 1)  # 1 / 1e-15 rounds below 1e15
    assert GridDesign().size_problem([fine], 1) is not None  # far too many to grid
    values = RandomDesign(samples=3, seed_value=1).points([fine])
    assert all(0.0 <= v["a"] <= 1.0 for v in values)
