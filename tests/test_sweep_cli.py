"""`curvtrack sweep` and `curvtrack compare`: in process, and a real interrupted process."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

from curvtrack.cli import main
from curvtrack.reproduce import reproduce
from curvtrack.sweep import designs
from curvtrack.sweep.designs import StudyError
from curvtrack.sweep.study import METRICS

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def small_study(write_study: Callable[..., Path]) -> Path:
    return write_study(
        """
        name: small
        base: {configs}/paper_table1.yaml
        design: {{type: grid}}
        parameters:
          tracker.position_error_limit: [3, 10]
          tracker.increment_large_deg: [1.0, 1.5, 2.0]
        """,
    )


@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_a_compilation_of_the_fast_engine_is_said_before_the_runs(
    command: str,
    small_study: Path,
    write_study: Callable[..., Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """After an install the first sweep or tuning compiles the loop for minutes: silent,
    it looked hung."""
    import time

    from curvtrack import fast

    real = fast.fast_summaries
    loads: list[float] = []

    def compiling(*args: object, **kwargs: object) -> object:
        loads.append(time.perf_counter())
        time.sleep(0.4)  # a compilation, as far as the notice can tell
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(fast, "fast_summaries", compiling)
    monkeypatch.setattr(fast, "COMPILE_NOTICE_S", 0.05)
    study = small_study
    if command == "tune":
        study = write_study(
            "name: t\nbase: {configs}/paper_table1.yaml\n"
            "parameters: {{tracker.position_error_limit: {{low: 3, high: 10}}}}\n"
            "tune: {{trials: 2, sampler: {{type: random, seed: 1}}}}\n"
        )
    argv = [command, str(study), "--out", str(tmp_path / "o"), "--no-plot", "--workers", "1"]
    assert main(argv) == 0
    assert loads  # the load went through the patched call
    err = capsys.readouterr().err
    assert err.splitlines()[0] == f"curvtrack: {fast.COMPILE_NOTICE}"


def test_sweep_writes_the_table_figures_and_summary(
    small_study: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(["sweep", str(small_study), "--out", str(out), "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    assert "study small: 6 runs (6 settings x 1 path), 6 ok, 0 failed" in printed
    assert "best settings by steps (minimize):" in printed
    assert "spread over ok runs:" in printed
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == 6
    # The best row printed first is the one with the fewest steps.
    best = table.sort_values(["steps", "max_position_error"]).iloc[0]
    assert best["run_id"] in printed.split("best settings")[1].splitlines()[2]
    for name in ("fig_main_effects.png", "fig_heatmap.png", "fig_pareto.png", "fig_overlay.png"):
        assert (out / name).read_bytes().startswith(PNG), name
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["study_file"] == str(small_study.resolve())


def test_each_row_equals_curvtrack_track_alone(small_study: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["sweep", str(small_study), "--out", str(out), "--no-plot", "--workers", "2"]) == 0
    table = pd.read_parquet(out / "results.parquet")
    for row in table.to_dict("records"):
        track_out = tmp_path / row["run_id"]
        overrides = [
            f"tracker.position_error_limit={row['tracker.position_error_limit']}",
            f"tracker.increment_large_deg={row['tracker.increment_large_deg']}",
        ]
        args = ["track", str(CONFIGS / "paper_table1.yaml"), "--no-plot", "--out", str(track_out)]
        for o in overrides:
            args += ["--set", o]
        assert main(args) == 0
        summary = json.loads((track_out / "summary.json").read_text())
        for metric in METRICS:
            assert row[metric] == summary[metric], metric


def test_paper_variations_study_reproduces_the_readme_table(tmp_path: Path) -> None:
    out = tmp_path / "out"
    study = REPO / "studies" / "paper_variations.yaml"
    assert main(["sweep", str(study), "--out", str(out), "--no-plot", "--workers", "1"]) == 0
    table = pd.read_parquet(out / "results.parquet")
    ours = reproduce(plot=False)
    ours = ours[ours["source"] == "curvtrack"].reset_index(drop=True)
    assert table["steps"].tolist() == ours["steps"].tolist()
    assert table["corrections"].tolist() == ours["calculations"].tolist()
    assert table["max_position_error"].tolist() == pytest.approx(
        ours["max_position_error"].tolist()
    )


def test_compare_draws_an_overlay(small_study: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["sweep", str(small_study), "--out", str(out), "--no-plot", "--workers", "1"]) == 0
    run_id = pd.read_parquet(out / "results.parquet")["run_id"].iloc[0]
    assert (
        main(["track", str(CONFIGS / "paper_position_3mm.yaml"), "--out", str(tmp_path / "t")]) == 0
    )
    figure = tmp_path / "cmp.png"
    refs = [str(CONFIGS / "paper_table1.yaml"), f"{out}@{run_id[:6]}", str(tmp_path / "t")]
    assert main(["compare", *refs, "--out", str(figure)]) == 0
    assert figure.read_bytes().startswith(PNG)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["compare", "CONFIG"], r"compare needs two or more runs"),
        (["compare", "{out}@zzzz", "{table1}"], r"no run with an id starting 'zzzz'"),
        (["compare", "{tmp}@abc", "{table1}"], r"no study results at"),
        (
            ["compare", "{table1}", "{out}"],
            r"error: .*out: a study's results, not a run; name one of its runs as .*out@RUN_ID",
        ),
        (
            ["compare", "{tmp}/garbled@abc", "{table1}"],
            r"garbled@abc: cannot read study results from .*garbled/results\.parquet: .*Parquet",
        ),
        (
            ["compare", "{table1}", "{table1}", "--out", "{tmp}/cmp.xyz"],
            r"--out: the figure file needs a suffix of a format matplotlib writes "
            r"\(.*pdf, .*png, .*svg.*\), but got '.*cmp\.xyz'$",
        ),
        (
            ["compare", "{table1}", "{table1}", "--out", "{tmp}"],
            r"--out: '.*' is a folder; name a file, e\.g\. .*compare\.png$",
        ),
        # Several runs are named at once: the message says which one is at fault.
        (["compare", "{sine}", "{table1}"], r"error: .*paths/sine\.yaml: mechanism: required key"),
        (
            ["compare", "{table1}", "{off_path}"],
            r"error: .*off_path\.yaml: mechanism: the initial pose lambda0_deg=0\.0, "
            r"mu0_deg=20\.0 puts C at .* mm from the path, more than",
        ),
        (["sweep", "{tmp}/missing.yaml"], r"missing\.yaml: no such study file$"),
        (
            ["sweep", "{tmp}/dangling.yaml"],
            r"dangling\.yaml: no such study file: a symbolic link to .*gone\.yaml, which does not",
        ),
        (["sweep", "{study}", "--workers", "0"], r"--workers: must be at least 1"),
    ],
)
def test_bad_sweep_and_compare_arguments(
    args: list[str],
    message: str,
    small_study: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "out"
    if any("{out}" in a for a in args):
        assert (
            main(["sweep", str(small_study), "--out", str(out), "--no-plot", "--workers", "1"]) == 0
        )
        capsys.readouterr()
    (tmp_path / "dangling.yaml").symlink_to(tmp_path / "gone.yaml")
    (tmp_path / "garbled").mkdir()
    (tmp_path / "garbled" / "results.parquet").write_bytes(b"not a table")
    off_path = yaml.safe_load((CONFIGS / "paper_table1.yaml").read_text())
    off_path["mechanism"]["lambda0_deg"] = 0.0  # C 170 mm off the path's start
    (tmp_path / "off_path.yaml").write_text(yaml.safe_dump(off_path))
    values = {
        "out": str(out),
        "tmp": str(tmp_path),
        "study": str(small_study),
        "table1": str(CONFIGS / "paper_table1.yaml"),
        "sine": str(CONFIGS / "paths" / "sine.yaml"),
        "off_path": str(tmp_path / "off_path.yaml"),
    }
    argv = [a.format(**values) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("curvtrack: error:")
    assert re.search(message, err[-1]), err
    assert "Traceback" not in "\n".join(err)


def test_compare_takes_a_config_whose_name_has_an_at_sign(tmp_path: Path) -> None:
    """``a@b.yaml`` was read as run ``b.yaml`` of a study in ``a``: no study results."""
    from curvtrack.sweep.report import resolve_ref

    named = tmp_path / "table1@v2.yaml"
    named.write_text((CONFIGS / "paper_table1.yaml").read_text())
    ref = resolve_ref(str(named))
    assert ref.label == "table1@v2"
    assert ref.config == resolve_ref(str(CONFIGS / "paper_table1.yaml")).config


@pytest.mark.parametrize(
    ("cell", "message"),
    [
        ('{"mechanism": ', r"is not a JSON mapping \(Expecting value: line 1"),
        ("[1, 2]", r"not a JSON mapping \(a list, not a mapping\); the results table is damaged"),
        (None, r"has no valid config"),
    ],
)
def test_compare_names_a_damaged_config_cell_of_a_study_table(
    cell: str | None,
    message: str,
    small_study: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "out"
    assert main(["sweep", str(small_study), "--out", str(out), "--no-plot", "--workers", "1"]) == 0
    table = pd.read_parquet(out / "results.parquet")
    table["config"] = table["config"].astype(object)
    table.loc[0, "config"] = cell
    table.to_parquet(out / "results.parquet")
    capsys.readouterr()
    ref = f"{out}@{table['run_id'].iloc[0]}"
    assert main(["compare", ref, str(CONFIGS / "paper_table1.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"curvtrack: error: {ref}: ")
    assert re.search(message, err[0]), err


def test_a_base_setting_that_cannot_run_is_left_out_of_the_overlay_with_a_note(
    write_study: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The study's runs lengthen the arm to reach a path that the base arm cannot: the
    sweep succeeds, and its overlay shows the best run alone and says why."""
    far = tmp_path / "far.yaml"
    far.write_text(
        "type: circle\nname: far\ncenter: [1200.0, 0.0]\nradius: 100.0\n"
        "start_deg: 0.0\nsweep_deg: 90.0\n"
    )
    study = write_study(
        f"""
        name: longer_arm
        base: {{configs}}/paper_table1.yaml
        parameters:
          mechanism.l1: [500.0, 900.0]
        paths: [{far}]
        """
    )
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--workers", "1"]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert "study longer_arm: 2 runs (2 settings x 1 path), 1 ok, 1 failed" in printed[0]
    # The run's fault in its own words, as an invalid setting's: not "ConfigError: path: ...".
    table = pd.read_parquet(out / "results.parquet")
    (error,) = table.loc[table["status"] == "failed", "error"]
    assert error.startswith("path: the path starts at (1300, 0) mm"), error
    note = next(line for line in printed if "left out" in line)
    assert note.startswith(
        "fig_overlay.png: base settings left out: path: the path starts at (1300, 0) mm"
    )
    assert printed[-1] == f"results: {out / 'results.parquet'}"
    assert (out / "fig_overlay.png").read_bytes().startswith(PNG)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (
            "name: x\nbase: {configs}/paper_table1.yaml\ndesign: {{type: factorial}}\n",
            "unknown design 'factorial'",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\nparameters:\n  tracker.nope: [1]\n",
            "unknown key 'nope'; valid keys:",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\nparameters:\n  tracker.theta_gain: []\n",
            "list of values is empty",
        ),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "parameters:\n  tracker.theta_gain: {{low: -1, high: 1, log: true}}\n",
            "a log range needs `low > 0`",
        ),
        ("name: [\n", "malformed YAML"),
        (
            "name: x\nbase: {configs}/paper_table1.yaml\n"
            "parameters:\n  tracker.theta_gain: {{low: 0.1, high: 0.9, num: 2.0}}\n",
            "parameters.tracker.theta_gain.num: must be a whole number, but got 2.0",
        ),
    ],
)
def test_bad_studies_exit_2_with_one_line(
    tmp_path: Path, body: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    study = tmp_path / "bad.yaml"
    study.write_text(body.format(configs=CONFIGS))
    assert main(["sweep", str(study), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert message in err
    assert err.startswith("curvtrack: error:")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (
            "parameters:\n  tracker.theta_gain: {{low: 0.1, high: 0.9, num: 101}}\n",
            "parameters: the study would have 101 runs (a grid of tracker.theta_gain 101 "
            "values, on 1 path), more than the 100 a sweep holds",
        ),
        (
            "design: {{type: sobol, samples: 51}}\n"
            "paths: [{configs}/paths/sine.yaml, {configs}/paths/circle.yaml]\n"
            "parameters:\n  tracker.theta_gain: {{low: 0.1, high: 0.9}}\n",
            "design.samples: the study would have 102 runs (51 samples on 2 paths), more than",
        ),
    ],
)
def test_a_study_of_more_runs_than_a_sweep_holds_is_refused_before_any_file(
    tmp_path: Path,
    body: str,
    message: str,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A slip (a `num` of 1e9) would fill the memory before the first run; the limit is
    lowered here so that the test cannot, whatever the code does."""
    monkeypatch.setattr(designs, "MAX_RUNS", 100)
    study = tmp_path / "big.yaml"
    study.write_text(
        f"name: big\nbase: {{configs}}/paper_table1.yaml\n{body}".format(configs=CONFIGS)
    )
    assert main(["sweep", str(study), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"curvtrack: error: {message}")
    assert not (tmp_path / "o").exists()
    # Tuning never makes the design's points: its own checks speak.
    assert main(["tune", str(study), "--trials", "1", "--out", str(tmp_path / "t")]) == 2
    assert "the study has no `tune` section" in capsys.readouterr().err


@pytest.mark.filterwarnings("default::UserWarning")
def test_a_librarys_warning_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], write_study: Callable[..., Path]
) -> None:
    """scipy warns of a Sobol design of 10 samples (not a power of 2), a common choice: the
    sweep says so in one line, not in two with a line of scipy's caller."""
    study = write_study(
        "name: s\nbase: {configs}/paper_table1.yaml\ndesign: {{type: sobol, samples: 10}}\n"
        "parameters: {{tracker.theta_gain: {{low: 0.2, high: 0.9}}}}\n"
    )
    assert main(["sweep", str(study), "--out", str(tmp_path / "o"), "--no-plot"]) == 0
    err = capsys.readouterr().err
    assert err == (
        "curvtrack: warning: The balance properties of Sobol' points require n to be a "
        "power of 2.\n"
    )


@pytest.mark.parametrize("junk", ["text", "folder"])
def test_a_part_the_store_did_not_write_is_a_one_line_error(
    small_study: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], junk: str
) -> None:
    """A file (or a folder) in parts/ that is no Parquet part: every later sweep there
    raised ArrowInvalid. It is named, and the stored results stay as they were."""
    out = tmp_path / "o"
    assert main(["sweep", str(small_study), "--out", str(out), "--no-plot"]) == 0
    before = (out / "results.csv").read_bytes()
    bad = out / "parts" / "part-zzz.parquet"
    bad.parent.mkdir(exist_ok=True)
    if junk == "text":
        bad.write_text("junk")
    else:
        bad.mkdir()
    capsys.readouterr()
    assert main(["sweep", str(small_study), "--out", str(out), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"curvtrack: error: {bad}: not a part of stored results (")
    assert err.rstrip().endswith("move it away, or run with --fresh")
    assert (out / "results.csv").read_bytes() == before


def _damaged(table: pa.Table, damage: str) -> pa.Table:
    """``table`` (a stored part) damaged as ``damage`` says."""
    if damage == "no status":
        return table.drop_columns(["status"])
    column, value = {
        "odd status": ("status", pa.array(["weird"] * len(table))),
        "steps as text": ("steps", pa.array(["many"] * len(table))),
        "run_id as a number": ("run_id", pa.array(range(len(table)))),
    }[damage]
    return table.set_column(table.schema.get_field_index(column), column, value)


@pytest.mark.parametrize(
    ("damage", "problem"),
    [
        ("no status", "no column 'status'"),
        # Its rows counted as done, and never ran again.
        ("odd status", "status 'weird', not one of ok, failed"),
        ("steps as text", "column 'steps' holds string, not integers"),
        ("run_id as a number", "column 'run_id' holds int64, not texts"),
    ],
)
def test_a_part_of_damaged_columns_is_a_one_line_error(
    small_study: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    damage: str,
    problem: str,
) -> None:
    out = tmp_path / "o"
    assert main(["sweep", str(small_study), "--out", str(out), "--no-plot"]) == 0
    stored = pq.read_table(out / "results.parquet").slice(0, 2)
    bad = out / "parts" / "part-zzz.parquet"
    pq.write_table(_damaged(stored.drop_columns(["path"]), damage), bad)
    capsys.readouterr()
    assert main(["sweep", str(small_study), "--out", str(out), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"curvtrack: error: {bad}: not a part of stored results ({problem}); move it away, "
        "or run with --fresh\n"
    )


def test_a_sweep_removes_the_temporaries_a_killed_sweep_left(
    small_study: Path, tmp_path: Path
) -> None:
    """Killed while it wrote its table, a sweep left ``.results.csv.<hex>.tmp`` (as large
    as the table) that no later sweep removed. A file of another name stays."""
    out = tmp_path / "o"
    (out / "parts").mkdir(parents=True)
    hexes = [f"{k:032x}" for k in range(3)]
    left = [
        out / f".results.csv.{hexes[0]}.tmp",
        out / f".manifest.json.{hexes[1]}.tmp",
        out / "parts" / f".part-20261217T000000000000-0000.parquet.{hexes[2]}.tmp",
    ]
    other = out / ".notes.tmp"
    an_hour_ago = time.time() - 3600
    for file in [*left, other]:
        file.write_text("left")
        os.utime(file, (an_hour_ago, an_hour_ago))
    assert main(["sweep", str(small_study), "--out", str(out), "--no-plot"]) == 0
    assert not any(file.exists() for file in left)
    assert other.exists()


def test_a_part_damaged_inside_its_data_is_a_one_line_error(tmp_path: Path) -> None:
    """Bytes changed inside a part's column of numbers: the part read as other numbers
    (3.17e-182 for 6.625), and a resumed sweep kept them. Its pages carry checksums."""
    from curvtrack.sweep.store import ResultsStore

    store = ResultsStore(tmp_path / "o")
    values = [6.625 + k for k in range(2000)]
    store.append(
        [{"run_id": f"r{k}", "status": "ok", "max_position_error": v} for k, v in enumerate(values)]
    )
    assert store.load()["max_position_error"].tolist() == values
    (part,) = store.part_files()
    chunk = pq.ParquetFile(part).metadata.row_group(0).column(2)
    assert chunk.path_in_schema == "max_position_error"
    data = bytearray(part.read_bytes())
    middle = chunk.data_page_offset + chunk.total_compressed_size // 2  # past the header
    data[middle] ^= 0xFF
    part.write_bytes(bytes(data))
    with pytest.raises(StudyError, match=r"not a part of stored results \(.*CRC checksum"):
        ResultsStore(tmp_path / "o").load()  # as a resumed sweep reads it


@pytest.mark.parametrize("damage", ["no status", "odd status", "steps as text"])
def test_a_damaged_results_table_is_not_taken_for_stored_rows(
    small_study: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], damage: str
) -> None:
    """``results.parquet`` is the sweep's own output, rewritten each sweep: damaged, it is
    not read (a sweep crashed on it), and the runs that only it held run again."""
    out = tmp_path / "o"
    assert main(["sweep", str(small_study), "--out", str(out), "--no-plot"]) == 0
    before = pd.read_csv(out / "results.csv").drop(columns=["wall_time_s"])
    table = pq.read_table(out / "results.parquet")
    pq.write_table(
        _damaged(table, damage).replace_schema_metadata(table.schema.metadata),
        out / "results.parquet",
    )
    capsys.readouterr()
    assert main(["sweep", str(small_study), "--out", str(out), "--no-plot"]) == 0
    assert "6 computed now, 0 already done" in capsys.readouterr().out
    after = pd.read_csv(out / "results.csv").drop(columns=["wall_time_s"])
    pd.testing.assert_frame_equal(after, before)


# -- resume in a real process ----------------------------------------------------------------


def _parts(out: Path) -> list[Path]:
    return sorted((out / "parts").glob("part-*.parquet")) if (out / "parts").exists() else []


def _ids(files: list[Path]) -> list[str]:
    return [i for f in files for i in pd.read_parquet(f, columns=["run_id"])["run_id"]]


def _start(study: Path, out: Path) -> subprocess.Popen[bytes]:
    # CURVTRACK_POOL_STARTUP_S=0: a worker pool, as a large study would use, even for this one.
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "CURVTRACK_POOL_STARTUP_S": "0"}
    return subprocess.Popen(
        [sys.executable, "-m", "curvtrack", "sweep", str(study), "--out", str(out), "--no-plot"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
        # A shell running this suite in the background ignores SIGINT, and children inherit
        # that; a user's terminal does not. Restore the default so Ctrl-C is what we test.
        preexec_fn=_default_sigint,
    )


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_for_parts(proc: subprocess.Popen[bytes], out: Path, more_than: int) -> None:
    deadline = time.monotonic() + 120
    while len(_parts(out)) <= more_than:
        assert proc.poll() is None, "the sweep finished before it could be interrupted"
        assert time.monotonic() < deadline
        time.sleep(0.05)


_SLOW_RUNS = {
    # Small increments make the runs long enough (about 1,500 steps) to interrupt twice.
    "tracker.position_error_limit": {"low": 3.0, "high": 12.0},
    "tracker.increment_large_deg": [0.1],
    "tracker.increment_small_deg": [0.05],
}


@pytest.mark.parametrize(
    ("runs", "parameters"),
    [
        # Tracker values only: the fast lane, on threads of the sweep's process.
        (20000, _SLOW_RUNS),
        # A mechanism key too: every run validated on its own and run on worker processes.
        (3000, {**_SLOW_RUNS, "mechanism.l2": {"low": 499.0, "high": 501.0}}),
    ],
    ids=["fast-lane", "worker-pool"],
)
def test_resume_after_sigint_and_sigkill(
    tmp_path: Path, write_study: Callable[..., Path], runs: int, parameters: dict[str, Any]
) -> None:
    """A sweep interrupted twice (Ctrl-C, then SIGKILL): nothing lost, nothing computed
    twice, on either way a sweep runs its runs."""
    flow = json.dumps(parameters).replace("{", "{{").replace("}", "}}")  # JSON is YAML
    study = write_study(
        "name: resume\n"
        "base: {configs}/paper_table1.yaml\n"
        f"design: {{{{type: random, samples: {runs}, seed: 5}}}}\n"
        f"parameters: {flow}\n"
    )
    out = tmp_path / "out"
    started: list[subprocess.Popen[bytes]] = []
    try:
        _interrupt_kill_resume(study, out, started, runs)
    finally:  # a failed assertion must not leave a sweep running or its pipe open
        for proc in started:
            if proc.poll() is None:
                proc.kill()
            proc.communicate()


def _interrupt_kill_resume(
    study: Path, out: Path, started: list[subprocess.Popen[bytes]], runs: int
) -> None:
    proc = _start(study, out)
    started.append(proc)
    _wait_for_parts(proc, out, more_than=1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert b"Traceback" not in err
    after_int = _parts(out)
    done_int = _ids(after_int)
    assert 0 < len(done_int) < runs
    # Ctrl-C still leaves the consolidated table of what was done.
    table = pd.read_parquet(out / "results.parquet")
    assert int((table["status"] == "ok").sum()) == len(set(done_int))

    proc = _start(study, out)
    started.append(proc)
    _wait_for_parts(proc, out, more_than=len(after_int) + 1)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)  # the workers notice and exit, closing the pipe
    after_kill = _parts(out)
    assert set(after_int) <= set(after_kill)

    proc = _start(study, out)
    started.append(proc)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    final = _parts(out)
    ids = _ids(final)
    assert len(set(ids)) == len(ids)  # no run computed twice
    # The parts written before each interruption are untouched.
    assert set(after_kill) <= set(final)
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == runs
    assert table["run_id"].is_unique
    assert (table["status"] == "ok").all()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["skipped_as_done"] == len(_ids(after_kill))
    # The last sweep's last rows are in the table only (it keeps them for a resume).
    assert manifest["computed_this_call"] + manifest["skipped_as_done"] == runs
    assert set(ids) <= set(table["run_id"])
    assert yaml.safe_load(study.read_text())["name"] == manifest["study"]


def _worker_processes(pid: int) -> list[str]:
    """The multiprocessing workers among the children of process ``pid``."""
    try:
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:  # the process ended
        return []
    found = []
    for child in children:
        with contextlib.suppress(OSError):  # a child that ended meanwhile
            if b"--multiprocessing-fork" in Path(f"/proc/{child}/cmdline").read_bytes():
                found.append(child)
    return found


@pytest.mark.parametrize("ctrl_c", ["taken", "ignored"])
def test_sigterm_stops_a_sweep_as_ctrl_c_does_and_says_so(
    small_study: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    ctrl_c: str,
) -> None:
    """SIGTERM (a scheduler's request to stop) ended the process at once: no table of the
    runs done, no word. Now the runs finished are in the table, the status is 128 + 15,
    and the signal's handler is put back after the command. Also where Ctrl-C is ignored,
    as in a script's background job (there SIGTERM was ignored too: the sweep ran on)."""
    from curvtrack.sweep import engine

    real = engine.design_columns
    sent: list[int] = []

    def terminated(*args: Any, **kwargs: Any) -> Any:
        # While the runs go: the threads have them, this thread makes the table's columns
        # (once: the interrupted sweep makes them again for its table).
        if not sent:
            sent.append(os.getpid())
            os.kill(os.getpid(), signal.SIGTERM)
        return real(*args, **kwargs)

    monkeypatch.setattr(engine, "design_columns", terminated)
    before = signal.getsignal(signal.SIGTERM)
    # Python's handler, as in a terminal (a suite run in the background inherits SIGINT
    # ignored), or ignored.
    taken = signal.default_int_handler if ctrl_c == "taken" else signal.SIG_IGN
    previous = signal.signal(signal.SIGINT, taken)
    try:
        status = main(["sweep", str(small_study), "--out", str(tmp_path / "o"), "--no-plot"])
    finally:
        signal.signal(signal.SIGINT, previous)
    assert (status, capsys.readouterr().err) == (143, "curvtrack: terminated (SIGTERM)\n")
    assert signal.getsignal(signal.SIGTERM) is before
    table = pd.read_parquet(tmp_path / "o" / "results.parquet")
    assert len(table) == 6
    assert set(table["status"]) <= {"ok", "pending"}


@pytest.mark.parametrize(
    ("first", "second", "expected"),
    [
        (signal.SIGINT, signal.SIGINT, (130, "curvtrack: interrupted\n")),
        (signal.SIGTERM, signal.SIGTERM, (143, "curvtrack: terminated (SIGTERM)\n")),
        # No first: a Ctrl-C that comes as the finished sweep writes its table.
        (None, signal.SIGINT, (130, "curvtrack: interrupted\n")),
    ],
    ids=["SIGINT twice", "SIGTERM twice", "SIGINT at the end"],
)
def test_ctrl_c_again_while_the_table_is_written_is_held_until_it_is(
    small_study: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    first: signal.Signals | None,
    second: signal.Signals,
    expected: tuple[int, str],
) -> None:
    """Ctrl-C again in the middle of the table's write (a quick double Ctrl-C) ended the
    write: no ``results.parquet``, the finished rows only in ``parts/``, or a traceback.
    Now it is held until the table and the manifest are written."""
    from curvtrack.sweep import engine, store

    real_columns, real_write = engine.design_columns, store.ResultsStore.write_table

    def interrupted(*args: Any, **kwargs: Any) -> Any:
        if first is not None:
            os.kill(os.getpid(), first)
        return real_columns(*args, **kwargs)

    def written(*args: Any, **kwargs: Any) -> Any:
        os.kill(os.getpid(), second)  # taken at once, but for the hold
        return real_write(*args, **kwargs)

    monkeypatch.setattr(engine, "design_columns", interrupted)
    monkeypatch.setattr(store.ResultsStore, "write_table", written)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        status = main(["sweep", str(small_study), "--out", str(tmp_path / "o"), "--no-plot"])
    finally:
        signal.signal(signal.SIGINT, previous)
    assert (status, capsys.readouterr().err) == expected
    table = pd.read_parquet(tmp_path / "o" / "results.parquet")
    assert len(table) == len(pd.read_csv(tmp_path / "o" / "results.csv")) == 6
    assert set(table["status"]) <= {"ok", "pending"}
    assert json.loads((tmp_path / "o" / "manifest.json").read_text())["runs"] == 6


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux's /proc")
@pytest.mark.parametrize(
    "command",
    [
        ["sweep", "{study}", "--no-plot"],
        ["tune", str(REPO / "studies" / "tune_paper_10mm.yaml"), "--workers", "2"],
    ],
    ids=["sweep", "tune"],
)
@pytest.mark.parametrize(
    ("signum", "expected"),
    [
        (signal.SIGINT, (130, "curvtrack: interrupted\n")),
        # A scheduler's request to stop, sent to every process of the job: the command
        # ended at once with nothing said, its table unwritten.
        (signal.SIGTERM, (143, "curvtrack: terminated (SIGTERM)\n")),
    ],
    ids=["SIGINT", "SIGTERM"],
)
def test_ctrl_c_while_the_workers_start_prints_one_line(
    command: list[str],
    signum: signal.Signals,
    expected: tuple[int, str],
    write_study: Callable[..., Path],
    tmp_path: Path,
) -> None:
    """Ctrl-C reaches every process of the terminal's group. Workers still importing
    (before their initializer ignores it) each printed a KeyboardInterrupt traceback."""
    study = write_study(
        "name: slow\n"
        "base: {configs}/paper_table1.yaml\n"
        "design: {{type: random, samples: 4000, seed: 1}}\n"
        "parameters: {{mechanism.l1: {{low: 480.0, high: 520.0}}}}\n"
    )
    argv = [a.replace("{study}", str(study)) for a in command]
    proc = subprocess.Popen(
        [sys.executable, "-m", "curvtrack", *argv, "--out", str(tmp_path / "o")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "CURVTRACK_POOL_STARTUP_S": "0"},
        start_new_session=True,  # a process group of its own, as a terminal's job
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.monotonic() + 60
        while len(_worker_processes(proc.pid)) < 2:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.005)
        time.sleep(0.2)  # the workers import numpy and the engine for about a second
        os.killpg(proc.pid, signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert (proc.returncode, err.decode()) == expected


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux's /proc")
def test_sigterm_to_every_process_of_a_sweep_on_workers_stores_what_is_done(
    write_study: Callable[..., Path], tmp_path: Path
) -> None:
    """A scheduler's SIGTERM reaches the sweep and its worker processes, which die of it:
    the sweep stores what is done, writes its table and ends with 143 in one line (on
    Python before 3.11.5 it then hung at exit, its pool's feeder thread writing into a pipe
    no worker read)."""
    study = write_study(
        "name: term\n"
        "base: {configs}/paper_table1.yaml\n"
        "design: {{type: random, samples: 6000, seed: 1}}\n"
        "parameters: {{mechanism.l1: {{low: 480.0, high: 520.0}}}}\n"
    )
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [sys.executable, "-m", "curvtrack", "sweep", str(study), "--out", str(out), "--no-plot"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "CURVTRACK_POOL_STARTUP_S": "0"},
        start_new_session=True,
    )
    try:
        _wait_for_parts(proc, out, more_than=1)
        os.killpg(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert (proc.returncode, err.decode()) == (143, "curvtrack: terminated (SIGTERM)\n")
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == 6000
    statuses = table["status"].value_counts()
    assert statuses["ok"] > 0  # the runs done are stored
    assert statuses["pending"] > 0  # and the others left to a resumption


def test_a_folder_swept_again_keeps_no_figure_of_the_sweep_before(
    small_study: Path, write_study: Callable[..., Path], tmp_path: Path
) -> None:
    """The heatmap of a two-parameter study stayed beside a one-parameter study's results,
    and every figure beside a --no-plot sweep's."""
    out = tmp_path / "out"
    figures = {"fig_main_effects.png", "fig_heatmap.png", "fig_pareto.png", "fig_overlay.png"}
    assert main(["sweep", str(small_study), "--out", str(out), "--workers", "1"]) == 0
    assert {p.name for p in out.glob("fig_*.png")} == figures
    one = write_study(
        "name: small\nbase: {configs}/paper_table1.yaml\ndesign: {{type: grid}}\n"
        "parameters:\n  tracker.position_error_limit: [3, 10]\n",
        "one.yaml",
    )
    assert main(["sweep", str(one), "--out", str(out), "--workers", "1", "--fresh"]) == 0
    assert {p.name for p in out.glob("fig_*.png")} == figures - {"fig_heatmap.png"}
    assert main(["sweep", str(one), "--out", str(out), "--no-plot"]) == 0
    assert not list(out.glob("fig_*.png"))


def test_the_summary_tells_repeats_of_a_setting_from_runs_stored_before(
    write_study: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A list of values 3, 3, 3.0: one setting thrice. A new folder said "1 computed now,
    2 already done"."""
    study = write_study(
        "name: rep\nbase: {configs}/paper_table1.yaml\n"
        "parameters: {{tracker.position_error_limit: [3, 3, 3.0, 5]}}\n"
    )
    out = tmp_path / "out"
    argv = ["sweep", str(study), "--out", str(out), "--no-plot", "--workers", "1"]
    assert main(argv) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.endswith(
        "4 ok, 0 failed; 2 computed now, 0 already done, 2 repeating a setting of the design "
        "(run once)"
    )
    assert main(argv) == 0
    again = capsys.readouterr().out.splitlines()[0]
    assert again.endswith(
        "0 computed now, 2 already done, 2 repeating a setting of the design (run once)"
    )
    assert len(pd.read_csv(out / "results.csv")) == 4  # a row per setting of the design
