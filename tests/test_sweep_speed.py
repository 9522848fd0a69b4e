"""The sweep's fast paths: quick expansion, the worker's rows, the store, the pool."""

from __future__ import annotations

import errno
import itertools
import json
import math
import os
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest

from curvtrack.config import ConfigError, config_from_dict, config_text, packaged_config
from curvtrack.sweep import engine as engine_module
from curvtrack.sweep import load_study, run, run_study
from curvtrack.sweep.store import ResultsStore, atomic_write, table_frame
from curvtrack.sweep.study import Expansion, Study, run_id_of, study_from_dict
from curvtrack.sweep.worker import run_batch, run_one

TIMING = ["wall_time_s"]


def _random_study(
    write_study: Callable[..., Path], name: str, samples: int, parameter: str, paths: str = ""
) -> Study:
    """A random study of one tracker parameter, on the base path or the named paths (a
    name is one of ``configs/paths``, a file ending in ``.yaml`` is beside the study)."""
    lines = [
        f"name: {name}",
        "base: {configs}/paper_table1.yaml",
        f"design: {{{{type: random, samples: {samples}, seed: 1}}}}",
        f"parameters: {{{{tracker.{parameter}}}}}",
    ]
    if paths:
        names = [p.strip() for p in paths.split(",")]
        files = ", ".join(
            p if p.endswith(".yaml") else f"{{configs}}/paths/{p}.yaml" for p in names
        )
        lines.append(f"paths: [{files}]")
    return load_study(write_study("\n".join(lines) + "\n"))


def _slow(study, spec):  # type: ignore[no-untyped-def]
    """The run id and resolved config by the full validation of the raw config."""
    raw = study.config_for(spec.point, dict(study.paths)[spec.path])
    try:
        resolved = config_from_dict(raw, origin=study.name).resolved()
    except ConfigError as exc:
        return run_id_of(raw), None, str(exc)
    return run_id_of(resolved), resolved, ""


def test_quick_expansion_gives_the_full_validations_ids_and_configs(
    write_study: Callable[..., Path],
) -> None:
    """Every kind of tracker value (float, int, open choice, an int for a float, values
    a check rejects together), on a polynomial and a spline path; and a non-tracker key."""
    study = load_study(
        write_study(
            """
            name: quick
            base: {configs}/paper_table1.yaml
            design: {{type: random, samples: 150, seed: 3}}
            parameters:
              tracker.position_error_limit: {{low: 3, high: 15, int: true}}
              tracker.increment_large_deg: {{low: 0.2, high: 3.0}}
              tracker.max_steps: {{low: 20, high: 400, int: true}}
              tracker.approach_tangent: [current, desired]
              tracker.theta_gain: [0.5, 1, 0.25]
              tracker.increment_small_deg: [0.25, 2.5]
            paths: [{configs}/paths/paper.yaml, {configs}/paths/sine.yaml]
            """
        )
    )
    specs = study.expand()
    assert len(specs) == 300
    assert any(s.config is None for s in specs)
    assert any(s.config is not None for s in specs)
    for spec in specs:
        run_id, resolved, error = _slow(study, spec)
        assert spec.run_id == run_id
        assert spec.config == resolved
        assert spec.error == error
        if resolved is not None:
            assert run_id_of(spec.config) == spec.run_id

    listed = load_study(
        write_study(
            """
            name: listed
            base: {configs}/paper_table1.yaml
            design:
              type: list
              runs:
                - {{mechanism.l2: 480.0}}
                - {{tracker.position_error_limit: 4.0, mechanism.l1: 510.0}}
                - {{tracker.increment_small_deg: 2.0}}  # above the base's large one
                - {{tracker.initial_driving: mu}}
            """
        )
    )
    for spec in listed.expand():
        assert (spec.run_id, spec.config, spec.error) == _slow(listed, spec)


def test_whole_numbers_and_open_choices_take_the_quick_route(
    write_study: Callable[..., Path],
) -> None:
    """``max_steps`` and ``initial_driving`` varied: every run is a quick block's, with the
    run id, config text and config the full validation gives (an int key's values were
    once left to the full validation, one by one)."""
    study = load_study(
        write_study(
            """
            name: kinds
            base: {configs}/paper_table1.yaml
            design: {{type: grid}}
            parameters:
              tracker.max_steps: [100, 200]
              tracker.initial_driving: [lambda, mu]
            """
        )
    )
    expansion = study.expand_columns()
    assert sum(len(block.rows) for block in expansion.quick) == 4
    expected = [_slow(study, spec) for spec in study.expand()]
    assert expansion.run_ids == [run_id for run_id, _, _ in expected]
    assert expansion.config_texts() == [config_text(resolved) for _, resolved, _ in expected]


def test_a_listed_run_that_varies_nothing_is_the_base_run(
    write_study: Callable[..., Path],
) -> None:
    """``- {}`` in a list design: the base config as it is, by the quick route as by the
    full validation (its text, with no varied value, was never made)."""
    study = load_study(
        write_study(
            """
            name: empty
            base: {configs}/paper_table1.yaml
            design:
              type: list
              runs:
                - {{}}
                - {{tracker.position_error_limit: 4.0}}
            """
        )
    )
    expected = [_slow(study, spec) for spec in study.expand()]
    expansion = study.expand_columns()
    assert expansion.run_ids == [run_id for run_id, _, _ in expected]
    assert expansion.config_texts() == [config_text(resolved) for _, resolved, _ in expected]
    base = config_from_dict(study.config_for({}, study.paths[0][1])).resolved()
    assert expected[0][1] == base


@pytest.mark.parametrize("paths", ["", "paper, sine"])
def test_the_tables_ids_and_config_texts_are_each_runs_own(
    write_study: Callable[..., Path], paths: str
) -> None:
    """``Expansion.run_ids`` and ``config_texts`` (the table's ``run_id`` and ``config``),
    on one path (a block's runs consecutive) and on two (interleaved), the study expanded
    at once and in chunks: each run's own, by the full validation of its raw config."""
    study = _random_study(
        write_study, "columns", 150, "increment_large_deg: {{low: 0.5, high: 3}}", paths
    )
    expected = [_slow(study, spec) for spec in study.expand()]
    assert all(resolved is not None for _, resolved, _ in expected)
    ids = [run_id for run_id, _, _ in expected]
    texts = [config_text(resolved) for _, resolved, _ in expected]
    chunks = list(study.iter_columns(64, first=16))
    assert len(chunks) > 2
    for chunk in chunks:  # its runs from ``offset`` on
        runs = slice(chunk.offset, chunk.offset + len(chunk.paths))
        assert chunk.run_ids == ids[runs]
        assert chunk.config_texts() == texts[runs]
    for expansion in (study.expand_columns(), Expansion.join(chunks)):
        assert [len(block.rows) for block in expansion.quick]  # the quick route
        assert expansion.run_ids == ids
        assert expansion.config_texts() == texts


def test_a_list_designs_runs_of_other_keys_keep_their_ids_and_config_texts(
    tmp_path: Path,
) -> None:
    """Runs that vary other keys, alternating: the quick block holds them group by
    group (its rows 0, 2, 4, 1, 3, 5), and each run's id and text stay its own."""
    runs = [
        {"tracker.position_error_limit": 4.0},
        {"tracker.theta_gain": 0.6},
        {"tracker.position_error_limit": 5.0},
        {"tracker.theta_gain": 0.7},
        {"tracker.position_error_limit": 6.0},
        {"tracker.theta_gain": 0.8},
    ]
    study = study_from_dict(
        {
            "name": "alternating",
            "base": str(packaged_config("paper_table1")),
            "design": {"type": "list", "runs": runs},
        },
        source=tmp_path / "study.yaml",
    )
    expansion = study.expand_columns()
    assert [block.rows for block in expansion.quick] == [[0, 2, 4, 1, 3, 5]]
    expected = [_slow(study, spec) for spec in study.expand()]
    assert expansion.run_ids == [run_id for run_id, _, _ in expected]
    assert expansion.config_texts() == [config_text(config) for _, config, _ in expected]
    for setting, text in zip(runs, expansion.config_texts(), strict=True):
        ((key, value),) = setting.items()
        assert f'"{key.removeprefix("tracker.")}":{value!r}' in text


def test_templates_kept_for_the_process_follow_the_base_and_the_path(
    write_study: Callable[..., Path],
) -> None:
    """Studies in one process on two bases that differ in one tracker value, each on its
    base's own path and on the same path given as a file (which moves the start pose): a
    template is kept for each base and path, so every run is what the full validation
    gives it, whatever ran before."""
    configs = Path(__file__).resolve().parents[1] / "configs"
    base = (configs / "paper_table1.yaml").read_text()
    assert "theta_gain: 0.5" in base
    folder = write_study("name: unused\n", name="unused.yaml").parent
    (folder / "other.yaml").write_text(base.replace("theta_gain: 0.5", "theta_gain: 0.75"))
    seen = set()
    for base_file in ("{configs}/paper_table1.yaml", "other.yaml", "{configs}/paper_table1.yaml"):
        for paths in ("", "paths: [{configs}/paths/paper.yaml]"):
            study = load_study(
                write_study(
                    f"""
                    name: kept
                    base: {base_file}
                    design: {{{{type: random, samples: 4, seed: 5}}}}
                    parameters:
                      tracker.position_error_limit: {{{{low: 3, high: 15}}}}
                    {paths}
                    """
                )
            )
            for spec in study.expand():
                assert (spec.run_id, spec.config, spec.error) == _slow(study, spec)
                assert spec.config is not None
                seen.add((spec.config["tracker"]["theta_gain"], str(spec.config["mechanism"])))
    assert {gain for gain, _ in seen} == {0.5, 0.75}
    assert len({mechanism for _, mechanism in seen}) == 2  # the base pose, and the path's


def test_worker_rows_equal_the_reference_rows_but_for_the_engine(
    write_study: Callable[..., Path],
) -> None:
    study = _random_study(
        write_study, "rows", 6, "position_error_limit: {{low: 3, high: 12}}", "paper, sine"
    )
    batch = [(s.run_id, s.config) for s in study.expand()]
    fast = run_batch(batch)
    reference = [run_one(run_id, config) for run_id, config in batch]
    for a, b in zip(fast, reference, strict=True):
        assert a["engine"] == "fast"
        assert b["engine"] == "reference"
        assert (
            a["config"]
            == b["config"]
            == json.dumps(
                dict(batch[fast.index(a)][1]), sort_keys=True, separators=(",", ":"), allow_nan=True
            )
        )
        drop = ("engine", "wall_time_s")
        assert {k: v for k, v in a.items() if k not in drop} == {
            k: v for k, v in b.items() if k not in drop
        }


def test_engine_column_and_fallback_through_a_real_parallel_sweep(
    tmp_path: Path, write_study: Callable[..., Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    """On two threads: a waypoint path runs on the fast engine; a setting the fast
    engine leaves (a boundary margin beyond the initial pose's) goes to the reference,
    which reports it, and the table says which engine gave each row."""
    monkeypatch.setenv("CURVTRACK_POOL_STARTUP_S", "0")
    study = write_study(
        """
        name: engines
        base: {configs}/paper_table1.yaml
        design: {{type: grid}}
        parameters:
          tracker.position_error_limit: [4, 8, 12]
          tracker.boundary_margin: [0.1, 5000.0]
        paths: [{configs}/paths/sine.yaml, {configs}/paths/circle.yaml]
        """,
    )
    table = run(study, workers=2, out=tmp_path / "out", progress=False)
    assert len(table) == 12
    normal = table["tracker.boundary_margin"] == 0.1
    assert (table.loc[normal, "engine"] == "fast").all()
    assert (table.loc[normal, "status"] == "ok").all()
    assert (table.loc[~normal, "engine"] == "reference").all()
    assert (table.loc[~normal, "status"] == "failed").all()
    assert table.loc[~normal, "error"].str.contains("boundary_margin").all()
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["workers"] == 2

    serial = run(study, workers=1, out=tmp_path / "serial", progress=False)
    pd.testing.assert_frame_equal(table.drop(columns=TIMING), serial.drop(columns=TIMING))


def test_a_small_study_runs_in_process_and_a_kept_pool_is_reused(
    tmp_path: Path, write_study: Callable[..., Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Runs that vary a mechanism key cannot take the fast lane: they go to a worker pool
    when it pays (five runs: not), and a kept pool is used whatever the size."""
    study = _random_study(write_study, "small", 5, "theta_gain: {{low: 0.2, high: 0.9}}")
    arms = load_study(
        write_study(
            """
            name: arms
            base: {configs}/paper_table1.yaml
            design: {{type: random, samples: 5, seed: 1}}
            parameters: {{mechanism.l2: {{low: 490.0, high: 510.0}}}}
            """
        )
    )
    engine_module.close_pool()
    monkeypatch.delenv("CURVTRACK_POOL_STARTUP_S", raising=False)
    run_study(arms, workers=2, out=tmp_path / "a", progress=False)
    assert not engine_module._POOL  # five runs: no pool started
    monkeypatch.setenv("CURVTRACK_POOL_STARTUP_S", "0")
    fast_lane = run_study(study, workers=2, out=tmp_path / "lane", progress=False)
    assert not engine_module._POOL  # tracker values only: threads of this process
    assert set(fast_lane.table["engine"]) == {"fast"}
    run_study(arms, workers=2, out=tmp_path / "b", progress=False)
    kept = engine_module._POOL[(2, "fast")]
    monkeypatch.delenv("CURVTRACK_POOL_STARTUP_S")
    again = run_study(arms, workers=2, out=tmp_path / "c", progress=False)
    assert engine_module._POOL[(2, "fast")] is kept  # a kept pool is used, even for five
    assert again.computed == 5
    assert set(again.table["engine"]) == {"fast"}
    engine_module.close_pool()
    assert not engine_module._POOL


def test_store_keeps_rows_with_different_keys_and_types(tmp_path: Path) -> None:
    store = ResultsStore(tmp_path)
    store.append([{"run_id": "a", "status": "failed", "error": "bad"}])
    store.append([{"run_id": "b", "status": "ok", "steps": 3}, {"run_id": "c", "steps": None}])
    store.append([{"run_id": "d", "x": 1}, {"run_id": "e", "x": 2.5}])
    store.append([{"run_id": "a", "status": "ok", "steps": 7}])
    frame = store.load().set_index("run_id")
    assert list(frame.index) == ["b", "c", "d", "e", "a"]
    assert frame.loc["a", "status"] == "ok"
    assert frame.loc["a", "steps"] == 7
    assert frame.loc["b", "steps"] == 3
    assert pd.isna(frame.loc["c", "steps"])
    assert frame.loc["d", "x"] == 1
    assert frame.loc["e", "x"] == 2.5
    assert store.done_ids() == {"a", "b", "c", "d", "e"}


def test_valid_settings_is_tracker_settings_check_by_check() -> None:
    """Brute force: random tables with values on both sides of every check (and NaN, inf)
    are accepted row for row exactly where ``TrackerSettings`` accepts them."""
    import dataclasses
    import random

    from curvtrack.settings import TrackerSettings, valid_settings

    rng = random.Random(11)
    # On both sides of the upper bounds too: 1 (theta_gain), 180 degrees, 1e9 mm.
    floats = [-1.0, 0.0, 1e-9, 0.5, 1.0, 2.0, 7.5, 180.0, 180.5, 1e9, 1.5e9, math.inf, math.nan]
    defaults = TrackerSettings()
    rows = []
    for _ in range(3000):
        row = {}
        for f in dataclasses.fields(TrackerSettings):
            value = getattr(defaults, f.name)
            if rng.random() < 0.08:
                if f.name == "max_steps":
                    value = rng.choice([-3, 0, 1, 40, 1_000_000_000, 1_000_000_001, 2**63])
                elif isinstance(value, float):
                    value = rng.choice(floats)
                else:
                    value = rng.choice([str(value), "bogus"])
            row[f.name] = str(value) if f.name in _ENUMS else value
        rows.append(row)
    columns = {key: [row[key] for row in rows] for key in rows[0]}
    expected = []
    for row in rows:
        try:
            TrackerSettings(**row)
        except ValueError:
            expected.append(False)
        else:
            expected.append(True)
    assert 300 < sum(expected) < 2700  # both outcomes well represented
    assert valid_settings(columns).tolist() == expected


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("position_error_limit", 5.0),
        ("position_error_limit", -1.0),
        ("increment_small_deg", 2.5),  # above some rows' large increment
        ("max_steps", 0),
        ("initial_driving", "mu"),
        ("initial_driving", "bogus"),
    ],
)
def test_valid_settings_checks_a_column_of_one_value_as_each_row(key: str, value: object) -> None:
    """A key the sweep does not vary holds one value in every row, checked once: the rows
    it fails (all, or those it fails with another column) are those ``TrackerSettings``
    rejects."""
    import dataclasses
    import random

    from curvtrack.settings import TrackerSettings, is_uniform, valid_settings

    rng = random.Random(key + str(value))
    defaults = TrackerSettings()
    columns = {
        f.name: [str(getattr(defaults, f.name)) if f.name in _ENUMS else getattr(defaults, f.name)]
        * 200
        for f in dataclasses.fields(TrackerSettings)
    }
    columns["increment_large_deg"] = [rng.choice([1.0, 2.0, 3.0]) for _ in range(200)]
    columns[key] = [value] * 200
    assert is_uniform(columns[key])
    assert not is_uniform(columns["increment_large_deg"])
    expected = []
    for j in range(200):
        try:
            TrackerSettings(**{name: column[j] for name, column in columns.items()})
        except ValueError:
            expected.append(False)
        else:
            expected.append(True)
    assert valid_settings(columns).tolist() == expected


def test_settings_matrix_sets_a_column_of_one_value_as_each_row() -> None:
    """The matrix of a table whose keys hold one value each, but one, is that of the same
    table given as arrays (which are converted value by value), and holds the values."""
    import dataclasses

    import numpy as np

    from curvtrack import _kernel as k
    from curvtrack import fast
    from curvtrack.settings import TrackerSettings

    defaults = TrackerSettings(increment_large_deg=2.0)
    gains = [0.1 * j for j in range(1, 9)]
    tracker = {
        f.name: [_plain(getattr(defaults, f.name))] * len(gains)
        for f in dataclasses.fields(TrackerSettings)
    }
    tracker["theta_gain"] = gains
    tracker["initial_driving"] = ["mu"] * len(gains)
    matrix = fast.settings_matrix(tracker, 0.25, -0.5)
    arrays = {key: np.array(column, dtype=object) for key, column in tracker.items()}
    assert np.array_equal(matrix, fast.settings_matrix(arrays, 0.25, -0.5))  # type: ignore[arg-type]
    assert matrix[:, k.S_GAIN].tolist() == gains
    assert set(matrix[:, k.S_BIG].tolist()) == {math.radians(2.0)}
    assert set(matrix[:, k.S_MU_FIRST].tolist()) == {1.0}
    assert set(matrix[:, k.S_LAM0].tolist()) == {0.25}


def _plain(value: object) -> object:
    return str(value) if isinstance(value, str) else value


@pytest.mark.parametrize(
    ("column", "uniform"),
    [
        ([], False),
        ([1.0], True),
        ([2.0, 2.0, 2], True),
        ([2.0, 2.5], False),
        ([math.nan] * 3, True),
        ([float("nan"), float("nan")], False),
        (("mu", "mu"), True),
    ],
)
def test_is_uniform(column: object, uniform: bool) -> None:
    """One value in every row: compared with ``==``, an object with itself (so a column
    of one NaN object is uniform, of two NaN objects not)."""
    from curvtrack.settings import is_uniform

    assert is_uniform(column) is uniform  # type: ignore[arg-type]


_ENUMS = ("initial_driving", "approach_tangent", "step_rule_measure", "tangent_estimate")


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_the_manifests_commit_is_gits_on_a_branch_packed_and_detached(tmp_path: Path) -> None:
    """The commit read from the repository's files is what ``git rev-parse HEAD`` says:
    on a branch whose ref is a file, after ``git pack-refs``, and on a detached HEAD."""
    from curvtrack.sweep.engine import _git_commit

    def git(*args: str) -> str:
        env = {
            **os.environ,
            "GIT_AUTHOR_NAME": "t",
            "GIT_AUTHOR_EMAIL": "t@t",
            "GIT_COMMITTER_NAME": "t",
            "GIT_COMMITTER_EMAIL": "t@t",
        }
        done = subprocess.run(
            ["git", *args], cwd=tmp_path, env=env, check=True, capture_output=True, text=True
        )
        return done.stdout.strip()

    git("init", "-q", "-b", "main")
    (tmp_path / "a.txt").write_text("a")
    git("add", "a.txt")
    git("commit", "-q", "-m", "one")
    inner = tmp_path / "studies"
    inner.mkdir()
    assert _git_commit(inner) == git("rev-parse", "HEAD")
    git("pack-refs", "--all")
    assert not (tmp_path / ".git" / "refs" / "heads" / "main").exists()
    assert _git_commit(inner) == git("rev-parse", "HEAD")
    first = git("rev-parse", "HEAD")
    (tmp_path / "a.txt").write_text("b")
    git("commit", "-q", "-am", "two")
    git("checkout", "-q", first)
    assert _git_commit(inner) == first
    assert _git_commit(Path("/")) is None


def test_an_expansion_in_chunks_is_the_whole_expansion(write_study: Callable[..., Path]) -> None:
    """Chunks of 3, 6, 7, 7, ... settings (quick and full validation, two paths, invalid
    values) join to the expansion made at once: the same runs, ids, configs and texts."""
    from curvtrack.sweep.study import Expansion

    study = load_study(
        write_study(
            """
            name: chunks
            base: {configs}/paper_table1.yaml
            design: {{type: random, samples: 40, seed: 2}}
            parameters:
              tracker.position_error_limit: {{low: 3, high: 15}}
              tracker.increment_large_deg: {{low: 0.2, high: 3.0}}
            paths: [{configs}/paths/paper.yaml, {configs}/paths/sine.yaml]
            """
        )
    )
    whole = study.expand_columns()
    chunks = list(study.iter_columns(7, first=3))
    assert [len(c.run_ids) // 2 for c in chunks] == [3, 6, 7, 7, 7, 7, 3]
    joined = Expansion.join(chunks)
    for field in ("run_ids", "paths", "points", "errors", "configs"):
        assert getattr(joined, field) == getattr(whole, field), field
    assert joined.config_texts() == whole.config_texts()
    assert any(whole.errors)  # an increment_large_deg below increment_small_deg
    assert not all(whole.errors)
    for k, run_id in enumerate(whole.run_ids):
        config = joined.config(k)
        assert config == whole.config(k)
        if config is not None:
            assert run_id_of(config) == run_id


@pytest.mark.parametrize("rows", [0, 1, 2, 7])
def test_the_tables_written_from_arrow_are_what_pandas_writes_and_reads(
    tmp_path: Path, rows: int
) -> None:
    """``write_table`` writes by pyarrow; pandas reads both files back as ``table_frame``
    gives the table (counts as nullable ``Int64``; every float to the bit; a text quoted,
    so an empty one is not a missing value)."""
    import pyarrow as pa

    table = pa.table(
        {
            "run_id": pa.array([f"r{k}" for k in range(rows)], pa.string()),
            "steps": pa.array([k if k % 3 else None for k in range(rows)], pa.int64()),
            "error": pa.array([("" if k % 2 else 'x,"y"\nz') for k in range(rows)], pa.string()),
            "max_position_error": pa.array(
                [[0.1, 1e-05, 1234567.0, None, 2.5e20, -3.0, 1 / 3][k] for k in range(rows)],
                pa.float64(),
            ),
            "config": pa.array(
                [json.dumps({"a": [k, 1.5], "b": 'x,"y"'}) for k in range(rows)], pa.string()
            ),
        }
    )
    ResultsStore(tmp_path).write_table(table)
    frame = table_frame(table)
    assert str(frame["steps"].dtype) == "Int64"
    back = pd.read_parquet(tmp_path / "results.parquet")
    pd.testing.assert_frame_equal(back, frame)
    texts = ["run_id", "error", "config"]
    csv = pd.read_csv(
        tmp_path / "results.csv",
        dtype={**dict.fromkeys(texts, "str"), "steps": "Int64", "max_position_error": "float64"},
        keep_default_na=False,
        na_values={"steps": [""], "max_position_error": [""]},
    )
    pd.testing.assert_frame_equal(csv, frame, check_dtype=False)
    assert all(isinstance(v, str) for c in texts for v in csv[c])


def test_the_pandas_metadata_made_once_a_schema_is_each_tables_own() -> None:
    """The metadata kept for a schema (made from the first table's first row) is what
    pyarrow makes from the whole of any table of that schema, with or without nulls."""
    import pyarrow as pa

    from curvtrack.sweep.store import _pandas_metadata

    def table(steps: list[int | None], texts: list[str | None]) -> pa.Table:
        return pa.table(
            {
                "run_id": pa.array([f"r{k}" for k in range(len(steps))], pa.string()),
                "steps": pa.array(steps, pa.int64()),
                "path_length": pa.array([0.5 * k for k in range(len(steps))], pa.float64()),
                "termination": pa.array(texts, pa.string()),
            }
        )

    first = table([1, 2, 3], ["a", "b", "c"])
    later = table([None, 5, None, 7], [None, "x", "", "y"])
    assert first.schema == later.schema
    for t in (first, later, later.slice(0, 0)):
        whole = pa.Schema.from_pandas(table_frame(t), preserve_index=False).metadata
        assert _pandas_metadata(t) == whole


def test_rows_held_for_the_table_are_kept_by_results_parquet_or_else_by_a_part(
    tmp_path: Path,
) -> None:
    """A sweep's last rows are held in memory: ``load`` sees them at once, and
    ``results.parquet`` keeps them, for the next store, as stored rows (``ok`` or
    ``failed``, never ``pending``); if the table is not written, ``write_held`` writes them
    as a part. A ``results.parquet`` without the list of stored columns is not read."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    store = ResultsStore(tmp_path)
    store.append_columns({"run_id": ["a", "b"], "status": ["ok", "failed"], "steps": [1, 2]})
    store.hold({"run_id": ["c"], "status": ["ok"], "steps": [3]})
    assert len(store.part_files()) == 1
    assert store.load()["run_id"].tolist() == ["a", "b", "c"]
    assert store.rows_written == 3
    table = pa.table(
        {
            "run_id": ["a", "b", "c", "p"],
            "path": ["paper"] * 4,
            "status": ["ok", "failed", "ok", "pending"],
            "steps": pa.array([1, 2, 3, None], pa.int64()),
        }
    )
    store.write_table(table, stored=["run_id", "status", "steps"])
    store.write_held()  # nothing left to write
    assert len(store.part_files()) == 1
    again = ResultsStore(tmp_path).load()
    assert sorted(again["run_id"]) == ["a", "b", "c"]  # not the pending one
    assert list(again.columns) == ["run_id", "status", "steps"]  # not the design's path
    assert ResultsStore(tmp_path).done_ids() == {"a", "b", "c"}

    other = ResultsStore(tmp_path / "other")
    other.hold({"run_id": ["d"], "status": ["ok"], "steps": [4]})
    other.write_held()  # as when the table's write fails
    assert len(other.part_files()) == 1
    assert other.rows_written == 1
    assert ResultsStore(tmp_path / "other").load()["steps"].tolist() == [4]

    older = tmp_path / "older"
    ResultsStore(older)
    pq.write_table(table, older / "results.parquet")  # no list of stored columns
    assert ResultsStore(older).load().empty

    torn = tmp_path / "torn"
    ResultsStore(torn).append_columns({"run_id": ["e"], "status": ["ok"], "steps": [5]})
    (torn / "results.parquet").write_bytes(b"PAR1 not a table")
    assert ResultsStore(torn).load()["run_id"].tolist() == ["e"]  # the parts still count


def test_rows_held_as_columns_are_given_as_they_are_until_read(tmp_path: Path) -> None:
    """Rows held are the columns given (``held_columns``) while they are all the store
    has; once read, or beside a part, they are not."""
    store = ResultsStore(tmp_path)
    columns = {"run_id": ["a", "b"], "status": ["ok", "ok"], "steps": [1, 2]}
    store.hold(columns)
    assert store.held_columns() == columns
    assert store.load()["steps"].tolist() == [1, 2]
    assert store.held_columns() is None  # an Arrow table now
    other = ResultsStore(tmp_path / "other")
    other.append_columns({"run_id": ["c"], "status": ["ok"], "steps": [3]})
    other.hold(columns)
    assert other.held_columns() is None  # a part is stored too
    assert other.load()["run_id"].tolist() == ["c", "a", "b"]


def test_a_parameter_of_integers_past_64_bits_is_stored_as_text(
    tmp_path: Path, write_study: Callable[..., Path]
) -> None:
    """An integer past 64 bits as a limit without an upper bound runs (it is a float to
    the tracker), and as an arm's length fails its run (above 1e9 mm): the columns hold
    the values' texts, where writing the table raised OverflowError."""
    path = write_study(
        """
        name: big
        base: {configs}/paper_table1.yaml
        design: {{type: list, runs: [
          {{mechanism.l1: 99999999999999999999, tracker.speed_ratio_limit: 25}},
          {{mechanism.l1: 500, tracker.speed_ratio_limit: 99999999999999999999}}]}}
        """,
    )
    table = run_study(load_study(path), workers=1, out=tmp_path / "out", progress=False).table
    assert table["mechanism.l1"].tolist() == ["99999999999999999999", "500"]
    assert table["tracker.speed_ratio_limit"].tolist() == ["25", "99999999999999999999"]
    assert table["status"].tolist() == ["failed", "ok"]
    assert "mechanism.l1" in table["error"].iloc[0]
    assert table["steps"].iloc[1] > 100
    back = pd.read_parquet(tmp_path / "out" / "results.parquet")
    pd.testing.assert_frame_equal(back, table)


def test_runs_the_compiled_loop_leaves_go_to_the_reference_in_the_fast_lane(
    tmp_path: Path, write_study: Callable[..., Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rows the loop marks as not handled (here every third, by a stand-in) are run by
    the reference, say so in the ``engine`` column, and give the rows the loop gives."""
    from curvtrack import _kernel as k
    from curvtrack import fast

    study = _random_study(
        write_study, "left", 30, "position_error_limit: {{low: 3, high: 12}}", "paper, sine"
    )
    plain = run_study(study, workers=2, out=tmp_path / "plain", progress=False).table
    real = fast.run_matrix

    def leaving(arm, path, settings, entering=None):  # type: ignore[no-untyped-def]
        out = real(arm, path, settings, entering)
        out[::3, k.R_STATUS] = k.UNHANDLED
        return out

    monkeypatch.setattr(fast, "run_matrix", leaving)
    table = run_study(study, workers=2, out=tmp_path / "left", progress=False).table
    assert set(table["engine"]) == {"fast", "reference"}
    assert (table["engine"] == "reference").sum() >= 15
    assert (table["status"] == "ok").all()
    pd.testing.assert_frame_equal(
        table.drop(columns=[*TIMING, "engine"]), plain.drop(columns=[*TIMING, "engine"])
    )


def test_the_fast_lanes_rows_of_many_chunks_and_paths_are_the_reference_engines(
    tmp_path: Path, write_study: Callable[..., Path]
) -> None:
    """Independent of the lanes: a study on three paths, cut into many chunks on two
    threads (their summaries made a lane at a time), gives the table the reference engine
    gives run by run in worker order, row for row (position errors within 1e-9 mm)."""
    study = _random_study(
        write_study, "lanes", 60, "theta_gain: {{low: 0.2, high: 0.9}}", "paper, sine, circle"
    )
    fast = run_study(study, workers=2, out=tmp_path / "fast", progress=False).table
    reference = run_study(
        study, workers=1, out=tmp_path / "ref", progress=False, engine="reference"
    ).table
    assert len(fast) == 180
    assert set(fast["path"]) == {"paper", "sine", "circle"}
    assert (fast["engine"] == "fast").sum() > 150
    pd.testing.assert_frame_equal(
        fast.drop(columns=[*TIMING, "engine"]),
        reference.drop(columns=[*TIMING, "engine"]),
        check_exact=False,
        rtol=0,
        atol=1e-9,
    )


@pytest.mark.parametrize(("paths", "straight"), [("", True), ("paper, sine", False)])
def test_a_new_studys_table_of_held_rows_is_the_table_of_its_stored_rows(
    tmp_path: Path,
    write_study: Callable[..., Path],
    monkeypatch: pytest.MonkeyPatch,
    paths: str,
    straight: bool,
) -> None:
    """A new study's rows, all held in design order (one path), go straight into the
    table; on two paths they are held a path at a time and are put in order as stored rows
    are. Either way the table and its files are those made the general way, from the
    stored rows (``materialize``), as when the rows are not all held."""
    import pyarrow.parquet as pq

    made = []
    real = engine_module.table_of_held

    def spy(*args, **kwargs):  # type: ignore[no-untyped-def]
        made.append(real(*args, **kwargs))
        return made[-1]

    study = _random_study(write_study, "held", 300, "theta_gain: {{low: 0.2, high: 0.9}}", paths)
    monkeypatch.setattr(engine_module, "table_of_held", lambda *args: None)
    general = run_study(study, workers=2, out=tmp_path / "general", progress=False).results
    monkeypatch.setattr(engine_module, "table_of_held", spy)
    table = run_study(study, workers=2, out=tmp_path / "held", progress=False).results
    assert len(made) == 1
    assert (made[0] is not None) is straight
    timing = ["wall_time_s"]
    assert table.drop_columns(timing).equals(general.drop_columns(timing))
    assert table.schema == general.schema
    files = [pq.read_table(tmp_path / out / "results.parquet") for out in ("held", "general")]
    assert files[0].drop_columns(timing).equals(files[1].drop_columns(timing))
    assert files[0].schema.metadata == files[1].schema.metadata
    csv = [(tmp_path / out / "results.csv").read_text().splitlines() for out in ("held", "general")]
    assert csv[0][0] == csv[1][0]  # the header
    assert len(csv[0]) == len(csv[1]) == table.num_rows + 1
    assert set(table["status"].to_pylist()) == {"ok"}


def test_a_waypoints_file_changed_between_sweeps_is_read_again(
    tmp_path: Path, write_study: Callable[..., Path]
) -> None:
    """The fast lane keeps each path it builds for the process; a path read from a file
    that has changed on disk since is built again: the second sweep gives what the
    reference engine gives on the new file, not the first sweep's rows."""
    import math

    def write_points(amplitude: float) -> None:
        rows = ["x,y"]
        for j in range(30):
            x = 100.0 + 600.0 * j / 29
            y = 500.0 + amplitude * math.sin(2 * math.pi * (x - 100) / 600)
            rows.append(f"{x:.3f},{y:.3f}")
        points.write_text("\n".join(rows) + "\n")

    points = tmp_path / "points.csv"
    write_points(100.0)
    (tmp_path / "wave.yaml").write_text("type: waypoints\nname: wave\nfile: points.csv\n")
    study = _random_study(
        write_study, "wave", 12, "theta_gain: {{low: 0.2, high: 0.9}}", "wave.yaml"
    )
    first = run_study(study, workers=1, out=tmp_path / "a", progress=False).table
    stamp = points.stat().st_mtime_ns
    write_points(60.0)
    os.utime(points, ns=(stamp + 10**9, stamp + 10**9))  # a later time, whatever the clock
    second = run_study(study, workers=1, out=tmp_path / "b", progress=False).table
    reference = run_study(
        study, workers=1, out=tmp_path / "c", progress=False, engine="reference"
    ).table
    assert (second["engine"] == "fast").all()
    metrics = ["steps", "corrections", "max_position_error", "traversed_length"]
    assert not first[metrics].equals(second[metrics])
    pd.testing.assert_frame_equal(second[metrics], reference[metrics], rtol=0, atol=1e-9)


def test_ctrl_c_while_the_study_expands_keeps_the_runs_done_and_lists_every_run(
    tmp_path: Path, write_study: Callable[..., Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    """An interrupt in the middle of the expansion (the second chunk): the first chunk's
    runs, finished or not, are all in the table as ok or pending, and so is every other."""
    from curvtrack.sweep import study as study_module

    runs = engine_module._EXPAND_FIRST + 500  # two chunks
    study = _random_study(write_study, "ctrl-c", runs, "theta_gain: {{low: 0.2, high: 0.9}}")
    real = study_module.Study._expand_range
    calls = []

    def interrupted(self, start, stop, templates):  # type: ignore[no-untyped-def]
        calls.append(start)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(self, start, stop, templates)

    monkeypatch.setattr(study_module.Study, "_expand_range", interrupted)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_study(study, workers=2, out=out, progress=False)
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == runs
    assert set(table["status"]) <= {"ok", "pending"}
    # At most the first chunk ran (the chunks running when the interrupt came finish).
    assert (table["status"] == "ok").sum() <= engine_module._EXPAND_FIRST
    # A new study: nothing was stored before, so no run was skipped as done (the runs the
    # expansion never reached are pending, not skipped).
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["skipped_as_done"] == 0
    assert manifest["computed_this_call"] == (table["status"] == "ok").sum()
    monkeypatch.setattr(study_module.Study, "_expand_range", real)
    again = run_study(study, workers=2, out=out, progress=False)
    assert (again.table["status"] == "ok").all()
    assert again.skipped == (table["status"] == "ok").sum()


@pytest.mark.parametrize(("runs", "workers"), [(1000, 2), (100_000, 2), (37, 1), (5000, 4)])
def test_lane_chunks_cover_the_sweep_and_shrink_towards_its_end(runs: int, workers: int) -> None:
    """Guided sizes: never above the sweep's chunk size, at least 16 (or the chunk size),
    shrinking as fewer runs are left, so the last chunks are short; they add up to the
    sweep."""
    from curvtrack.sweep.lanes import chunk_size

    size = chunk_size(runs, workers)
    sizes, left = [], runs
    while left > 0:
        sizes.append(min(chunk_size(runs, workers, left), left))
        left -= sizes[-1]
    assert sum(sizes) == runs
    assert max(sizes) <= size
    if runs >= 4 * workers * size:  # a sweep large enough starts at the full size
        assert sizes[0] == size
    assert all(a >= b for a, b in itertools.pairwise(sizes))  # never grows
    assert all(s >= min(16, size) for s in sizes[:-1])
    tail = sizes[-2 * workers :]
    if len(sizes) > 4 * workers:
        assert max(tail) <= max(size // 2, 16)  # the last chunks are short


@pytest.mark.parametrize("expected", [300, 10_000])
@pytest.mark.parametrize("workers", [1, 2, 3])
def test_each_threads_first_chunk_is_long_and_the_chunks_cover_the_lane(
    tmp_path: Path, write_study: Callable[..., Path], workers: int, expected: int
) -> None:
    """The first chunk of each thread holds a fifth of the sweep's runs for each of two
    threads (they outlast the expansion's work done while they run), but no more than
    its share of the lane (a larger sweep's first lane is one chunk of its expansion);
    the rest are the guided sizes; every run is queued once, in order, and stored."""
    from tqdm import tqdm

    from curvtrack.sweep.lanes import LaneRunner, chunk_size, first_chunk_size, lanes_of
    from curvtrack.sweep.worker import cached_fast_setup

    study = _random_study(write_study, "chunks", 300, "theta_gain: {{low: 0.2, high: 0.9}}")
    (block,) = study.expand_columns().quick
    lane, left = lanes_of(block, range(len(block.rows)), cached_fast_setup)
    assert lane is not None
    assert left == []
    store = ResultsStore(tmp_path / "out")
    with LaneRunner(
        workers=workers, store=store, bar=tqdm(disable=True), reference=run_one, expected=expected
    ) as runner:
        runner.submit(lane)
        parts = [part for _, part, _ in runner.queue]
        runner.started()
        assert runner.finish() == 300
    sizes = [min(part.stop, 300) - part.start for part in parts]
    assert [part.start for part in parts] == [0, *itertools.accumulate(sizes)][:-1]
    assert sum(sizes) == 300
    assert first_chunk_size(300, workers) == math.ceil(300 / (2.5 * workers))
    longest = max(first_chunk_size(expected, workers), chunk_size(expected, workers))
    first = min(longest, math.ceil(300 / workers))
    assert sizes[:workers] == [first] * workers
    assert max(sizes[workers:], default=0) <= chunk_size(expected, workers)
    assert first_chunk_size(100_000, 2) == 2000
    table = store.load_table()
    assert table["run_id"].to_pylist() == block.run_ids


def test_a_run_repeated_in_a_new_study_is_computed_and_stored_once(
    tmp_path: Path, write_study: Callable[..., Path]
) -> None:
    """A fresh sweep queues the runs before their ids are made: a repeated setting (a
    random design over two values, on two paths) runs again but is stored once, and
    every row of the table has its first run's values."""
    study = _random_study(write_study, "repeats", 40, "theta_gain: [0.5, 0.7]", "paper, sine")
    outcome = run_study(study, workers=2, out=tmp_path / "out", progress=False)
    table = outcome.table
    assert len(table) == 80
    assert (table["status"] == "ok").all()
    assert outcome.computed == 4
    # Repeats, not runs stored before: the folder was new (it said "76 already done").
    assert (outcome.skipped, outcome.repeated) == (0, 76)
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert (manifest["skipped_as_done"], manifest["repeated_in_design"]) == (0, 76)
    assert table["run_id"].nunique() == 4
    metrics = table.drop(columns=["wall_time_s"]).drop_duplicates()
    assert len(metrics) == 4  # the rows of one run are alike
    again = run_study(study, workers=2, out=tmp_path / "out", progress=False)
    assert again.computed == 0
    # Now 4 stored before, and the design's 76 repeats of them.
    assert (again.skipped, again.repeated) == (4, 76)
    pd.testing.assert_frame_equal(
        again.table.drop(columns=TIMING), table.drop(columns=TIMING), check_like=True
    )


def test_a_chunk_that_repeats_an_earlier_chunk_is_computed_but_not_stored(
    tmp_path: Path,
) -> None:
    """Each of a chunk's runs new in itself, all of them seen in the chunk before (the
    study expands 1,024 settings first): the second chunk's runs are not stored again."""
    settings = [{"tracker.position_error_limit": 3.0 + 0.01 * k} for k in range(1024)]
    study = study_from_dict(
        {
            "name": "twice",
            "base": str(packaged_config("paper_table1")),
            "design": {"type": "list", "runs": settings + settings},
        },
        source=tmp_path / "study.yaml",
    )
    outcome = run_study(study, workers=2, out=tmp_path / "out", progress=False)
    table = outcome.table
    assert len(table) == 2048
    assert (outcome.computed, outcome.skipped, outcome.repeated) == (1024, 0, 1024)
    assert table["run_id"].nunique() == 1024
    assert len(ResultsStore(tmp_path / "out").load_table()) == 1024
    halves = table.iloc[:1024].reset_index(drop=True), table.iloc[1024:].reset_index(drop=True)
    pd.testing.assert_frame_equal(halves[0].drop(columns=TIMING), halves[1].drop(columns=TIMING))


def test_a_sweep_pauses_the_garbage_collector_and_restores_it(
    tmp_path: Path, write_study: Callable[..., Path]
) -> None:
    """Off while the runs go (seen from a runner), on again after, also after an error;
    left off when it was off."""
    import gc

    study = _random_study(write_study, "gc", 4, "position_error_limit: {{low: 3, high: 12}}")
    seen: list[bool] = []

    def runner(batch: object) -> list[dict[str, object]]:
        seen.append(gc.isenabled())
        raise RuntimeError("stop")

    assert gc.isenabled()
    with pytest.raises(RuntimeError, match="stop"):
        run_study(study, workers=1, out=tmp_path / "a", progress=False, runner=runner)
    assert seen == [False]
    assert gc.isenabled()
    run_study(study, workers=2, out=tmp_path / "b", progress=False)
    assert gc.isenabled()
    gc.disable()
    try:
        run_study(study, workers=2, out=tmp_path / "c", progress=False, fresh=True)
        assert not gc.isenabled()
    finally:
        gc.enable()


# -- atomic writes ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("error", "reason"),
    [
        (lambda tmp: OSError(errno.ENOSPC, "No space left on device", str(tmp)), "No space left"),
        # pyarrow's: no strerror, the temporary file named in the text.
        (lambda tmp: OSError(f"Failed to open local file '{tmp}'. Detail: [errno 28]"), "Failed"),
    ],
)
def test_a_failed_atomic_write_names_the_file_and_leaves_no_temporary_one(
    tmp_path: Path, error: Callable[[Path], OSError], reason: str
) -> None:
    target = tmp_path / "results.csv"
    target.write_text("old")

    def write(tmp: Path) -> None:
        tmp.write_text("half")
        raise error(tmp)

    with pytest.raises(OSError, match=reason) as info:
        atomic_write(target, write)
    assert info.value.filename == str(target)
    assert ".tmp" not in str(info.value)
    assert target.read_text() == "old"  # readers see the old file, not a torn one
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv"]


def test_sweep_into_a_folder_whose_table_name_is_taken_names_the_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from curvtrack.cli import main

    study = tmp_path / "s.yaml"
    study.write_text(
        f"name: s\nbase: {packaged_config('paper_table1')}\n"
        "parameters:\n  tracker.position_error_limit: [3, 10]\n"
    )
    out = tmp_path / "out"
    (out / "results.csv").mkdir(parents=True)
    assert main(["sweep", str(study), "--out", str(out), "--no-plot", "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"curvtrack: error: Is a directory: {out / 'results.csv'}"
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
