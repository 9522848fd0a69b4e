"""The ``curvtrack`` command, run in-process through ``main(argv)``."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import matplotlib
import pandas as pd
import pytest
import yaml

from curvtrack import __version__
from curvtrack.cli import build_parser, console, main
from curvtrack.config import load_track_config, packaged_config, run_track
from curvtrack.reproduce import NOT_REPORTED, PAPER_CONFIGS, PAPER_FIGURES

matplotlib.use("Agg")

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
RUN_FILES = {"steps.csv", "summary.json", "config.yaml", "fig_path.png", "fig_joints_error.png"}
TABLE1 = packaged_config("paper_table1")


def _files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


def _summary(folder: Path) -> dict[str, object]:
    data: dict[str, object] = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    return data


def _assert_one_line_error(err: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("curvtrack: error: ")
    assert "Traceback" not in err


@pytest.fixture
def table1_copy(tmp_path: Path) -> Path:
    """The bundled Table 1 config, as plain data in a file of its own."""
    target = tmp_path / "table1.yaml"
    target.write_text(TABLE1.read_text(encoding="utf-8"), encoding="utf-8")
    return target


# -- track ------------------------------------------------------------------------------------


def test_track_writes_every_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["track", str(TABLE1), "--out", str(out)]) == 0
    assert _files(out) == RUN_FILES
    for name in ("fig_path.png", "fig_joints_error.png"):
        data = (out / name).read_bytes()
        assert len(data) > 1000
        assert data.startswith(PNG_SIGNATURE)

    # Written again with --no-plot: the first run's figures are not left to pass for the
    # second's.
    circle = Path(__file__).resolve().parents[1] / "configs" / "circle_loop.yaml"
    assert main(["track", str(circle), "--out", str(out), "--no-plot"]) == 0
    assert _files(out) == RUN_FILES - {"fig_path.png", "fig_joints_error.png"}
    assert main(["track", str(TABLE1), "--out", str(out)]) == 0

    result = run_track(load_track_config(TABLE1))
    assert _summary(out) == result.summary.to_dict()
    steps = pd.read_csv(out / "steps.csv")
    expected = result.to_pandas()
    assert list(steps.columns) == list(expected.columns)
    pd.testing.assert_frame_equal(steps, expected, check_dtype=False)

    printed = capsys.readouterr().out
    summary = result.summary
    assert f"steps                 {summary.steps}\n" in printed
    assert f"{summary.corrections} ({summary.corrections_lambda} with lambda" in printed
    assert f"{summary.max_position_error:.3f} mm (overshoot {summary.overshoot_pct:.1f} %)" in (
        printed
    )
    assert summary.termination in printed
    # Aligned: every value starts in the same column, two spaces after the longest key.
    rows = [line for line in printed.splitlines() if line]
    width = len("max tangential error")
    for line in rows:
        assert line[:width].strip(), line
        assert line[width : width + 2] == "  ", line
        assert line[width + 2] != " ", line


def test_track_default_out_is_runs_config_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["track", str(TABLE1), "--no-plot"]) == 0
    assert (tmp_path / "runs" / "paper_table1" / "summary.json").is_file()


def test_track_resolved_config_runs_again_identically(tmp_path: Path) -> None:
    first, second = tmp_path / "first", tmp_path / "second"
    assert main(["track", str(TABLE1), "--out", str(first), "--no-plot"]) == 0
    resolved = yaml.safe_load((first / "config.yaml").read_text(encoding="utf-8"))
    assert resolved == load_track_config(TABLE1).resolved()
    assert main(["track", str(first / "config.yaml"), "--out", str(second), "--no-plot"]) == 0
    assert _summary(second) == _summary(first)
    assert (second / "steps.csv").read_text() == (first / "steps.csv").read_text()
    assert (second / "config.yaml").read_text() == (first / "config.yaml").read_text()


def test_track_set_override_acts_as_the_setting(tmp_path: Path) -> None:
    out = tmp_path / "limit3"
    argv = ["track", str(TABLE1), "--set", "tracker.position_error_limit=3", "--out", str(out)]
    assert main([*argv, "--no-plot"]) == 0
    direct = run_track(load_track_config(packaged_config("paper_position_3mm")))
    table1 = run_track(load_track_config(TABLE1))
    summary = _summary(out)
    assert summary == direct.summary.to_dict()
    assert summary != table1.summary.to_dict()
    resolved = yaml.safe_load((out / "config.yaml").read_text(encoding="utf-8"))
    assert resolved["tracker"]["position_error_limit"] == 3.0


def test_summary_json_is_json_when_a_figure_is_not_finite(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A figure that is not finite (a limit near the floats' largest once made the
    overshoot -inf) is ``null`` in ``summary.json``, not ``-Infinity``, which is not JSON;
    the other figures are the run's."""
    import dataclasses

    from curvtrack.reproduce import write_run
    from curvtrack.results import TrackResult

    result = run_track(load_track_config(TABLE1))
    figures = dataclasses.replace(result.summary, overshoot_pct=-math.inf)
    monkeypatch.setattr(TrackResult, "summary", property(lambda self: figures))
    write_run(result, tmp_path, plot=False)
    text = (tmp_path / "summary.json").read_text(encoding="utf-8")
    summary = json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in JSON"))
    assert summary["overshoot_pct"] is None
    assert summary["steps"] == 114
    assert summary["max_position_error"] == figures.max_position_error


def test_the_largest_position_limit_has_a_finite_overshoot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """At 1e9 mm (the bound of every length) no correction is made, and the overshoot is
    close to -100 %; 1.7e308 mm, which overflowed it to -inf, is refused."""
    out = tmp_path / "huge"
    argv = ["track", str(TABLE1), "--out", str(out), "--no-plot"]
    assert main([*argv, "--set", "tracker.position_error_limit=1e9"]) == 0
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert -100.0 < summary["overshoot_pct"] < -99.9
    assert main([*argv, "--set", "tracker.position_error_limit=1.7e308"]) == 2
    assert "`position_error_limit <= 1e9` must hold (mm)" in capsys.readouterr().err


def test_track_several_overrides(tmp_path: Path) -> None:
    out = tmp_path / "both"
    sets = ["tracker.curvature_limit=0.0009", "tracker.curvature_rate_limit=0.0009"]
    argv = ["track", str(TABLE1), "--out", str(out), "--no-plot"]
    for item in sets:
        argv += ["--set", item]
    assert main(argv) == 0
    direct = run_track(load_track_config(packaged_config("paper_curvature_0009")))
    assert _summary(out) == direct.summary.to_dict()


def test_track_no_plot_writes_no_png(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["track", str(TABLE1), "--out", str(out), "--no-plot"]) == 0
    assert _files(out) == RUN_FILES - {"fig_path.png", "fig_joints_error.png"}
    assert not list(out.glob("*.png"))


# -- reproduce --------------------------------------------------------------------------------


def test_reproduce_writes_the_table_of_direct_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "paper"
    assert main(["reproduce", "--out", str(out)]) == 0
    assert {"reproduction.csv", "reproduction.md", *PAPER_CONFIGS} <= _files(out)
    table = pd.read_csv(out / "reproduction.csv")
    assert set(table["config"]) == set(PAPER_CONFIGS)
    for name in PAPER_CONFIGS:
        assert _files(out / name) == RUN_FILES
        summary = run_track(load_track_config(packaged_config(name))).summary
        assert _summary(out / name) == summary.to_dict()
        rows = table[table["config"] == name].set_index("source")
        ours = rows.loc["curvtrack"]
        assert ours["steps"] == summary.steps
        assert ours["calculations"] == summary.corrections
        assert ours["calculations_mu"] == summary.corrections_mu
        assert ours["calculations_lambda"] == summary.corrections_lambda
        assert ours["max_position_error"] == pytest.approx(summary.max_position_error)
        assert ours["overshoot_pct"] == pytest.approx(summary.overshoot_pct)
        paper = rows.loc["paper"]
        reported = PAPER_FIGURES[name]
        assert paper["steps"] == reported.steps
        assert paper["max_position_error"] == pytest.approx(reported.max_position_error)
        assert paper["overshoot_pct"] == pytest.approx(reported.overshoot_pct)

    markdown = (out / "reproduction.md").read_text(encoding="utf-8")
    assert markdown in capsys.readouterr().out
    table1 = [line for line in markdown.splitlines() if "`paper_table1`" in line]
    assert table1 == ["| Table 1 (`paper_table1`) | paper | 115 | 8 | 2 | 6 | 12.30 | 20.0 |"]
    # Figures the paper does not report are shown as not reported.
    curvature = next(line for line in markdown.splitlines() if "`paper_curvature_0009`" in line)
    assert curvature.split(" | ")[3:6] == [NOT_REPORTED] * 3
    first = run_track(load_track_config(TABLE1)).summary
    our_line = markdown.splitlines()[markdown.splitlines().index(table1[0]) + 1]
    assert our_line == (
        f"|  | curvtrack | {first.steps} | {first.corrections} | {first.corrections_mu} "
        f"| {first.corrections_lambda} | {first.max_position_error:.2f} "
        f"| {first.overshoot_pct:.1f} |"
    )


def test_paper_figures_derived_from_the_reported_ones() -> None:
    # 4.8 % over the 10 mm limit, and 3.8 mm over the 3 mm limit.
    curvature = PAPER_FIGURES["paper_curvature_0009"]
    assert curvature.max_position_error == pytest.approx(10.0 * 1.048)
    position = PAPER_FIGURES["paper_position_3mm"]
    assert position.overshoot_pct == pytest.approx(100.0 * (3.8 - 3.0) / 3.0, abs=0.05)


# -- bad input --------------------------------------------------------------------------------


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "nope.yaml"
    assert main(["track", str(missing), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    _assert_one_line_error(err)
    assert "nope.yaml" in err
    assert not (tmp_path / "o").exists()


def test_malformed_yaml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nmechanism: [1,\n", encoding="utf-8")
    assert main(["track", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    _assert_one_line_error(err)
    assert "bad.yaml" in err


def test_unknown_key(table1_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = yaml.safe_load(table1_copy.read_text(encoding="utf-8"))
    data["tracker"]["position_eror_limit"] = 3.0
    table1_copy.write_text(yaml.safe_dump(data), encoding="utf-8")
    assert main(["track", str(table1_copy), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    _assert_one_line_error(err)
    assert "position_eror_limit" in err


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ("tracker.position_error_limit", "tracker.position_error_limit"),
        ("tracker.position_error_limit=ten", "position_error_limit"),
        ("tracker.position_error_limit=-1", "position_error_limit"),
        ("tracker.no_such_setting=1", "no_such_setting"),
        # An undecodable byte in an argument, as Python passes it: a lone surrogate.
        ("tracker.position_error_limit=\udcff", "not UTF-8 text (it holds the byte 0xff)"),
    ],
)
def test_bad_set(
    override: str, named: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    assert main(["track", str(TABLE1), "--set", override, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    _assert_one_line_error(err)
    assert named in err
    assert not out.exists()


def test_unreachable_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A path starting 2 m out, twice the arm's reach.
    argv = ["track", str(TABLE1), "--set", "path.x_start=2000", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    _assert_one_line_error(err)
    assert "path" in err


def test_initial_pose_off_the_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The message names the pose, where it puts C, how far that is from the path (here
    against a brute-force distance to the cubic) and the limit it breaks."""
    import numpy as np

    argv = ["track", str(TABLE1), "--set", "mechanism.mu0_deg=60", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    _assert_one_line_error(err)
    found = re.fullmatch(
        r"curvtrack: error: mechanism: the initial pose lambda0_deg=-10\.0, mu0_deg=60\.0 puts "
        r"C at \(([\d.]+), ([\d.]+)\) mm, ([\d.]+) mm from the path, more than "
        r"tracker\.position_error_limit=10\.0 mm\n",
        err,
    )
    assert found is not None, err
    cx, cy, distance = (float(g) for g in found.groups())
    lam, mu = math.radians(-10.0), math.radians(60.0)
    assert cx == pytest.approx(500.0 * (math.cos(lam) + math.cos(lam + mu)), abs=1e-3)
    assert cy == pytest.approx(500.0 * (math.sin(lam) + math.sin(lam + mu)), abs=1e-3)
    x = np.linspace(-300.0, 984.81, 2_000_001)
    y = 946.4 - 1e-3 * x + 1e-5 * x**2 - 1e-6 * x**3
    assert distance == pytest.approx(float(np.hypot(x - cx, y - cy).min()), abs=1e-3)
    assert not (tmp_path / "o").exists()


def test_unwritable_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder", encoding="utf-8")
    assert main(["track", str(TABLE1), "--out", str(blocker / "run"), "--no-plot"]) == 2
    err = capsys.readouterr().err
    _assert_one_line_error(err)
    assert str(blocker) in err


def test_keyboard_interrupt(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import curvtrack.config

    def interrupted(config: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(curvtrack.config, "run_track", interrupted)
    assert main(["track", str(TABLE1), "--out", str(tmp_path / "o")]) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines() == ["curvtrack: interrupted"]


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["frobnicate"],
        ["track"],
        ["track", "a.yaml", "--plot=yes"],
        ["reproduce", "--bogus"],
    ],
)
def test_usage_errors_return_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.count("\n") == 1
    assert err.startswith("curvtrack: error: ")


@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_workers_are_bounded_by_the_cpus_this_process_may_use(
    command: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    assert build_parser().parse_args([command, "s.yaml", "--workers", "16"]).workers == 16
    assert main([command, "s.yaml", "--workers", "17"]) == 2
    assert capsys.readouterr().err == (
        "curvtrack: error: argument --workers: must be at most 16 (8 for each of the 2 CPUs "
        f"this process may use), but got 17 (see `curvtrack {command} --help`)\n"
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            [],
            "a command is required: one of track, reproduce, sweep, compare, bench, tune, "
            "autotune (see `curvtrack --help`)",
        ),
        (["--frob"], "unrecognized arguments: --frob (see `curvtrack --help`)"),
        (
            ["track", "a.yaml", "--frob"],
            "unrecognized arguments: --frob (see `curvtrack track --help`)",
        ),
        (
            ["sweep", "s.yaml", "--workers", "0"],
            "argument --workers: must be at least 1, but got 0 (see `curvtrack sweep --help`)",
        ),
        (
            ["track", "a.yaml", "--out", ""],
            "argument --out: must not be empty (see `curvtrack track --help`)",
        ),
        (
            ["reproduce", "--out", " "],
            "argument --out: must not be empty (see `curvtrack reproduce --help`)",
        ),
    ],
)
def test_usage_errors_name_what_is_wrong_in_one_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    assert capsys.readouterr().err == f"curvtrack: error: {message}\n"


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs Linux's /proc")
def test_bench_checks_its_output_file_before_measuring(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A location that cannot be written fails at once, not after the benchmark (which
    is never started: it would fail the test)."""
    from curvtrack import bench

    def measured(quick: bool = False) -> dict[str, object]:
        pytest.fail("the benchmark ran before its output file was checked")

    monkeypatch.setattr(bench, "run_bench", measured)
    (tmp_path / "a_file").write_text("")
    for out, message in [
        (
            tmp_path,
            rf"^curvtrack: error: argument --out: {re.escape(repr(str(tmp_path)))} is a folder; "
            r"name a file \(see `curvtrack bench --help`\)$",
        ),
        (
            tmp_path / "a_file" / "bench.json",
            r"^curvtrack: error: argument --out: '.*/a_file/bench\.json' is inside '.*/a_file', "
            r"a file; name a file",
        ),
        # The probe's temporary file was named, not the file asked for (/proc takes no new
        # file, even from root).
        (
            Path("/proc/curvtrack-bench.json"),
            r"^curvtrack: error: No such file or directory: /proc/curvtrack-bench\.json$",
        ),
    ]:
        assert main(["bench", "--quick", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1
        assert re.search(message, err.strip()), err
    assert list(tmp_path.iterdir()) == [tmp_path / "a_file"]  # no probe file left


@pytest.mark.parametrize("argv", [["--help"], ["track", "--help"], ["reproduce", "--help"]])
def test_help_exits_0(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 0
    assert "usage: curvtrack" in capsys.readouterr().out


def test_track_help_lists_the_options(capsys: pytest.CaptureFixture[str]) -> None:
    main(["track", "--help"])
    text = capsys.readouterr().out
    for option in ("--set", "--out", "--plot", "--no-plot"):
        assert option in text


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"curvtrack {__version__}"


# -- start-up ---------------------------------------------------------------------------------


def _modules_after(code: str) -> set[str]:
    probe = f"{code}\nimport sys\nprint('\\n'.join(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True)
    return set(done.stdout.split())


@pytest.mark.parametrize(
    "code",
    [
        "import curvtrack.cli",
        "from curvtrack.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass",
    ],
)
def test_start_up_imports_neither_pandas_nor_matplotlib(code: str) -> None:
    loaded = _modules_after(code)
    assert "curvtrack.cli" in loaded
    heavy = {m for m in loaded if m.split(".")[0] in {"pandas", "matplotlib", "pydantic"}}
    assert not heavy
    assert "curvtrack.config" not in loaded


@pytest.mark.parametrize(
    ("package", "names", "heavy"),
    [
        ("curvtrack", ["RRArm", "TrackResult", "load_track_config", "track"], "curvtrack.config"),
        ("curvtrack.sweep", ["SweepOutcome", "load_study", "run", "run_study"], "pandas"),
    ],
)
def test_a_packages_names_load_on_first_use_and_help_lists_them(
    package: str, names: list[str], heavy: str
) -> None:
    """``help(curvtrack.sweep)`` listed none of its API: pydoc reads a module's members
    from ``dir()``, which did not know the names loaded on first use. Listing them loads
    nothing; asking for one loads its module; an unknown one is an AttributeError."""
    probe = f"""
import importlib, pydoc, sys
module = importlib.import_module({package!r})
listed = dir(module)
print(all(n in listed for n in {names!r}), {heavy!r} in sys.modules)
text = pydoc.render_doc(module, renderer=pydoc.plaintext)
print(all(n in text for n in {names!r}), callable(getattr(module, {names[-1]!r})))
try:
    module.no_such_name
except AttributeError as exc:
    print(exc)
"""
    done = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True)
    assert done.stdout.splitlines() == [
        "True False",
        "True True",
        f"module {package!r} has no attribute 'no_such_name'",
    ]


def test_console_script_runs() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "curvtrack.cli", "--version"],
        check=False,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0
    assert done.stdout.strip() == f"curvtrack {__version__}"


def test_reproduce_from_python_without_writing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from curvtrack.reproduce import reproduce

    monkeypatch.chdir(tmp_path)
    table = reproduce(plot=False)
    assert not list(tmp_path.iterdir())
    assert list(table["source"]) == ["paper", "curvtrack"] * len(PAPER_CONFIGS)
    assert list(dict.fromkeys(table["config"])) == list(PAPER_CONFIGS)
    assert str(table["steps"].dtype) == "Int64"
    paper = table[table["source"] == "paper"].set_index("config")
    assert pd.isna(paper.loc["paper_curvature_0009", "calculations"])
    assert pd.isna(paper.loc["paper_position_3mm", "calculations_mu"])
    assert paper.loc["paper_position_3mm", "calculations"] == 12


# -- every bad-input case of a track config, through the command ------------------------------

_LINE = {"type": "line", "start": [600.0, 0.0], "end": [0.0, 600.0]}
_ELBOW = {"type": "rr", "l1": 500.0, "l2": 500.0, "elbow": "positive"}


def _case(path: dict[str, object] | None = None, **sections: object) -> dict[str, object]:
    data: dict[str, object] = {"mechanism": dict(_ELBOW), "path": path or dict(_LINE)}
    data.update(sections)
    return data


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", r"empty"),
        ("mechanism: {type: rr, l1: [\n", r"malformed YAML"),
        ({**_case(), "trackr": {}}, r"unknown key 'trackr'; valid keys: .*tracker"),
        (_case(tracker={"theta_gian": 0.5}), r"unknown key 'theta_gian'; valid keys: .*theta_gain"),
        (_case(tracker={"position_error_limit": "ten"}), r"tracker\.position_error_limit"),
        (_case(tracker={"max_steps": 2.5}), r"tracker\.max_steps"),
        (_case(tracker={"position_error_limit": 0}), r"tracker\.position_error_limit.*> 0"),
        (_case(tracker={"curvature_limit": -1.0}), r"tracker\.curvature_limit.*> 0"),
        (_case(tracker={"theta_gain": float("nan")}), r"tracker\.theta_gain"),
        (_case(path={"type": "spiral"}), r"path\.type.*'spiral'.*valid.*circle"),
        (_case(path={"type": "waypoints", "points": [[600.0, 0.0]]}), r"path\.points.*two"),
        (_case(path={"type": "waypoints", "file": "missing.csv"}), r"path\.file.*missing\.csv"),
        (
            _case(
                path={
                    "type": "waypoints",
                    "points": [[700.0, 0.0], [700.0, 1e-300], [700.0, 2e-300], [710.0, 10.0]],
                }
            ),
            r"path\.points: `points` give a spline whose arithmetic overflows",
        ),
        (
            _case(
                path={
                    "type": "circle",
                    "center": [500.0, 0.0],
                    "radius": 0.0,
                    "start_deg": 0,
                    "sweep_deg": 90,
                }
            ),
            r"path\.radius",
        ),
        (
            _case(path={"type": "line", "start": [3000.0, 0.0], "end": [3000.0, 500.0]}),
            r"outside the arm's reach",
        ),
        # An empty name was the config's folder ("is a folder"), a number a pydantic text.
        (
            _case(path={"type": "waypoints", "file": ""}),
            r"^curvtrack: error: path\.file: expected a file name, got ''$",
        ),
        (
            _case(path={"type": "waypoints", "file": 5}),
            r"^curvtrack: error: path\.file: expected a file name \(text\), got 5 \(int\)$",
        ),
        (
            _case(
                mechanism={
                    "type": "rr",
                    "l1": 500.0,
                    "l2": 500.0,
                    "lambda0_deg": 30.0,
                    "mu0_deg": 90.0,
                }
            ),
            r"from the path, more than tracker\.position_error_limit",
        ),
    ],
)
def test_every_bad_input_exits_2_with_one_line(
    content: str | dict[str, object],
    message: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    config = tmp_path / "bad.yaml"
    if isinstance(content, str):
        config.write_text(content, encoding="utf-8")
    else:
        # NaN cannot be written by safe_dump as a YAML float literal of its own; .nan is.
        config.write_text(yaml.safe_dump(content).replace("nan", ".nan"), encoding="utf-8")
    assert main(["track", str(config), "--no-plot", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    _assert_one_line_error(err)
    assert re.search(message, err), err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["track", "sweep", "tune", "autotune", "reproduce"])
@pytest.mark.parametrize("inside", [False, True])
def test_an_output_folder_that_is_a_file_names_the_option(
    command: str, inside: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``File exists: afile`` or ``Not a directory: afile/parts`` named no option."""
    file = tmp_path / "afile"
    file.write_text("")
    out = file / "x" if inside else file
    given = {"track": ["a.yaml"], "sweep": ["s.yaml"], "tune": ["s.yaml"], "autotune": ["p.yaml"]}
    argv = [command, *given.get(command, []), "--out", str(out)]
    assert main(argv) == 2
    what = f"is inside {str(file)!r}, a file" if inside else "is a file"
    assert capsys.readouterr().err == (
        f"curvtrack: error: argument --out: {str(out)!r} {what}; name a folder "
        f"(see `curvtrack {command} --help`)\n"
    )
    assert file.read_text() == ""


@pytest.mark.parametrize("command", ["compare", "bench"])
def test_an_output_file_inside_a_file_names_the_option(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``compare --out afile/x.png`` said ``File exists: afile`` and ``bench --out
    afile/x.json`` ``Not a directory: afile``, naming no option."""
    file = tmp_path / "afile"
    file.write_text("")
    out = file / ("x.png" if command == "compare" else "x.json")
    given = {"compare": ["a.yaml", "b.yaml"], "bench": ["--quick"]}
    assert main([command, *given[command], "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        f"curvtrack: error: argument --out: {str(out)!r} is inside {str(file)!r}, a file; "
        f"name a file (see `curvtrack {command} --help`)\n"
    )
    assert file.read_text() == ""


@pytest.mark.parametrize("command", ["track", "sweep", "reproduce"])
@pytest.mark.parametrize("inside", [False, True])
def test_an_output_folder_that_is_a_dangling_link_names_it(
    command: str, inside: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It said ``File exists: dang``: mkdir does not follow a link to nowhere."""
    link = tmp_path / "dang"
    link.symlink_to(tmp_path / "gone")
    out = link / "x" if inside else link
    given = {"track": ["a.yaml"], "sweep": ["s.yaml"]}
    assert main([command, *given.get(command, []), "--out", str(out)]) == 2
    target = f"a symbolic link to {str(tmp_path / 'gone')!r}, which does not exist"
    what = f"is inside {str(link)!r}, {target}" if inside else f"is {target}"
    assert capsys.readouterr().err == (
        f"curvtrack: error: argument --out: {str(out)!r} {what}; name a folder "
        f"(see `curvtrack {command} --help`)\n"
    )
    assert not (tmp_path / "gone").exists()


def test_the_command_leaves_ctrl_c_at_its_exit_to_the_signals_default(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """After the command's work only the interpreter's exit is left, which joins the
    sweep's threads: Ctrl-C there printed a traceback from inside ``threading``."""

    monkeypatch.setattr(sys, "argv", ["curvtrack", "--version"])
    assert _console_with_ctrl_c_taken() == 0
    assert capsys.readouterr().out == f"curvtrack {__version__}\n"


def _console_with_ctrl_c_taken() -> int:
    """:func:`console`'s status, run with Python's Ctrl-C handler (a suite run in the
    background inherits Ctrl-C ignored), which it leaves at the signal's default."""
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        status = console()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_DFL
    finally:
        signal.signal(signal.SIGINT, previous)
    return status


def test_ctrl_c_again_as_the_command_reports_the_first_is_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A second Ctrl-C that came while :func:`main` said "interrupted", or before Ctrl-C's
    default was back, printed a traceback from :func:`console`."""

    import curvtrack.cli as cli

    def reporting(argv: object = None) -> int:
        print("curvtrack: interrupted", file=sys.stderr)
        raise KeyboardInterrupt  # the second, as the first is reported

    monkeypatch.setattr(cli, "main", reporting)
    assert _console_with_ctrl_c_taken() == 130
    assert capsys.readouterr().err == "curvtrack: interrupted\n"  # said once


@pytest.mark.parametrize("given", [True, False], ids=["--out", "the default folder"])
def test_track_refuses_to_replace_its_own_config_file(
    given: bool,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``track config.yaml --out .`` replaced the user's file, comments and all, with the
    resolved config (and ``track runs/<name>/config.yaml`` its own, by the default
    folder): refused, exit status 2, the file as it was."""
    monkeypatch.chdir(tmp_path)
    folder = tmp_path if given else tmp_path / "runs" / "paper_table1"
    folder.mkdir(parents=True, exist_ok=True)
    mine = folder / "config.yaml"
    text = "# my notes\n" + packaged_config("paper_table1").read_text()
    mine.write_text(text)
    argv = ["track", str(mine), "--no-plot", *(["--out", str(folder)] if given else [])]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("curvtrack: error: --out")
    assert f"holds the config file {str(mine)!r} itself" in err
    assert mine.read_text() == text
    assert sorted(p.name for p in folder.iterdir()) == ["config.yaml"]
