"""The sweep engine: expansion, equality with single runs, parallelism, failures, resume."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import yaml

from curvtrack.cli import main
from curvtrack.config import config_from_dict, load_track_config, run_track
from curvtrack.sweep import StudyError, load_study, run, run_study
from curvtrack.sweep import worker as worker_module
from curvtrack.sweep.designs import WorkerLost
from curvtrack.sweep.study import METRICS

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
TIMING = ["wall_time_s"]


@pytest.fixture
def grid_study(write_study: Callable[..., Path]) -> Path:
    """3 x 4 x 5 settings on 2 paths."""
    return write_study(
        """
        name: grid
        base: {configs}/paper_table1.yaml
        design: {{type: grid}}
        parameters:
          tracker.position_error_limit: [3, 5, 10]
          tracker.curvature_limit: {{low: 0.0005, high: 0.003, log: true, num: 4}}
          tracker.theta_gain: {{low: 0.3, high: 0.7, step: 0.1}}
        paths: [{configs}/paths/paper.yaml, {configs}/paths/sine.yaml]
        """,
    )


def test_grid_gives_one_row_per_setting_and_path(grid_study: Path, tmp_path: Path) -> None:
    table = run(grid_study, workers=1, out=tmp_path / "out", progress=False)
    assert len(table) == 120
    assert table["run_id"].is_unique
    assert set(table["path"]) == {"paper", "sine"}
    assert (table["status"] == "ok").all()
    for col in ("tracker.position_error_limit", "tracker.curvature_limit", "tracker.theta_gain"):
        assert col in table
    assert table.groupby("path").size().tolist() == [60, 60]
    # Each row's metrics are those of `curvtrack track` run alone on the row's config.
    for row in table.to_dict("records"):
        config = json.loads(row["config"])
        assert config["tracker"]["position_error_limit"] == row["tracker.position_error_limit"]
        assert config["tracker"]["theta_gain"] == row["tracker.theta_gain"]
        config_file = tmp_path / "one.yaml"
        config_file.write_text(yaml.safe_dump(config))
        assert main(["track", str(config_file), "--no-plot", "--out", str(tmp_path / "one")]) == 0
        summary = json.loads((tmp_path / "one" / "summary.json").read_text())
        for metric in METRICS:
            assert row[metric] == summary[metric], (row["run_id"], metric)
    # The files a sweep leaves.
    out = tmp_path / "out"
    stored = pd.read_parquet(out / "results.parquet")
    assert len(stored) == 120
    assert len(pd.read_csv(out / "results.csv")) == 120
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["runs"] == 120
    assert manifest["ok"] == 120
    assert manifest["study_sha256"]
    assert manifest["python"]
    assert manifest["numpy"]


def test_serial_and_parallel_tables_are_identical(
    grid_study: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A study this small would run in process; make it take the pool.
    monkeypatch.setenv("CURVTRACK_POOL_STARTUP_S", "0")
    serial = run(grid_study, workers=1, out=tmp_path / "serial", progress=False)
    parallel = run(grid_study, workers=2, out=tmp_path / "parallel", progress=False)
    pd.testing.assert_frame_equal(serial.drop(columns=TIMING), parallel.drop(columns=TIMING))


def test_rerun_skips_finished_runs_and_an_edit_reruns_only_changed_ones(
    grid_study: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    study = load_study(grid_study)
    first = run_study(study, workers=1, out=out, progress=False)
    assert first.computed == 120
    again = run_study(load_study(grid_study), workers=1, out=out, progress=False)
    assert again.computed == 0
    assert again.skipped == 120
    pd.testing.assert_frame_equal(first.table, again.table)
    # Add a fourth position limit: only its 40 runs are new.
    data = yaml.safe_load(grid_study.read_text())
    data["parameters"]["tracker.position_error_limit"] = [3, 5, 10, 20]
    grid_study.write_text(yaml.safe_dump(data))
    edited = run_study(load_study(grid_study), workers=1, out=out, progress=False)
    assert edited.computed == 40
    assert len(edited.table) == 160
    # --fresh recomputes everything.
    fresh = run_study(load_study(grid_study), workers=1, out=out, fresh=True, progress=False)
    assert fresh.computed == 160


def test_failing_runs_are_recorded_and_the_sweep_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, write_study: Callable[..., Path]
) -> None:
    study = write_study(
        """
        name: failing
        base: {configs}/paper_table1.yaml
        design: {{type: grid}}
        parameters:
          tracker.position_error_limit: [3, 5, 10, 20]
          tracker.increment_small_deg: [0.5, 2.0]
        """,
    )
    real = worker_module.run_track

    def flaky(config):  # an injected failure at run time, for one position limit
        if config.tracker.position_error_limit == 5:
            raise ZeroDivisionError("injected")
        return real(config)

    monkeypatch.setattr(worker_module, "run_track", flaky)
    # run_track is the reference engine's entry point, so the injection needs that engine.
    table = run(study, workers=1, out=tmp_path / "out", progress=False, engine="reference")
    assert len(table) == 8
    invalid = table["tracker.increment_small_deg"] == 2.0
    injected = (table["tracker.position_error_limit"] == 5) & ~invalid
    assert (table.loc[invalid, "status"] == "failed").all()
    assert table.loc[invalid, "error"].str.contains("increment_small_deg").all()
    assert (table.loc[injected, "status"] == "failed").all()
    assert (table.loc[injected, "error"] == "ZeroDivisionError: injected").all()
    ok = ~invalid & ~injected
    assert (table.loc[ok, "status"] == "ok").all()
    assert table.loc[ok, "steps"].notna().all()
    assert table.loc[~ok, "steps"].isna().all()


def test_a_value_that_fails_only_beside_another_is_a_failed_run_not_bad_input(
    tmp_path: Path, write_study: Callable[..., Path]
) -> None:
    """A large increment of 0.25 deg is below the base's small one (0.5 deg), but not below
    the study's other small one: only the run that pairs it with 0.5 fails."""
    study = write_study(
        """
        name: pairs
        base: {configs}/paper_table1.yaml
        design: {{type: grid}}
        parameters:
          tracker.increment_large_deg: [0.25, 1.5]
          tracker.increment_small_deg: [0.2, 0.5]
        """,
    )
    table = run(study, workers=1, out=tmp_path / "out", progress=False)
    pairs = zip(
        table["tracker.increment_large_deg"], table["tracker.increment_small_deg"], strict=True
    )
    statuses = zip(pairs, table["status"], strict=True)
    failed = [pair for pair, status in statuses if status == "failed"]
    assert failed == [(0.25, 0.5)]
    assert (
        table.loc[table["status"] == "failed", "error"]
        .str.contains("increment_small_deg <= increment_large_deg")
        .all()
    )


def test_sampled_design_runs_and_is_reproducible(
    tmp_path: Path, write_study: Callable[..., Path]
) -> None:
    study = write_study(
        """
        name: sobol
        base: {configs}/paper_table1.yaml
        design: {{type: sobol, samples: 8, seed: 2}}
        parameters:
          tracker.position_error_limit: {{low: 3, high: 12}}
          tracker.approach_tangent: [current, desired]
        """,
    )
    a = run(study, workers=1, out=tmp_path / "a", progress=False)
    b = run(study, workers=1, out=tmp_path / "b", progress=False)
    assert len(a) == 8
    pd.testing.assert_frame_equal(a.drop(columns=TIMING), b.drop(columns=TIMING))
    assert json.loads((tmp_path / "a" / "manifest.json").read_text())["seed"] == 2


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (
            "name: x\nbase: {configs}/paper_table1.yaml\nsweeep: 1\n",
            r"unknown key 'sweeep'; valid keys: name, base",
        ),
        ("name: x\n", r"base: a study needs a base track config"),
        # A YAML key may be a number: the keys were sorted, and numbers and texts do not sort.
        ("base: {configs}/paper_table1.yaml\n1: x\nfoo: y\n", r"unknown key 1; valid keys: name"),
        ("base: {configs}/paper_table1.yaml\nfoo: y\n1: x\n", r"unknown key 'foo'; valid keys"),
        ("name: x\nbase: nowhere.yaml\n", r"base: .*nowhere\.yaml"),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "parameters:\n  tracker.postion_error_limit: [1, 2]\n",
            r"parameters\.tracker\.postion_error_limit: .*unknown key 'postion_error_limit'; "
            r"valid keys: .*position_error_limit",
        ),
        (
            # A list design's run gives the key: the message points there, not to parameters.
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign:\n  type: list\n  runs:\n"
            "    - {{tracker.theta_gain: 0.5}}\n    - {{mechanism.l3: 1}}\n",
            r"^design\.runs\[1\]\.mechanism\.l3: mechanism: unknown key 'l3'",
        ),
        # A range where the key takes a name: every run failed, and the sweep ended "ok".
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "parameters:\n  tracker.initial_driving: {{low: 1, high: 2, num: 2}}\n",
            r"^parameters\.tracker\.initial_driving: a range gives numbers, but "
            r"initial_driving takes one of lambda, mu; give a list of the values$",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "parameters:\n  mechanism.elbow: {{low: 1, high: 2}}\n",
            r"^parameters\.mechanism\.elbow: a range gives numbers, but expected 'positive' or",
        ),
        # A whole path: its runs were labelled with the base's path in the table.
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign:\n  type: list\n  runs:\n"
            "    - {{path: {{type: line, start: [700, 0], end: [600, 300]}}}}\n",
            r"^design\.runs\[0\]\.path: a whole path is not a varied key \(the table's `path` "
            r"column names each run's path\); list the paths under `paths:`",
        ),
        # One key inside another: which won depended on their order in the run.
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign:\n  type: list\n  runs:\n"
            "    - {{tracker.max_steps: 5, tracker: {{max_steps: 6}}}}\n",
            r"^design\.runs\[0\]\.tracker\.max_steps: lies inside design\.runs\[0\]\.tracker, "
            r"and one would replace the other$",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign:\n  type: list\n  runs:\n"
            "    - {{tracker.theta_gain: 0.5}}\n    - {{tracker.max_steps: .nan}}\n",
            r"^design\.runs\[1\]\.tracker\.max_steps: must be finite, but got nan$",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign:\n  type: list\n  runs:\n"
            "    - {{tracker..max_steps: 5}}\n",
            r"^design\.runs\[0\]\.tracker\.\.max_steps: malformed key",
        ),
        # Not a mapping, though empty or false: it ran the base alone without a word.
        (
            "name: x\nbase: {configs}/paper_table1.yaml\nparameters: []\n",
            r"^parameters: must be a mapping of dotted keys, but got \[\]$",
        ),
        ("name: x\nbase: {configs}/paper_table1.yaml\nparameters: false\n", r"but got False$"),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "parameters:\n  tracker.theta_gain: {{low: 2, high: 1, num: 2}}\n",
            r"parameters\.tracker\.theta_gain: `low <= high` must hold",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\nmetric: speed\n",
            r"metric: unknown metric 'speed'",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\npaths: []\n",
            r"paths: must be a non-empty list",
        ),
        # A track config among the paths: "type: required key missing", of a file with one.
        (
            "name: x\nbase: {configs}/paper_table1.yaml\npaths: [{configs}/circle_loop.yaml]\n",
            r"^paths\[0\]: .*circle_loop\.yaml: this is a track config \(a `path` section among "
            r"others\); a path file holds a path section's keys at its top level",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\npaths: [nope.yaml]\n",
            r"paths\[0\]: .*nope\.yaml",
        ),
        ("name: [x\n", r"malformed YAML at line"),
        ("name: x\nbase: ''\n", r"^base: must be a file name, but got ''$"),
        (
            "name: '..'\nbase: {configs}/paper_table1.yaml\n",
            r"^name: must be a plain name \(no '/', no '\\', not '\.' or '\.\.'\), but got '\.\.'$",
        ),
        # Read as a track config is read.
        (
            "name: x\nbase: {configs}/paper_table1.yaml\nbase: nope.yaml\n",
            r"bad\.yaml: malformed YAML at line 3, column 1: duplicate key 'base' \(first given "
            r"at line 2\)$",
        ),
        ("name: x\nextra: &x [*x]\n", r"bad\.yaml: an alias refers to its own anchor"),
        # The parameters of a list design went unused, without a word.
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign: {{type: list, runs: [{{}}]}}\n"
            "parameters: {{tracker.theta_gain: [0.3, 0.5]}}\n",
            r"^parameters: a list design runs the settings it lists only, so tracker\.theta_gain "
            r"would not vary; list them in design\.runs, or use another design$",
        ),
        ("", r"the study file is empty"),
        ("- 1\n- 2\n", r"the top level must be a mapping"),
        # Its every run failed: "expected an integer, got 50.0".
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign: {{type: grid}}\n"
            "parameters: {{tracker.max_steps: {{low: 50, high: 200, num: 4}}}}\n",
            r"^parameters\.tracker\.max_steps: max_steps takes whole numbers; give the range "
            r"`int: true`$",
        ),
        # Checked on every path: with the circle first, the line's runs failed one by one.
        (
            "name: x\nbase: {configs}/paper_table1.yaml\nparameters: {{path.radius: [150, 200]}}\n"
            "paths: [{configs}/paths/circle.yaml, {configs}/paths/line.yaml]\n",
            r"^parameters\.path\.radius \(on path 'line'\): path: unknown key 'radius'",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "paths: [{configs}/paths/circle.yaml, {configs}/paths/circle.yaml]\n",
            r"^paths\[1\]: two paths are named 'circle'; give them names$",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "parameters: {{tracker.theta_gain: {{low: .nan, high: 0.9}}}}\n",
            r"^parameters\.tracker\.theta_gain: `low` and `high` must be finite, but got "
            r"\(low=nan, high=0\.9\)$",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign: {{type: grid}}\n"
            "parameters: {{tracker.theta_gain: {{low: 0.1, high: 0.9, num: 0}}}}\n",
            r"^parameters\.tracker\.theta_gain: `num >= 1` must hold, but got num=0$",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign: {{type: grid}}\n"
            "parameters: {{tracker.theta_gain: {{low: 0.1, high: 0.9, step: 0.1, log: true}}}}\n",
            r"^parameters\.tracker\.theta_gain: `step` cannot be used with `log: true`$",
        ),
        # A value no run can take: each of its runs failed (a list of a number and a name
        # made the column text), and the sweep ended "ok".
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "parameters: {{tracker.position_error_limit: [3, x, 5]}}\n",
            r"^parameters\.tracker\.position_error_limit\[1\]: `position_error_limit` must be a "
            r"number, but got position_error_limit='x'\.$",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "parameters: {{tracker.position_error_limit: [3, -1]}}\n",
            r"^parameters\.tracker\.position_error_limit\[1\]: `position_error_limit > 0` must "
            r"hold, but got position_error_limit=-1\.$",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "parameters: {{tracker.approach_tangent: [current, sideways]}}\n",
            r"^parameters\.tracker\.approach_tangent\[1\]: `approach_tangent` must be one of "
            r"current, desired, but got approach_tangent='sideways'\.$",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign: {{type: random, samples: 8}}\n"
            "parameters: {{tracker.theta_gain: {{low: 0.5, high: 2}}}}\n",
            r"^parameters\.tracker\.theta_gain\.high: `theta_gain <= 1` must hold \(a fraction "
            r"of the tangential error\), but got theta_gain=2\.0\.$",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign: {{type: sobol, samples: 8}}\n"
            "parameters: {{tracker.tangential_error_limit_deg: {{low: 0, high: 10}}}}\n",
            r"^parameters\.tracker\.tangential_error_limit_deg\.low: "
            r"`tangential_error_limit_deg > 0` must hold",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign:\n  type: list\n  runs:\n"
            "    - {{tracker.max_steps: 50}}\n    - {{tracker.max_steps: 50.5}}\n",
            r"^design\.runs\[1\]\.tracker\.max_steps: `max_steps` must be a whole number, but "
            r"got max_steps=50\.5\.$",
        ),
        # Past 64 bits: the fast engine ran it as 0 steps, "ok".
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign:\n  type: list\n  runs:\n"
            "    - {{tracker.max_steps: 99999999999999999999}}\n",
            r"^design\.runs\[0\]\.tracker\.max_steps: `1 <= max_steps <= 1000000000` must hold",
        ),
        # Another key's values are tried on the base config for their type.
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "parameters: {{mechanism.l1: [500, long]}}\n",
            r"^parameters\.mechanism\.l1\[1\]: expected a number, got 'long' \(str\)$",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign:\n  type: list\n  runs:\n"
            "    - {{mechanism.l1: 500}}\n    - {{mechanism.l2: 480, mechanism.l1: [1]}}\n",
            r"^design\.runs\[1\]\.mechanism\.l1: ",
        ),
    ],
)
def test_bad_studies(tmp_path: Path, body: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(body.format(configs=CONFIGS))
    with pytest.raises(StudyError, match=message) as info:
        load_study(path)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("design", ["grid", "list"])
def test_a_varied_waypoints_file_is_relative_to_the_study(tmp_path: Path, design: str) -> None:
    """``path.file`` varied by a study names files beside the study, as its ``base`` and
    ``paths`` do (every run failed, with advice for the Python API); each run is the one
    ``curvtrack track`` gives with that file."""
    import shutil

    (tmp_path / "data").mkdir()
    shutil.copy(CONFIGS / "data" / "waypoints.csv", tmp_path / "data" / "a.csv")
    rows = (CONFIGS / "data" / "waypoints.csv").read_text().splitlines()
    # The same arc without its last point: another path of the same kind.
    (tmp_path / "data" / "b.csv").write_text("\n".join(rows[:-1]) + "\n")
    files = "[data/a.csv, data/b.csv]"
    chosen = (
        f"design: {{type: grid}}\nparameters: {{path.file: {files}}}\n"
        if design == "grid"
        else "design: {type: list, runs: [{path.file: data/a.csv}, {path.file: data/b.csv}]}\n"
    )
    study_file = tmp_path / "study.yaml"
    study_file.write_text(f"name: files\nbase: {CONFIGS / 'waypoints_csv.yaml'}\n{chosen}")
    table = run_study(load_study(study_file), workers=1, out=tmp_path / "o", progress=False).table
    assert table["status"].tolist() == ["ok", "ok"], table["error"].tolist()
    for name, steps in zip(("a", "b"), table["steps"], strict=True):
        config = load_track_config(CONFIGS / "waypoints_csv.yaml").resolved()
        config["path"]["file"] = str(tmp_path / "data" / f"{name}.csv")
        assert steps == run_track(config_from_dict(config)).summary.steps
    assert table["steps"].iloc[0] != table["steps"].iloc[1]


def test_a_study_file_that_is_not_utf8_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"\xff\xfename: x\n")
    with pytest.raises(StudyError, match=r"binary\.yaml: not UTF-8 text \(invalid start byte\)$"):
        load_study(path)


def test_run_study_and_study_from_dict_name_an_argument_of_the_wrong_kind(tmp_path: Path) -> None:
    from curvtrack.sweep.study import study_from_dict

    with pytest.raises(TypeError, match=r"^`study` must be a Study \(see load_study\), but got \{"):
        run_study({"name": "x"}, out=tmp_path / "o")  # type: ignore[arg-type]
    assert not (tmp_path / "o").exists()  # nothing made for a call that cannot run
    with pytest.raises(
        StudyError, match=r"^the study must be a mapping of its keys, but got None$"
    ):
        study_from_dict(None)  # type: ignore[arg-type]
    study = load_study(REPO / "studies" / "limits_grid.yaml")
    with pytest.raises(
        TypeError, match=r"^`workers` must be a whole number, but got workers='2'\.$"
    ):
        run_study(study, workers="2", out=tmp_path / "o")  # type: ignore[arg-type]
    assert not (tmp_path / "o").exists()


def test_run_study_refuses_more_workers_than_eight_a_cpu(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2})
    study = load_study(REPO / "studies" / "limits_grid.yaml")
    with pytest.raises(
        ValueError,
        match=r"^`workers <= 24` must hold \(8 for each of the 3 CPUs this process may use\), "
        r"but got workers=25\.$",
    ):
        run_study(study, workers=25, out=tmp_path / "o")
    assert not (tmp_path / "o").exists()


def _die_on_the_second_batch(batch: list[tuple[str, Any]]) -> list[dict[str, Any]]:
    """A runner for worker processes: a worker ends abruptly, as one the kernel kills."""
    from curvtrack.sweep.worker import run_batch

    if any(run_id.startswith(("0", "1", "2")) for run_id, _ in batch):
        os._exit(3)
    return run_batch(batch)


def test_a_worker_that_dies_ends_the_sweep_in_one_line_with_the_finished_runs_kept(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    write_study: Callable[..., Path],
    capsys: pytest.CaptureFixture[str],
) -> None:
    """BrokenProcessPool came out as a traceback; the batches finished are stored, and a
    second sweep runs the rest."""
    monkeypatch.setenv("CURVTRACK_POOL_STARTUP_S", "0")
    study = write_study(
        "name: arm\nbase: {configs}/paper_table1.yaml\n"
        "design: {{type: random, samples: 60, seed: 3}}\n"
        "parameters: {{mechanism.l1: {{low: 490, high: 510}}}}\n"
    )
    out = tmp_path / "out"
    with pytest.raises(WorkerLost, match=r"^a worker process ended abruptly \(killed, or out"):
        run_study(
            load_study(study),
            workers=2,
            out=out,
            progress=False,
            batch_seconds=1e-6,  # batches of one run
            runner=_die_on_the_second_batch,
        )
    table = pd.read_csv(out / "results.csv")
    assert len(table) == 60  # every run listed, those not run as pending
    stored = table[table["status"] != "pending"]
    assert set(stored["status"]) == {"ok"}
    assert not stored["run_id"].str.startswith(("0", "1", "2")).any()
    again = run_study(load_study(study), workers=1, out=out, progress=False)
    assert again.computed == 60 - len(stored)
    assert set(again.table["status"]) == {"ok"}


def test_a_broken_pool_ends_its_threads_when_a_worker_dies_as_a_batch_is_handed_out() -> None:
    """A worker killed while the pool's feeder thread wrote a batch into the call queue's
    pipe: the thread wrote on forever into a pipe no process read, and the sweep, its lost
    worker reported, hung at exit (CPython gh-94777, in Python before 3.11.5)."""
    import signal
    import time
    from concurrent.futures.process import BrokenProcessPool

    from curvtrack.sweep import engine

    engine.close_pool()
    executor = engine._pool(2, "reference")
    try:
        busy = [executor.submit(time.sleep, 3.0) for _ in range(2)]
        time.sleep(1.0)  # both workers asleep, reading nothing
        # Three pipes' worth each, more than the call queue holds: the feeder blocks.
        fed = [executor.submit(len, bytes(200_000)) for _ in range(6)]
        time.sleep(0.2)
        os.kill(next(iter(executor._processes)), signal.SIGKILL)
        with pytest.raises(BrokenProcessPool):
            busy[0].result(timeout=60)
        assert all(f.exception(timeout=60) is not None for f in fed)
    finally:
        manager = executor._executor_manager_thread
        engine._discard_pool()
    assert manager is not None
    manager.join(timeout=30)
    assert not manager.is_alive()


def test_the_command_line_reports_a_lost_worker_in_one_line_with_status_1(
    grid_study: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from curvtrack.sweep import engine

    def lost(*args: object, **kwargs: object) -> None:
        raise WorkerLost("a worker process ended abruptly")

    monkeypatch.setattr(engine, "run_study", lost)
    assert main(["sweep", str(grid_study)]) == 1  # not the input's fault: not 2
    assert capsys.readouterr().err == "curvtrack: error: a worker process ended abruptly\n"


def test_a_pool_broken_before_a_batch_is_handed_out_is_a_lost_worker(tmp_path: Path) -> None:
    """The pool can break between two batches, so that handing out the next one raises:
    that came out as BrokenProcessPool, a traceback; the batches finished are stored."""
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    from curvtrack.sweep import engine
    from curvtrack.sweep.store import ResultsStore

    class Breaking:
        """Runs two batches at once, then is broken."""

        def __init__(self) -> None:
            self.handed = 0

        def submit(self, runner: Any, batch: list[Any]) -> Future[Any]:
            self.handed += 1
            if self.handed > 2:
                raise BrokenProcessPool("a child process terminated abruptly")
            future: Future[Any] = Future()
            future.set_result(runner(batch))
            return future

    def rows(batch: list[Any]) -> list[dict[str, Any]]:
        return [{"run_id": run_id, "status": "ok", "wall_time_s": 0.001} for run_id, _ in batch]

    store = ResultsStore(tmp_path / "o")
    work = iter([(f"r{k}", {}) for k in range(10)])

    class Bar:
        def update(self, n: int) -> None:
            pass

    with pytest.raises(WorkerLost, match=r"^a worker process ended abruptly \(killed, or out"):
        engine._run_parallel(work, 10, 1, 1.0, 4, Breaking(), rows, store, Bar())  # type: ignore[arg-type]
    assert sorted(store.load()["run_id"]) == ["r0", "r1"]


def test_a_sweep_worker_leaves_ctrl_c_to_its_parent(monkeypatch: pytest.MonkeyPatch) -> None:
    """A terminal's Ctrl-C reaches the workers too, and each printed a traceback of its own
    (interrupted loading the compiled loop, or waiting for a batch); the parent stores what
    is done and stops the pool."""
    import signal

    monkeypatch.setattr(worker_module, "watch_parent", lambda parent: None)
    before = {n: signal.getsignal(n) for n in (signal.SIGINT, signal.SIGTERM)}
    try:
        worker_module.start_worker(os.getpid(), engine="reference")
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        # Not SIGTERM, by which a broken pool ends its other workers (they lived on, and
        # the sweep waited for them at exit).
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    finally:
        for number, handler in before.items():
            signal.signal(number, handler)


def test_a_study_equals_itself_read_again_whether_or_not_its_points_were_made() -> None:
    a, b = (load_study(REPO / "studies" / "limits_grid.yaml") for _ in range(2))
    assert a == b
    assert len(a.points()) == 36
    assert a == b  # the points made are a cache, not a difference
