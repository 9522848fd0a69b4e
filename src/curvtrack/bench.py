"""``curvtrack bench``: how fast one run, a sweep and a shell loop of ``track`` are.

Every figure is measured on this machine when the command runs; ``--quick`` measures
smaller samples (for CI) and says where it extrapolates.
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

__all__ = ["run_bench"]


def _median_time(fn: Any, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _shape(values: list[float], tolerance: float = 0.2) -> str:
    lo, hi = min(values), max(values)
    return "flat" if hi <= (1.0 + tolerance) * lo else "not flat"


def _sweep_seconds(base: Path, path_file: Path | None, runs: int, folder: Path) -> float:
    """Seconds of a random sweep, end to end as ``curvtrack sweep`` runs it in its process:
    the study parsed and expanded, the runs on all cores, the parts, ``results.parquet``
    and ``results.csv`` written (the compiled loop is loaded before)."""
    from curvtrack.sweep.engine import run_study
    from curvtrack.sweep.study import study_from_dict

    data: dict[str, Any] = {
        "name": f"bench-{runs}",
        "base": str(base),
        "design": {"type": "random", "samples": runs, "seed": 1},
        "parameters": {
            "tracker.position_error_limit": {"low": 3.0, "high": 15.0},
            "tracker.increment_large_deg": {"low": 1.0, "high": 3.0},
            "tracker.theta_gain": {"low": 0.2, "high": 0.9},
        },
    }
    if path_file is not None:
        data["paths"] = [str(path_file)]
    start = time.perf_counter()
    study = study_from_dict(data, source=folder / "study.yaml")
    out = folder / f"out-{runs}-{path_file is None}"
    outcome = run_study(study, out=out, fresh=True, progress=False)
    assert outcome.computed == runs, "the benchmark sweeps every run"
    return time.perf_counter() - start


def _sweep_rate(base: Path, path_file: Path | None, runs: int, folder: Path) -> float:
    """Runs per second of :func:`_sweep_seconds`."""
    return runs / _sweep_seconds(base, path_file, runs, folder)


_MEMORY_SCRIPT = """
import json, sys
from pathlib import Path
from curvtrack.bench import _peak_rss_kb, _sweep_rate
from curvtrack.sweep import engine
if __name__ == "__main__":
    _sweep_rate(Path(sys.argv[1]), None, int(sys.argv[2]), Path(sys.argv[3]))
    pools = list(engine._POOL.values())  # none when every run took the fast lane
    workers = [p.submit(_peak_rss_kb) for p in pools * 16]
    worker = max((f.result() for f in workers), default=0)
    print(json.dumps([_peak_rss_kb(), worker]))
"""


def _peak_rss_kb() -> int:
    """This process's peak resident memory (kB): Linux's ``VmHWM``, which starts afresh at
    ``exec``; ``ru_maxrss`` elsewhere (on Linux it keeps the peak of the process that
    forked this one, so a benchmark that has run big sweeps would see its own peak)."""
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    import resource

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def _sweep_memory(base: Path, runs: int, folder: Path) -> dict[str, Any]:
    """The peak resident memory of a sweep of ``runs`` in a process of its own, as
    ``curvtrack sweep`` runs it: the parent's and the largest worker's (none when every
    run took the fast lane), and the parent's before the sweep (imports, compiled loop)."""
    script = folder / "memory.py"
    script.write_text(_MEMORY_SCRIPT)
    found = []
    for n in (1, runs):
        done = subprocess.run(
            [sys.executable, str(script), str(base), str(n), str(folder / f"memory-{n}")],
            check=True,
            capture_output=True,
            text=True,
        )
        found.append(json.loads(done.stdout.strip().splitlines()[-1]))
    (start, _), (parent, worker) = found
    return {
        "runs": runs,
        "parent": parent / 1024,
        "parent_one_run": start / 1024,
        "per_run_kb": (parent - start) / runs,
        "largest_worker": worker / 1024,
    }


#: A fixed pure-Python workload, the same on every commit: its time measures the machine,
#: not curvtrack (the machine is shared, and its speed moves by half and more).
_CALIBRATION_ADDITIONS = 200_000
_CALIBRATION = f"""
import statistics, time
def work():
    acc = 0.0
    for k in range({_CALIBRATION_ADDITIONS}):
        acc += k * 0.5
    return acc
times = []
for _ in range(5):
    start = time.perf_counter()
    work()
    times.append(time.perf_counter() - start)
print(1e3 * statistics.median(times))
"""


def _calibration_here_ms() -> float:
    """The calibration workload's time (ms, the median of five) in this process: taken
    just before and after the one-run figures, whose 50 runs last a tenth of a second,
    so that a spell of the machine in that moment shows beside them."""
    namespace: dict[str, Any] = {}
    exec(_CALIBRATION.rsplit("print", 1)[0], namespace)  # the same code, not printed
    return float(1e3 * statistics.median(namespace["times"]))


def _machine_speed() -> dict[str, Any]:
    """The calibration workload's time (ms, the median of five) in one process, and in two
    processes at once (one a core; the slower's), so that a figure measured in a slow
    spell of either core can be told from a slower commit."""

    def start() -> subprocess.Popen[str]:
        command = [sys.executable, "-c", _CALIBRATION]
        return subprocess.Popen(command, stdout=subprocess.PIPE, text=True)

    def read(process: subprocess.Popen[str]) -> float:
        out, _ = process.communicate()
        if process.returncode != 0:
            raise RuntimeError(f"the calibration process failed ({process.returncode=})")
        return float(out.strip())

    alone = read(start())
    pair = [start(), start()]
    return {"one_process_ms": alone, "two_processes_ms": max(read(p) for p in pair)}


def _interpreter() -> dict[str, str]:
    """The interpreter that measured the figures, and the versions of the libraries the
    figures run on: the interpreter's build moves the pure-Python figures as much as a
    slow spell of the machine does (the README's Speed section compares two builds).
    ``executable``: the interpreter behind a virtual environment's link."""
    import numba
    import numpy

    return {
        "implementation": platform.python_implementation(),
        "version": platform.python_version(),
        "build": sys.version,
        "executable": os.path.realpath(sys.executable),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
    }


def _fixed_cost(runs: list[int], seconds: list[float]) -> tuple[float, float]:
    """A sweep's cost as ``fixed + per_run * runs``: ``per_run`` from the largest sweep,
    ``fixed`` what the smallest took beyond its runs at that rate (a fit through three
    noisy points can make the fixed cost negative; this cannot mislead that way as much)."""
    per_run = seconds[-1] / runs[-1]
    return seconds[0] - per_run * runs[0], per_run


def _sine_path(folder: Path) -> Path:
    """The waypoint path of ``configs/paths/sine.yaml``, written where the benchmark runs:
    30 points of y = 500 + 100 sin(2 pi (x - 100) / 600) mm, x from 100 to 700 mm."""
    xs = [100.0 + 600.0 * k / 29 for k in range(30)]
    points = [
        [round(x, 3), round(500.0 + 100.0 * math.sin(2 * math.pi * (x - 100.0) / 600.0), 3)]
        for x in xs
    ]
    file = folder / "sine.yaml"
    file.write_text(json.dumps({"type": "waypoints", "name": "sine", "points": points}))
    return file


def run_bench(quick: bool = False) -> dict[str, Any]:
    """Measure everything; return the figures (see the README's Speed section)."""
    from curvtrack import fast
    from curvtrack.config import build_run, load_track_config, packaged_config
    from curvtrack.mechanisms import RRArm
    from curvtrack.paths import LinePath
    from curvtrack.settings import TrackerSettings
    from curvtrack.tracker import track

    # Only what the installed package carries: the benchmark runs from any folder.
    base = packaged_config("paper_table1")
    setup = build_run(load_track_config(base))
    arm, path, st = setup.mechanism, setup.path, setup.settings
    assert isinstance(arm, RRArm)
    result: dict[str, Any] = {
        "cpu_count": os.cpu_count(),
        "quick": quick,
        "python": _interpreter(),
    }
    machine: dict[str, Any] = {
        "workload": f"a pure-Python loop of {_CALIBRATION_ADDITIONS:,} float additions",
        "before": _machine_speed(),
    }
    result["machine"] = machine

    def reference() -> None:
        track(arm, path, st, setup.lam0, setup.mu0)

    row = fast.settings_row(st, setup.lam0, setup.mu0)
    fast.fast_summaries(arm, path, [row])  # load or compile the kernel
    around = [_calibration_here_ms()]
    result["one_run_ms"] = {
        "reference": 1e3 * _median_time(reference, 50),
        "fast": 1e3 * _median_time(lambda: fast.fast_summaries(arm, path, [row]), 50),
    }
    around.append(_calibration_here_ms())
    machine["around_one_run_ms"] = around

    from curvtrack.sweep.engine import close_pool, start_pool

    sizes = [500, 2000, 5000] if quick else [1000, 10000, 100000]
    # In rounds, each size in turn, so that a slow spell of the machine falls on every
    # size alike, not on the one measured in it; the small sweeps more times a round.
    rounds, per_round = (2, [2, 1, 1]) if quick else (3, [3, 1, 1])
    big = 2000 if quick else 20000
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        _sweep_seconds(base, None, 100, folder)  # the first sweep's imports, not timed
        result["sweep_runs_per_s"] = {
            "runs": big,
            "includes": "parsing and expanding the study, the runs on all cores, the parts "
            "and the tables, in one process with the compiled loop loaded",
            "paper": _sweep_rate(base, None, big, folder),
            "waypoints": _sweep_rate(base, _sine_path(folder), big, folder),
        }
        samples: list[list[float]] = [[] for _ in sizes]
        for _ in range(rounds):
            for n, k, found in zip(sizes, per_round, samples, strict=True):
                found.extend(_sweep_seconds(base, None, n, folder) for _ in range(k))
        seconds = [statistics.median(found) for found in samples]
        rates = [n / t for n, t in zip(sizes, seconds, strict=True)]
        fixed, per_run = _fixed_cost(sizes, seconds)
        result["scaling_runs"] = {
            "runs": sizes,
            "repeats": [len(found) for found in samples],
            "rounds": rounds,
            "seconds": seconds,
            "samples_s": samples,
            "runs_per_s": rates,
            "includes": "the same as the sweep above; the median of the repeats, taken in "
            "rounds of every size",
            "fixed_s": fixed,
            "per_run_s": per_run,
            "shape": _shape(rates),
        }
        # Runs that vary more than tracker values go to worker processes.
        close_pool()
        result["pool_startup_s"] = start_pool()
        close_pool()
        result["peak_memory_mb"] = _sweep_memory(base, sizes[-1], folder)

        processes = 3 if quick else 20
        start = time.perf_counter()
        command = [sys.executable, "-m", "curvtrack", "track", str(base), "--no-plot"]
        for _ in range(processes):
            subprocess.run(
                [*command, "--out", str(folder / "one")], check=True, capture_output=True
            )
        per_process = (time.perf_counter() - start) / processes
        loop = 1000 * per_process
        sweep = statistics.median(_sweep_seconds(base, None, 1000, folder) for _ in range(3))
        result["shell_loop_1000"] = {
            "processes_timed": processes,
            "extrapolated": True,
            "seconds": loop,
            "sweep_seconds": sweep,
            "ratio": loop / sweep,
        }

    per_length = []
    for scale in (1, 4, 16):
        half = 50.0 * scale
        line = LinePath((-half, 300.0), (half, 300.0))
        lam0, mu0 = arm.inverse(*line.start, 1)
        settings = TrackerSettings(increment_large_deg=0.5, increment_small_deg=0.25)
        rows = [fast.settings_row(settings, lam0, mu0)] * 200
        fast.fast_summaries(arm, line, rows[:1])
        per_length.append(
            _median_time(lambda r=rows, p=line: fast.fast_summaries(arm, p, r), 5) / 200
        )
    ratios = [t / per_length[0] for t in per_length]
    machine["after"] = _machine_speed()
    result["path_length_scaling"] = {
        "lengths": [1, 4, 16],
        "seconds_per_run": per_length,
        "relative": ratios,
        "shape": "at most linear" if ratios[-1] <= 16 * 1.2 else "faster than linear",
    }
    return result


def _check_writable(out: Path) -> None:
    """Fail now, not after the minutes the figures take, when ``out`` cannot be written:
    its folder is made and a file is created in it and removed (an OSError otherwise)."""
    if out.is_dir():
        raise IsADirectoryError(21, "Is a directory", str(out))
    for folder in (out.parent, *out.parent.parents):
        if folder.exists():
            if not folder.is_dir():
                raise NotADirectoryError(20, "Not a directory", str(folder))
            break
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with tempfile.NamedTemporaryFile(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp"):
            pass
    except OSError as exc:  # it named the probe's temporary file, not the user's
        raise type(exc)(exc.errno, exc.strerror, str(out)) from None


def format_bench(result: dict[str, Any]) -> str:
    one = result["one_run_ms"]
    sw = result["sweep_runs_per_s"]
    sc = result["scaling_runs"]
    loop = result["shell_loop_1000"]
    pl = result["path_length_scaling"]
    mem = result["peak_memory_mb"]
    py = result["python"]
    lines = [
        f"cpu count: {result['cpu_count']}"
        + ("  (quick mode: smaller samples)" if result["quick"] else ""),
        f"python: {py['implementation']} {py['version']} at {py['executable']} "
        f"(numpy {py['numpy']}, numba {py['numba']})",
        f"one run of the paper's example: reference {one['reference']:.3f} ms, "
        f"fast {one['fast']:.3f} ms (the machine's loop just before and after: "
        + " / ".join(f"{ms:.1f}" for ms in result["machine"]["around_one_run_ms"])
        + " ms)",
        f"sweep of {sw['runs']} random runs, end to end as `curvtrack sweep` runs it: "
        f"paper path {sw['paper']:.0f} runs/s, waypoint path {sw['waypoints']:.0f} runs/s",
        "scaling: "
        + ", ".join(
            f"{n} runs {r:.0f} runs/s" for n, r in zip(sc["runs"], sc["runs_per_s"], strict=True)
        )
        + f" ({sc['shape']}; at the largest sweep's {1e6 * sc['per_run_s']:.1f} us a run, the"
        f" smallest took {1e3 * sc['fixed_s']:.0f} ms more)",
        f"peak memory of the {mem['runs']}-run sweep: {mem['parent']:.0f} MB "
        f"(one run: {mem['parent_one_run']:.0f} MB; {mem['per_run_kb']:.1f} kB a run), "
        + (
            f"largest worker {mem['largest_worker']:.0f} MB"
            if mem["largest_worker"]
            else "no worker processes"
        ),
        f"worker pool start-up (for runs that vary more than tracker values): "
        f"{result['pool_startup_s']:.2f} s",
        f"1000 runs as a shell loop of `curvtrack track`: {loop['seconds']:.0f} s "
        f"(extrapolated from {loop['processes_timed']} processes) against "
        f"{loop['sweep_seconds']:.2f} s "
        f"as a sweep: {loop['ratio']:.0f}x",
        "path length 1x, 4x, 16x: "
        + ", ".join(f"{1e6 * t:.1f} us" for t in pl["seconds_per_run"])
        + f" per run ({pl['shape']})",
        f"machine speed ({result['machine']['workload']}, ms; one process / two at once): "
        + ", ".join(
            f"{when} {result['machine'][when]['one_process_ms']:.1f} / "
            f"{result['machine'][when]['two_processes_ms']:.1f}"
            for when in ("before", "after")
        ),
    ]
    return "\n".join(lines)


def main_bench(quick: bool, out: Path | None) -> int:
    if out is not None:
        _check_writable(out)
    result = run_bench(quick=quick)
    print(format_bench(result))
    if out is not None:
        out.write_text(json.dumps(result, indent=2))
        print(f"written to {out}")
    return 0
