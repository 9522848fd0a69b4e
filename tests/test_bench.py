"""`curvtrack bench --quick` runs and writes its figures as JSON (no time is asserted)."""

from __future__ import annotations

import json
import os
import platform
import sys
from pathlib import Path

import numba
import pytest

from curvtrack.cli import main


def test_bench_quick_writes_every_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["quick"] is True
    assert result["cpu_count"] >= 1
    # The interpreter behind the virtual environment, not the environment's link to it.
    python = result["python"]
    assert python["executable"] == os.path.realpath(sys.executable)
    assert python["version"] == platform.python_version()
    assert python["build"] == sys.version
    assert python["numba"] == numba.__version__
    assert f"python: CPython {python['version']} at {python['executable']} " in printed
    assert set(result["one_run_ms"]) == {"reference", "fast"}
    assert {"paper", "waypoints", "runs"} <= set(result["sweep_runs_per_s"])
    assert len(result["scaling_runs"]["runs_per_s"]) == 3
    rates = result["scaling_runs"]["runs_per_s"]
    # The word follows from the rates (no rate is asserted: the machine's speed varies).
    assert result["scaling_runs"]["shape"] == (
        "flat" if max(rates) <= 1.2 * min(rates) else "not flat"
    )
    scaling = result["scaling_runs"]
    # seconds = fixed + per_run * runs holds at the largest sweep (fixed 0) and the smallest.
    small, large = scaling["runs"][0], scaling["runs"][-1]
    assert scaling["per_run_s"] * large == pytest.approx(scaling["seconds"][-1])
    assert scaling["fixed_s"] + scaling["per_run_s"] * small == pytest.approx(scaling["seconds"][0])
    assert [n / t for n, t in zip(scaling["runs"], scaling["seconds"], strict=True)] == (
        pytest.approx(scaling["runs_per_s"])
    )
    # Every size measured in every round; its figure is the median of its samples.
    import statistics

    assert [len(found) for found in scaling["samples_s"]] == scaling["repeats"]
    assert all(k >= scaling["rounds"] for k in scaling["repeats"])
    assert scaling["seconds"] == [statistics.median(found) for found in scaling["samples_s"]]
    assert result["shell_loop_1000"]["extrapolated"] is True
    assert result["shell_loop_1000"]["ratio"] > 0
    assert len(result["path_length_scaling"]["seconds_per_run"]) == 3
    memory = result["peak_memory_mb"]
    assert {"parent", "parent_one_run", "per_run_kb", "largest_worker", "runs"} <= set(memory)
    assert memory["largest_worker"] == 0  # tracker values only: no worker processes
    machine = result["machine"]
    for when in ("before", "after"):
        assert set(machine[when]) == {"one_process_ms", "two_processes_ms"}
        assert all(ms > 0 for ms in machine[when].values())
    assert len(machine["around_one_run_ms"]) == 2
    assert all(ms > 0 for ms in machine["around_one_run_ms"])


def test_the_lockstep_prototype_runs_and_agrees_with_the_reference(tmp_path: Path) -> None:
    """The measured alternative to compiling (README, Speed): it runs, and on the settings
    it checks it takes the reference's steps and corrections (no time is asserted)."""
    import subprocess

    script = Path(__file__).parents[1] / "benchmarks" / "lockstep.py"
    out = tmp_path / "lockstep.json"
    subprocess.run(
        [sys.executable, str(script), "--quick", "--out", str(out)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    result = json.loads(out.read_text())
    check = result["check"]
    assert check["lockstep_agree_steps"] == check["runs"] == 50
    assert check["lockstep_agree_corrections"] == check["runs"]
    (timing,) = result["timing"]
    assert timing["lockstep"]["agree_with_compiled_steps_and_corrections"] == timing["runs"]
    assert timing["lockstep"]["runs_per_s_best"] > 0
    assert timing["compiled"]["runs_per_s_best"] > 0
