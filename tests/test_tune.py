"""Tuning with Optuna: the tune section, hard constraints, storage, workers, outputs."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from curvtrack.cli import main
from curvtrack.sweep.designs import Range, StudyError
from curvtrack.sweep.study import load_study
from curvtrack.tune import engine as engine_module
from curvtrack.tune import tune
from curvtrack.tune.spec import Aggregate, parse_constraint, parse_tune

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
PAPER_STEPS = 114  # curvtrack's Table 1 run (README)

SPACE = """
parameters:
  tracker.position_error_limit: {{low: 2.0, high: 12.0}}
  tracker.tangential_error_limit_deg: {{low: 1.0, high: 12.0}}
  tracker.increment_large_deg: {{low: 1.0, high: 4.0}}
  tracker.increment_small_deg: {{low: 0.2, high: 1.0}}
  tracker.curvature_limit: {{low: 0.0001, high: 0.01, log: true}}
  tracker.theta_gain: {{low: 0.1, high: 1.0}}
"""


def tuned(
    write_study: Callable[..., Path], tune_section: str, paths: str = "", name: str = "study.yaml"
) -> Path:
    body = "name: t\nbase: {configs}/paper_table1.yaml\n" + paths + SPACE + tune_section
    return write_study(body, name)


# -- the tune section ----------------------------------------------------------------------------


def test_aggregates_by_hand() -> None:
    values = [3.0, 9.0, 6.0]
    assert Aggregate(kind="worst")(values, 1.0) == 9.0
    assert Aggregate(kind="worst")(values, -1.0) == 3.0  # maximised: the smallest is worst
    assert Aggregate(kind="mean")(values, 1.0) == 6.0
    # quantile 0.75 of (3, 6, 9) towards the worse side: position 1.5 -> 7.5
    assert Aggregate(kind="quantile", q=0.75)(values, 1.0) == pytest.approx(7.5)
    assert Aggregate(kind="quantile", q=0.75)(values, -1.0) == pytest.approx(4.5)
    assert math.isnan(Aggregate(kind="mean")([1.0, math.nan], 1.0))


def test_constraints_are_hard_limits() -> None:
    upper = parse_constraint("max_position_error <= 5", "c")
    lower = parse_constraint("coverage >= 0.99", "c")
    assert upper.violation(4.0) == -1.0
    assert upper.holds(5.0)
    assert not upper.holds(5.0001)
    assert not upper.holds(5.0 + 5e-10)  # no tolerance: a bound is a bound
    assert lower.holds(0.99)
    assert not lower.holds(0.99 - 5e-10)
    assert lower.violation(0.98) == pytest.approx(0.01)
    assert lower.violation(math.nan) == math.inf


@pytest.mark.parametrize(
    ("section", "message"),
    [
        ({"objectives": [{"metric": "speed"}]}, r"tune\.objectives\[0\]: unknown metric 'speed'"),
        ({"sampler": {"type": "annealing"}}, r"unknown sampler 'annealing'; valid samplers: tpe"),
        ({"constraints": ["max_position_error < = 5"]}, r"malformed constraint"),
        # It held at equality: `steps < 100` was `steps <= 100`.
        (
            {"constraints": ["steps < 100"]},
            r"^tune\.constraints\[0\]: strict constraint 'steps < 100'; give <= \(a bound is "
            r"met at equality\)$",
        ),
        ({"constraints": ["max_position_error <= five"]}, r"malformed constraint"),
        ({"constraints": ["speed <= 5"]}, r"unknown metric 'speed'"),
        ({"constraints": [5]}, r"a constraint is a string"),
        (
            {"constraints": ["coverage >= 0.99", "steps <= 200", "coverage>=0.990"]},
            r"^tune\.constraints\[2\]: 'coverage>=0\.990' repeats tune\.constraints\[0\] "
            r"\('coverage >= 0\.99'\)$",
        ),
        (
            {"objectives": [{"metric": "steps"}, {"metric": "steps", "direction": "maximize"}]},
            r"^tune\.objectives\[1\]: metric 'steps' is tune\.objectives\[0\]'s already",
        ),
        (
            {
                "objectives": [{"metric": "steps"}, {"metric": "max_position_error"}],
                "sampler": {"type": "cmaes"},
            },
            r"cmaes optimises a single objective, but 2 objectives are given",
        ),
        ({"aggregate": "median"}, r"tune\.aggregate: must be worst, mean or quantile:Q"),
        ({"aggregate": "quantile:1.5"}, r"the quantile must be in \[0, 1\]"),
        ({"trials": 0}, r"tune\.trials: must be a whole number >= 1"),
        (
            {"sampler": {"type": "tpe", "seed": -1}},
            r"tune\.sampler\.seed: `0 <= seed <= 2\*\*32 - 1` must hold, but got seed=-1$",
        ),
        ({"sampler": {"type": "random", "seed": 2**32}}, r"but got seed=4294967296$"),
        ({"sampler": {"type": "tpe", "seed": 1.5}}, r"tune\.sampler\.seed: must be an integer"),
        ({"budget": 3}, r"tune: unknown key 'budget'; valid keys: objectives"),
        ({"batch": 0}, r"^tune\.batch: must be a whole number >= 1, but got 0$"),
        ({"batch": True}, r"^tune\.batch: must be a whole number >= 1, but got True$"),
        ({"trials": True}, r"^tune\.trials: must be a whole number >= 1, but got True$"),
        ({"trials": 2.5}, r"^tune\.trials: must be a whole number >= 1, but got 2\.5$"),
        ({"trials": "10"}, r"^tune\.trials: must be a whole number >= 1, but got '10'$"),
        # Read as q = 0.5, the rest dropped.
        (
            {"aggregate": "quantile:0.5:1"},
            r"^tune\.aggregate: the quantile must be in \[0, 1\], but got 'quantile:0\.5:1'$",
        ),
        (
            {"objectives": [{"metric": "steps", "direction": "down"}]},
            r"must be minimize or maximize",
        ),
    ],
)
def test_bad_tune_sections(section: dict[str, object], message: str) -> None:
    with pytest.raises(StudyError, match=message) as info:
        parse_tune(section)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("tune_section", "message"),
    [
        ("tune: {{objectives: [{{metric: speed}}]}}\n", "unknown metric 'speed'"),
        ("tune: {{sampler: {{type: annealing}}}}\n", "unknown sampler 'annealing'"),
        ("tune: {{constraints: ['max_position_error =< 5']}}\n", "malformed constraint"),
        (
            "tune:\n  objectives: [{{metric: steps}}, {{metric: coverage, direction: maximize}}]\n"
            "  sampler: {{type: cmaes}}\n",
            "cmaes optimises a single objective",
        ),
    ],
)
def test_bad_tune_sections_exit_2(
    tune_section: str,
    message: str,
    write_study: Callable[..., Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    study = tuned(write_study, tune_section)
    assert main(["tune", str(study), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("curvtrack: error: ")
    assert message in err


def test_gp_without_torch_is_a_clear_error(
    write_study: Callable[..., Path], tmp_path: Path
) -> None:
    pytest.importorskip("optuna")
    if __import__("importlib").util.find_spec("torch") is not None:
        pytest.skip("PyTorch is installed here: the gp sampler works")
    study = tuned(write_study, "tune: {{sampler: {{type: gp}}, trials: 2}}\n")
    with pytest.raises(StudyError, match=r"gp needs PyTorch.*curvtrack\[gp\]"):
        tune(study, out=tmp_path / "o", plot=False)


# -- tuning on the paper's path ----------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_tuning(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    folder = tmp_path_factory.mktemp("paper")
    study = folder / "study.yaml"
    study.write_text(
        ("name: paper10\nbase: {configs}/paper_table1.yaml\n" + SPACE).format(configs=CONFIGS)
        + "tune:\n  constraints: ['max_position_error <= 10', 'coverage >= 0.99']\n"
        "  sampler: {type: tpe, seed: 3}\n  trials: 48\n"
    )
    return folder / "out", tune(study, out=folder / "out")


def test_tuned_setting_beats_table1_within_the_limit(paper_tuning: tuple[Path, object]) -> None:
    _, outcome = paper_tuning
    assert outcome.chosen is not None
    rows = outcome.trials[outcome.trials["trial"] == outcome.chosen]
    assert len(rows) == 1
    row = rows.iloc[0]
    assert row["max_position_error"] <= 10.0
    assert row["coverage"] >= 0.99
    assert row["steps"] < PAPER_STEPS
    # The chosen setting is the feasible one with the fewest steps.
    feasible = outcome.per_trial[outcome.per_trial["feasible"]]
    assert row["steps"] == feasible["steps"].min()
    # Feasible is both constraints holding, recomputed from the metrics; and no trial of
    # fewer steps is feasible, however few steps it takes.
    trials = outcome.per_trial
    holds = (trials["max_position_error"] <= 10.0) & (trials["coverage"] >= 0.99)
    assert trials["feasible"].astype(bool).tolist() == holds.tolist()
    assert not trials[trials["steps"] < row["steps"]]["feasible"].astype(bool).any()


def test_track_best_yaml_gives_the_reported_metrics(
    paper_tuning: tuple[Path, object], tmp_path: Path
) -> None:
    out, outcome = paper_tuning
    assert main(["track", str(out / "best.yaml"), "--no-plot", "--out", str(tmp_path / "b")]) == 0
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    row = outcome.trials[outcome.trials["trial"] == outcome.chosen].iloc[0]
    for metric in (
        "steps",
        "corrections",
        "switches",
        "max_position_error",
        "coverage",
        "termination",
    ):
        assert summary[metric] == row[metric], metric


def test_a_trials_rows_are_a_sweeps_rows_of_the_same_settings(
    paper_tuning: tuple[Path, object], tmp_path: Path
) -> None:
    """``trials.csv`` is "a results table like a sweep's": after the trial's number, path,
    parameters and run id, a sweep's columns in a sweep's order (``engine`` and the path's
    lengths were left out), and for the same settings the same values but the wall time."""
    from curvtrack.sweep.engine import run_study
    from curvtrack.sweep.study import study_from_dict

    out, _ = paper_tuning
    trials = pd.read_parquet(out / "trials.parquet").head(3)
    names = [c for c in trials.columns if c.startswith("tracker.")]
    runs = [{n: float(row[n]) for n in names} for _, row in trials.iterrows()]
    data = {"name": "same", "base": str(CONFIGS / "paper_table1.yaml")}
    data["design"] = {"type": "list", "runs": runs}
    swept = run_study(study_from_dict(data, source=tmp_path / "s.yaml"), out=tmp_path / "s")
    sweep = swept.table
    csv = pd.read_csv(out / "trials.csv")
    assert list(sweep.columns[: 2 + len(names)]) == ["run_id", "path", *names]
    rest = list(sweep.columns[2 + len(names) :])
    assert list(csv.columns) == ["trial", "path", *names, "run_id", *rest]
    mine = trials.drop(columns=["trial", "wall_time_s"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(
        mine[list(sweep.columns.drop("wall_time_s"))],
        sweep.drop(columns="wall_time_s"),
        check_dtype=False,
    )


def test_outputs_are_written(paper_tuning: tuple[Path, object]) -> None:
    out, outcome = paper_tuning
    trials = pd.read_csv(out / "trials.csv")
    assert len(trials) == 48  # one row per trial and path
    assert sorted(trials["trial"]) == list(range(48))
    for name in (
        "fig_tune_history.png",
        "fig_tune_pareto.png",
        "fig_tune_importances.png",
        "fig_tune_overlay.png",
    ):
        assert (out / name).read_bytes().startswith(b"\x89PNG"), name
    summary = json.loads((out / "tune_summary.json").read_text())
    assert summary["chosen_trial"] == outcome.chosen


# -- a path of our choice: the closed circle, 5 mm ---------------------------------------------


def test_circle_with_5mm_meets_the_limit_where_the_paper_settings_do_not(
    write_study: Callable[..., Path], tmp_path: Path
) -> None:
    from curvtrack.tune.engine import Tuner

    study = tuned(
        write_study,
        "tune:\n  constraints: ['max_position_error <= 5', 'coverage >= 0.99']\n"
        "  sampler: {{type: tpe, seed: 1}}\n  trials: 40\n",
        paths="paths: [{configs}/paths/circle.yaml]\n",
    )
    outcome = tune(study, out=tmp_path / "o", plot=False)
    ((_, paper, _),) = Tuner(load_study(study), out=tmp_path / "o").base_summaries
    assert paper.max_position_error > 5.0  # the paper's settings miss the limit here
    row = outcome.trials[outcome.trials["trial"] == outcome.chosen].iloc[0]
    assert row["max_position_error"] <= 5.0
    assert row["coverage"] >= 0.99


# -- storage, workers, resume, determinism ------------------------------------------------------


def test_serial_runs_with_a_seed_are_reproducible(
    write_study: Callable[..., Path], tmp_path: Path
) -> None:
    study = tuned(write_study, "tune: {{sampler: {{type: tpe, seed: 7}}, trials: 20, batch: 4}}\n")
    a = tune(study, out=tmp_path / "a", plot=False)
    b = tune(study, out=tmp_path / "b", plot=False)
    pd.testing.assert_frame_equal(a.per_trial, b.per_trial)
    assert a.chosen == b.chosen


def test_resume_continues_the_same_study(write_study: Callable[..., Path], tmp_path: Path) -> None:
    study = tuned(write_study, "tune: {{sampler: {{type: tpe, seed: 2}}, trials: 10}}\n")
    first = tune(study, out=tmp_path / "o", plot=False)
    second = tune(study, out=tmp_path / "o", trials=6, plot=False)
    assert sorted(first.per_trial["trial"]) == list(range(10))
    assert sorted(second.per_trial["trial"]) == list(range(16))
    pd.testing.assert_frame_equal(
        second.per_trial[second.per_trial["trial"] < 10].reset_index(drop=True),
        first.per_trial.reset_index(drop=True),
    )


class _Killed(BaseException):
    """The process killed at this point: nothing after it runs."""


@pytest.mark.parametrize("between", ["store", "tell"])
def test_a_tuning_killed_while_it_records_a_batch_resumes_with_every_told_trial_stored(
    write_study: Callable[..., Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    between: str,
) -> None:
    """Killed after telling a batch, before storing its rows, the trials were complete in
    the journal and missing from ``trials.parquet`` (a kill found 327 against 326). Now
    the rows go first; a kill before the tells leaves rows of trials not told, which the
    tables leave out: each trial told has its row on every path, and no other trial has."""
    import optuna

    from curvtrack.sweep.store import ResultsStore

    study = tuned(
        write_study,
        "tune: {{sampler: {{type: random, seed: 1}}, trials: 8, batch: 4}}\n",
        paths="paths: [{configs}/paths/paper.yaml, {configs}/paths/sine.yaml]\n",
    )
    calls = {"store": 0, "tell": 0}
    real = {"store": ResultsStore.append, "tell": optuna.Study.tell}

    def counted(name: str) -> Callable[..., object]:
        def call(self: object, *args: object, **kwargs: object) -> object:
            # Not the sampler's rehearsal in memory, nor another store.
            calls[name] += getattr(self, "study_name", "t") == "t"
            # The second batch's rows, or its first tell (four trials a batch).
            if name == between and calls[name] == (2 if name == "store" else 5):
                raise _Killed
            return real[name](self, *args, **kwargs)

        return call

    monkeypatch.setattr(ResultsStore, "append", counted("store"))
    monkeypatch.setattr(optuna.Study, "tell", counted("tell"))
    with pytest.raises(_Killed):
        tune(study, out=tmp_path / "o", plot=False)
    monkeypatch.undo()
    outcome = tune(study, out=tmp_path / "o", trials=4, plot=False)
    told = set(outcome.per_trial["trial"])
    assert len(told) == 8  # the first batch, and the four of the resumption
    rows = outcome.trials.groupby("trial")["path"].apply(sorted)
    assert set(rows.index) == told
    assert all(paths == ["paper", "sine"] for paths in rows)
    stored = pd.read_parquet(tmp_path / "o" / "trials.parquet")
    assert set(stored["trial"]) == told


def test_a_repeated_setting_is_not_run_twice(
    write_study: Callable[..., Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    study = write_study(
        "name: t\nbase: {configs}/paper_table1.yaml\nparameters:\n"
        "  tracker.position_error_limit: [5, 10]\n  tracker.theta_gain: [0.3, 0.5]\n"
        "tune: {{sampler: {{type: random, seed: 0}}, trials: 16}}\n"
    )
    seen: list[str] = []
    real = engine_module.run_batch

    def counting(batch):  # records every run actually computed
        seen.extend(run_id for run_id, _ in batch)
        return real(batch)

    monkeypatch.setattr(engine_module, "run_batch", counting)
    outcome = tune(study, out=tmp_path / "o", plot=False)
    assert len(outcome.per_trial) == 16
    assert len(seen) == len(set(seen)) <= 4
    # Resuming runs nothing already stored.
    seen.clear()
    tune(study, out=tmp_path / "o", trials=8, plot=False)
    assert seen == []


def test_two_workers_share_one_journal(write_study: Callable[..., Path], tmp_path: Path) -> None:
    """Real processes, one journal file: exactly the trials asked for, none lost, and a
    clean exit."""
    study = tuned(write_study, "tune: {{sampler: {{type: tpe, seed: 4}}, trials: 30, batch: 3}}\n")
    out = tmp_path / "o"
    journal = tmp_path / "shared.journal"
    args = [
        "tune",
        str(study),
        "--out",
        str(out),
        "--workers",
        "2",
        "--storage",
        str(journal),
    ]
    proc = subprocess.run(
        [sys.executable, "-m", "curvtrack", *args], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    # Nothing on stderr: the pool's semaphores were once reported leaked at exit (seen
    # most when the figures are drawn after the pool is left).
    assert proc.stderr == ""
    assert re.search(r"study t: 30 trials \(30 new\)", proc.stdout)
    outcome = tune(study, out=out, storage=str(journal), trials=2, plot=False)
    numbers = sorted(outcome.per_trial["trial"])
    assert numbers == list(range(32))
    assert set(outcome.per_trial["state"]) <= {"complete", "fail"}
    trials = pd.read_csv(out / "trials.csv")
    assert sorted(trials["trial"]) == list(range(32))


# -- several objectives, and no feasible setting -----------------------------------------------


def test_multi_objective_writes_the_pareto_set(
    write_study: Callable[..., Path], tmp_path: Path
) -> None:
    study = tuned(
        write_study,
        "tune:\n  objectives: [{{metric: steps}}, {{metric: max_position_error}}]\n"
        "  constraints: ['coverage >= 0.99']\n  sampler: {{type: nsga2, seed: 1}}\n  trials: 30\n",
    )
    outcome = tune(study, out=tmp_path / "o")
    pareto = pd.read_csv(tmp_path / "o" / "pareto.csv")
    assert len(pareto) >= 1
    feasible = outcome.per_trial[outcome.per_trial["feasible"]]
    for _, p in pareto.iterrows():  # nothing feasible dominates a Pareto member
        better = (feasible["steps"] <= p["steps"]) & (
            feasible["max_position_error"] <= p["max_position_error"]
        )
        strictly = (feasible["steps"] < p["steps"]) | (
            feasible["max_position_error"] < p["max_position_error"]
        )
        assert not (better & strictly).any()
    assert outcome.chosen in set(pareto["trial"])


def test_a_single_objective_tuning_leaves_no_pareto_set_of_an_earlier_one(
    write_study: Callable[..., Path], tmp_path: Path
) -> None:
    out = tmp_path / "o"
    two = "tune:\n  objectives: [{{metric: steps}}, {{metric: max_position_error}}]\n  trials: 4\n"
    tune(tuned(write_study, two, name="two.yaml"), out=out, plot=False)
    assert (out / "pareto.csv").is_file()
    one = "tune:\n  objectives: [{{metric: steps}}]\n  trials: 4\n"
    outcome = tune(
        tuned(write_study, one, name="one.yaml"),
        out=out,
        storage=str(tmp_path / "other.journal"),
        plot=False,
    )
    assert outcome.pareto is None
    assert not (out / "pareto.csv").exists()
    assert sorted(p.name for p in out.iterdir() if p.suffix == ".csv") == ["trials.csv"]


def test_no_feasible_setting_is_said_plainly(
    write_study: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study = tuned(
        write_study, "tune: {{constraints: ['max_position_error <= 0.001'], trials: 6}}\n"
    )
    assert main(["tune", str(study), "--out", str(tmp_path / "o"), "--no-plot"]) == 0
    printed = capsys.readouterr().out
    assert "no feasible setting was found: no trial met every constraint on every path" in printed
    assert not (tmp_path / "o" / "best.yaml").exists()


def test_a_tuning_whose_every_trial_failed_says_so_not_the_constraints(
    write_study: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With no constraint at all it said no trial met every constraint."""
    study = write_study(
        "name: f\nbase: {configs}/paper_table1.yaml\n"
        "parameters: {{tracker.increment_small_deg: [5.0], tracker.theta_gain: {{low: 0.2, "
        "high: 0.9}}}}\ntune: {{trials: 3, sampler: {{type: random, seed: 1}}}}\n"
    )
    assert main(["tune", str(study), "--out", str(tmp_path / "o"), "--no-plot"]) == 0
    assert (
        "no feasible setting was found: every trial failed (3 of 3 with paper: "
        "tracker.increment_small_deg: `increment_small_deg <= increment_large_deg` must hold"
    ) in capsys.readouterr().out


def test_autotune_a_path_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "auto"
    args = ["autotune", str(CONFIGS / "paths" / "sine.yaml"), "--max-error", "5", "--trials", "24"]
    assert main([*args, "--out", str(out), "--no-plot"]) == 0
    printed = capsys.readouterr().out
    assert "constraints: max_position_error <= 5, coverage >= 0.99" in printed
    best = yaml.safe_load((out / "best.yaml").read_text())
    assert best["mechanism"]["l1"] == 500.0  # the paper's arm
    assert best["path"]["name"] == "sine"
    assert main(["track", str(out / "best.yaml"), "--no-plot", "--out", str(tmp_path / "t")]) == 0
    summary = json.loads((tmp_path / "t" / "summary.json").read_text())
    assert summary["max_position_error"] <= 5.0


@pytest.mark.parametrize(
    ("max_error", "text"), [(10.0, "10"), (1234567.89, "1234567.89"), (0.1, "0.1")]
)
def test_autotunes_bound_is_the_number_given(max_error: float, text: str) -> None:
    """The constraint holds the bound's digits (``:g`` made 1234567.89 into 1.23457e+06)."""
    from curvtrack.tune.autotune import autotune_study

    study = autotune_study(CONFIGS / "paths" / "sine.yaml", max_error=max_error)
    assert study.tune is not None
    assert study.tune["constraints"][0] == f"max_position_error <= {text}"


@pytest.mark.parametrize("max_error", [10.0, 7e8, 1e9])
def test_autotunes_ranges_hold_valid_settings_only(max_error: float) -> None:
    """The position error limit's range is scaled by --max-error, up to the settings' own
    bound (1e9 mm): a trial at its high end would otherwise fail as an invalid setting."""
    from curvtrack.settings import TrackerSettings
    from curvtrack.tune.autotune import autotune_study

    study = autotune_study(CONFIGS / "paths" / "sine.yaml", max_error=max_error)
    for parameter in study.parameters:
        assert isinstance(parameter, Range)
        key = parameter.name.removeprefix("tracker.")
        for value in (parameter.low, parameter.high):
            TrackerSettings(**{key: value, "increment_large_deg": 180.0})
    limit = next(p for p in study.parameters if p.name == "tracker.position_error_limit")
    assert isinstance(limit, Range)
    assert limit.high == min(1.5 * max_error, 1e9)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["autotune", "{configs}/paths/sine.yaml", "--max-error", "-1"],
            "must be a positive finite number",
        ),
        (["autotune", "{configs}/nope.yaml", "--max-error", "5"], "no such file"),
        # The ranges scaled by it overflowed, and a parameter was blamed.
        (
            ["autotune", "{configs}/paths/sine.yaml", "--max-error", "1.7e308"],
            "--max-error: `0 < max_error <= 1e9` must hold (mm), but got 1.7e+308",
        ),
        (
            ["autotune", "{configs}/paths/sine.yaml", "--max-error", "5", "--seed", "-1"],
            "--seed: `0 <= seed <= 2**32 - 1` must hold, but got seed=-1",
        ),
        (
            ["tune", "{configs}/paper_table1.yaml"],
            "paper_table1.yaml: this is a track config, not a study file: a study names one as "
            "its `base`",
        ),
        (
            ["autotune", "{studies}/limits_grid.yaml", "--max-error", "5"],
            "limits_grid.yaml: this is a study file; autotune takes a track config or a path "
            "config (tune a study with `curvtrack tune`)",
        ),
        # Every trial would fail on a path out of the arm's reach: said before any trial.
        (
            ["autotune", "{tmp}/far.yaml", "--max-error", "5", "--out", "{tmp}/o"],
            "far.yaml: the path starts at (3100, 3000) mm, 4313.93 mm from the base, "
            "outside the arm's reach [0, 1000] mm from the base",
        ),
        # In the terms of the file given, not of the study made of it (paths[0]: ...).
        (
            ["autotune", "{tmp}/bad_radius.yaml", "--max-error", "5", "--out", "{tmp}/o"],
            "bad_radius.yaml: radius: `radius > 0` must hold, but got radius=-1.0",
        ),
        # The file named once, not twice (as given, and by the study as an absolute path).
        (
            ["autotune", "{tmp}/list.yaml", "--max-error", "5", "--out", "{tmp}/o"],
            "error: {tmp}/list.yaml: the top level must be a mapping of path keys (type, ...), "
            "got [1, 2] (list)",
        ),
    ],
)
def test_bad_tune_commands_exit_2(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "far.yaml").write_text(
        "type: circle\nname: far\ncenter: [3000.0, 3000.0]\nradius: 100.0\n"
        "start_deg: 0.0\nsweep_deg: 90.0\n"
    )
    (tmp_path / "bad_radius.yaml").write_text(
        "type: circle\nname: bad\ncenter: [300.0, 300.0]\nradius: -1.0\n"
        "start_deg: 0.0\nsweep_deg: 90.0\n"
    )
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    argv = [a.format(configs=CONFIGS, studies=REPO / "studies", tmp=tmp_path) for a in args]
    assert main(argv) == 2
    assert not (tmp_path / "o").exists()  # no trial ran
    err = capsys.readouterr().err
    assert message.format(tmp=tmp_path) in err.splitlines()[-1]


@pytest.mark.parametrize(
    ("sampler", "message"),
    [
        # Optuna would take these and fail at the first trial's ask, a trial left running.
        (
            {"type": "tpe", "n_startup_trials": "ten"},
            r"^tune\.sampler\.n_startup_trials: must be int for tpe, but got 'ten'$",
        ),
        ({"type": "nsga2", "population_size": 40.5}, r"population_size: must be int for nsga2"),
        ({"type": "qmc", "scramble": "yes"}, r"tune\.sampler\.scramble: must be bool for qmc"),
        ({"type": "cmaes", "n_startup_trials": True}, r"n_startup_trials: must be int for cmaes"),
        # Optuna took these, and CMA-ES proposed one setting over and over.
        (
            {"type": "cmaes", "sigma0": -1},
            r"^tune\.sampler\.sigma0: must be > 0 for cmaes, but got -1$",
        ),
        ({"type": "cmaes", "sigma0": 0.0}, r"^tune\.sampler\.sigma0: must be > 0 for cmaes"),
        (
            {"type": "tpe", "n_start": 5},
            r"^tune\.sampler: unknown option 'n_start' for tpe; valid options: .*n_startup_trials",
        ),
        # Optuna's own checks of the values (ValueError), in one line.
        (
            {"type": "nsga2", "population_size": 1},
            r"^tune\.sampler: bad option for nsga2: .*population_size.* greater than or equal to 2",
        ),
        ({"type": "qmc", "qmc_type": "nope"}, r"^tune\.sampler: bad option for qmc: "),
    ],
)
def test_bad_sampler_options_are_one_line_errors_before_any_trial(
    sampler: dict[str, object], message: str
) -> None:
    from curvtrack.tune.samplers import make_sampler

    spec = parse_tune({"sampler": sampler}).sampler
    with pytest.raises(StudyError, match=message) as info:
        make_sampler(spec)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("sampler", "message"),
    [
        # Optuna checks these only in its model, after the startup trials: in the tuning,
        # a traceback with the trial being asked left running in the storage.
        (
            "{{type: tpe, gamma: 5, n_startup_trials: 2}}",
            r"^tune\.sampler: tpe with the options \{'gamma': 5, 'n_startup_trials': 2\} fails "
            r"on trial 3 of a rehearsal in memory, before any run: TypeError: 'int' object is "
            r"not callable$",
        ),
        (
            "{{type: tpe, n_ei_candidates: -3, n_startup_trials: 2}}",
            r"on trial 3 of a rehearsal .*: ValueError: negative dimensions are not allowed$",
        ),
        ("{{type: cmaes, x0: 5}}", r"^tune\.sampler: cmaes with the options \{'x0': 5\} fails"),
        ("{{type: cmaes, popsize: 0}}", r": AssertionError: popsize must be non-zero positive"),
    ],
)
def test_options_a_sampler_fails_on_later_are_found_before_any_trial(
    sampler: str, message: str, write_study: Callable[..., Path], tmp_path: Path
) -> None:
    study = tuned(write_study, f"tune: {{{{sampler: {sampler}, trials: 4, batch: 2}}}}\n")
    with pytest.raises(StudyError, match=message) as info:
        tune(study, out=tmp_path / "o", plot=False)
    assert "\n" not in str(info.value)
    assert not (tmp_path / "o").exists()  # no storage made, no trial left running


def test_sampler_defaults_and_options_reach_optuna() -> None:
    from curvtrack.tune.samplers import make_sampler

    tpe = make_sampler(parse_tune({"sampler": {"type": "tpe", "n_startup_trials": 3}}).sampler)
    assert tpe._n_startup_trials == 3
    assert tpe._multivariate is True  # curvtrack's default for tpe
    own = make_sampler(parse_tune({"sampler": {"type": "tpe", "multivariate": False}}).sampler)
    assert own._multivariate is False


@pytest.mark.parametrize(
    ("kind", "name"),
    [
        ("tpe", "TPESampler"),
        ("nsga2", "NSGAIISampler"),
        ("cmaes", "CmaEsSampler"),
        ("random", "RandomSampler"),
        ("qmc", "QMCSampler"),
    ],
)
def test_each_sampler_type_is_its_optuna_class_and_seeded(kind: str, name: str) -> None:
    """A sampler of another class would run too: the class is asserted, and the seed is
    shown to reach it (two samplers of one seed propose alike, of two seeds not)."""
    import optuna

    from curvtrack.tune.samplers import make_sampler

    def proposals(seed: int) -> list[float]:
        sampler = make_sampler(parse_tune({"sampler": {"type": kind, "seed": seed}}).sampler)
        assert type(sampler) is getattr(optuna.samplers, name)
        study = optuna.create_study(sampler=sampler)
        for _ in range(3):
            trial = study.ask()
            study.tell(trial, trial.suggest_float("x", 0.0, 1.0))
        return [t.params["x"] for t in study.trials]

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Optuna's experimental-feature notes
        assert proposals(1) == proposals(1) != proposals(2)


def test_qmc_is_scrambled_by_default() -> None:
    from curvtrack.tune.samplers import make_sampler

    qmc = make_sampler(parse_tune({"sampler": {"type": "qmc", "seed": 2}}).sampler)
    assert qmc._scramble is True  # unscrambled, every seed gives the same points
    own = make_sampler(parse_tune({"sampler": {"type": "qmc", "scramble": False}}).sampler)
    assert own._scramble is False


@pytest.mark.parametrize(
    ("storage", "message"),
    [
        ("foo://bar", r"cannot open 'foo://bar' as an Optuna storage: "),
        ("sqlite:////no/such/folder/x.db", r"unable to open database file"),
    ],
)
def test_a_storage_that_cannot_be_opened_is_a_one_line_error(
    storage: str,
    message: str,
    write_study: Callable[..., Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    study = tuned(write_study, "tune: {{trials: 2}}\n")
    args = ["tune", str(study), "--out", str(tmp_path / "o"), "--no-plot"]
    assert main([*args, "--storage", storage]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("curvtrack: error: --storage: cannot open ")
    assert re.search(message, err)


@pytest.mark.parametrize(
    ("record", "problem"),
    [
        ('{"op_code": 99}', "AssertionError"),
        ("[1, 2]", "TypeError"),
        ('{"op_code": 4, "worker_id": "x"}', "KeyError: 'study_id'"),
    ],
)
def test_a_journal_record_optuna_cannot_replay_is_a_one_line_error(
    record: str,
    problem: str,
    write_study: Callable[..., Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Records that are JSON but no journal operation: Optuna failed on them with a
    traceback (an assertion, an index of a list, a missing key)."""
    study = tuned(write_study, "tune: {{trials: 2}}\n")
    args = ["tune", str(study), "--out", str(tmp_path / "o"), "--no-plot"]
    assert main(args) == 0
    journal = tmp_path / "o" / "optuna.journal"
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text("".join([*lines[:2], record + "\n", *lines[2:]]))
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(
        f"curvtrack: error: --storage: cannot open {str(journal)!r} as an Optuna storage: "
        "a record it cannot replay ("
    )
    assert problem in err


def test_a_journal_cut_off_in_its_last_record_is_refused_before_it_is_written_to(
    write_study: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A process stopped mid-write: Optuna wrote its next record onto the cut-off one, and
    the journal was unreadable from then on. Refused untouched, it resumes once the cut-off
    record is deleted, with every trial before it."""
    study = tuned(write_study, "tune: {{trials: 3, batch: 1}}\n")
    args = ["tune", str(study), "--out", str(tmp_path / "o"), "--no-plot"]
    assert main(args) == 0
    journal = tmp_path / "o" / "optuna.journal"
    whole = journal.read_bytes()
    journal.write_bytes(whole[:-40])
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err == (
        f"curvtrack: error: --storage: the last record of {str(journal)!r} is cut off (a "
        "process stopped while writing it); when no process is tuning with it, delete what "
        "follows its last line break, and the trials before it are kept\n"
    )
    assert journal.read_bytes() == whole[:-40]  # not written to
    cut = whole[:-40]
    journal.write_bytes(cut[: cut.rindex(b"\n") + 1])
    assert main([*args, "--trials", "1"]) == 0
    trials = pd.read_csv(tmp_path / "o" / "trials.csv")
    assert trials["trial"].nunique() >= 3


@pytest.mark.parametrize(
    "text",
    [b"hello\n", b"a: 1", b"# notes\nmore\n", b'{"op": 0}\n{"op_code": 0}\n'],
    ids=["a-line", "no-line-break", "two-lines", "json-but-no-record"],
)
def test_a_storage_file_that_is_no_journal_is_refused_untouched(
    text: bytes,
    write_study: Callable[..., Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Optuna appended its study's record to such a file, then failed to read it."""
    study = tuned(write_study, "tune: {{trials: 1}}\n")
    notes = tmp_path / "notes.txt"
    notes.write_bytes(text)
    argv = ["tune", str(study), "--out", str(tmp_path / "o"), "--storage", str(notes)]
    assert main([*argv, "--no-plot"]) == 2
    assert capsys.readouterr().err == (
        f"curvtrack: error: --storage: {str(notes)!r} is not an Optuna journal (its first "
        "line is no journal record); name a journal, or a file that does not exist yet\n"
    )
    assert notes.read_bytes() == text


def test_a_storage_inside_a_file_names_the_option(
    write_study: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It said ``File exists: afile``."""
    (tmp_path / "afile").write_text("")
    study = tuned(write_study, "tune: {{trials: 1}}\n")
    journal = tmp_path / "afile" / "j.journal"
    argv = [
        "tune",
        str(study),
        "--out",
        str(tmp_path / "o"),
        "--no-plot",
        "--storage",
        str(journal),
    ]
    assert main(argv) == 2
    assert capsys.readouterr().err == (
        f"curvtrack: error: --storage: {str(journal)!r} is inside {str(tmp_path / 'afile')!r}, "
        "a file; name a journal file in a folder\n"
    )


@pytest.mark.parametrize(("storage", "what"), [("", "no name"), ("{tmp}", "a folder")])
def test_a_storage_that_is_no_file_name_is_refused(
    write_study: Callable[..., Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    storage: str,
    what: str,
) -> None:
    """``--storage ''`` said "Is a directory: ." (the journal opened as the current folder)."""
    study = tuned(write_study, "tune: {{trials: 1}}\n")
    given = storage.format(tmp=tmp_path)
    argv = ["tune", str(study), "--out", str(tmp_path / "o"), "--no-plot", "--storage", given]
    assert main(argv) == 2
    assert capsys.readouterr().err == (
        "curvtrack: error: --storage: must be a journal file or a database URL, but got "
        f"{given!r} ({what})\n"
    )


def test_resuming_with_a_parameter_of_another_kind_is_refused_before_any_trial(
    write_study: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import optuna

    out = tmp_path / "o"
    first = tuned(write_study, "tune: {{trials: 2, sampler: {{type: random, seed: 1}}}}\n")
    assert main(["tune", str(first), "--out", str(out), "--no-plot"]) == 0
    changed = first.with_name("changed.yaml")
    changed.write_text(
        first.read_text().replace(
            "tracker.theta_gain: {low: 0.1, high: 1.0}", "tracker.theta_gain: [0.3, 0.5]"
        )
    )
    assert "[0.3, 0.5]" in changed.read_text()
    capsys.readouterr()
    assert main(["tune", str(changed), "--out", str(out), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "parameters.tracker.theta_gain: the stored study 't' has it as FloatDistribution(" in err
    assert "but the study file gives CategoricalDistribution(choices=(0.3, 0.5))" in err
    # No trial was started, so none is left running in the journal.
    storage = engine_module.open_storage(None, out)
    trials = optuna.load_study(study_name="t", storage=storage).get_trials()
    assert len(trials) == 2
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)


@pytest.mark.parametrize(
    ("change", "meaning"),
    [
        ("objectives: [{{metric: steps}}]", r"steps \(worst over the paths paper\)"),
        (
            "aggregate: mean, objectives: [{{metric: max_position_error}}]",
            r"max_position_error \(mean over the paths paper\)",
        ),
    ],
)
def test_resuming_with_values_that_mean_otherwise_is_refused(
    write_study: Callable[..., Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    change: str,
    meaning: str,
) -> None:
    """Trials of max_position_error, resumed as trials of steps (the same direction):
    their stored values, millimetres, would be compared as step counts, and the chosen
    setting be the wrong one."""
    out = tmp_path / "o"
    section = "tune: {{trials: 2, sampler: {{type: random, seed: 1}}, CHANGE}}\n"
    first = section.replace("CHANGE", "objectives: [{{metric: max_position_error}}]")
    assert main(["tune", str(tuned(write_study, first)), "--out", str(out), "--no-plot"]) == 0
    changed = tuned(write_study, section.replace("CHANGE", change), name="changed.yaml")
    capsys.readouterr()
    assert main(["tune", str(changed), "--out", str(out), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert re.search(
        r"tune\.objectives: the stored study 't' holds values of max_position_error \(worst "
        r"over the paths paper\), but the study file asks for " + meaning,
        err,
    )


def test_worker_seeds_stay_within_optunas_range(
    write_study: Callable[..., Path], tmp_path: Path
) -> None:
    """Each worker seeds its sampler at the study's seed plus its index, wrapped to 32 bits."""
    study = tuned(write_study, "tune: {{trials: 2, sampler: {{type: random, seed: 4294967295}}}}\n")
    tuner = engine_module.Tuner(load_study(study), out=tmp_path / "o")
    sampler = tuner.optuna_study(seed_offset=2).sampler
    # 4294967295 + 2 wraps to 1: the sampler draws what a generator seeded with 1 draws.
    assert sampler._rng.rng.random() == np.random.RandomState(1).random()


@pytest.mark.parametrize("sampler", ["tpe", "nsga2", "cmaes", "random", "qmc"])
def test_every_sampler_runs(sampler: str, write_study: Callable[..., Path], tmp_path: Path) -> None:
    study = tuned(
        write_study, f"tune: {{{{sampler: {{{{type: {sampler}, seed: 1}}}}, trials: 6}}}}\n"
    )
    outcome = tune(study, out=tmp_path / "o", plot=False)
    assert len(outcome.per_trial) == 6
    assert outcome.per_trial["state"].eq("complete").all()


def test_constraints_hold_on_every_path_whatever_the_aggregate(
    write_study: Callable[..., Path], tmp_path: Path
) -> None:
    """Table 1 gives 12.03 mm on the paper's path and 5.62 mm on the circle: a mean of
    8.8 mm is under 10, but the paper's path is not, so the setting is infeasible."""
    study = write_study(
        "name: t\nbase: {configs}/paper_table1.yaml\n"
        "paths: [{configs}/paths/paper.yaml, {configs}/paths/circle.yaml]\n"
        "parameters:\n  tracker.position_error_limit: [10.0]\n"
        "tune: {{constraints: ['max_position_error <= 10'], aggregate: mean, trials: 2}}\n"
    )
    outcome = tune(study, out=tmp_path / "o", plot=False)
    assert not outcome.per_trial["feasible"].any()
    assert outcome.chosen is None
    errors = outcome.trials.groupby("path")["max_position_error"].first()
    assert errors["paper"] > 10.0 > errors.mean()


def _tuning_on_two_workers(python: list[str], study: Path, out: Path) -> subprocess.Popen[str]:
    """``curvtrack tune`` of ``study`` on two workers, run by ``python``'s arguments, in a
    process group of its own, once the workers have told a few batches."""
    import time

    command = ["tune", str(study), "--workers", "2", "--out", str(out), "--no-plot"]
    process = subprocess.Popen(
        [sys.executable, *python, *command],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        # A shell running this suite in the background ignores SIGINT, and children inherit
        # that (the tuning then ran on to its 20,000 trials); a user's terminal does not.
        preexec_fn=_default_sigint,
    )
    parts = out / "trial_store" / "parts"
    deadline = time.monotonic() + 120
    # The workers store a part each batch they tell: let them tell a few first.
    while not (parts.is_dir() and len(list(parts.iterdir())) >= 4):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the workers told no trials"
        time.sleep(0.2)
    return process


def _stderr_or_kill(process: subprocess.Popen[str], timeout: float) -> str:
    """The process's stderr once it ends; past ``timeout``, its group killed (a tuning that
    hangs was left running after the suite) and the test failed."""
    import signal

    try:
        return process.communicate(timeout=timeout)[1]
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        pytest.fail(f"the tuning did not end within {timeout} s")


@pytest.mark.parametrize(
    ("signum", "status", "said", "times"),
    [
        ("SIGINT", 130, "curvtrack: interrupted", 1),
        # As a scheduler sends it: the workers died of it, their trials left running, and
        # the tuning waited half a minute for them, then found the lock one had left.
        ("SIGTERM", 143, "curvtrack: terminated (SIGTERM)", 1),
        # Twice, 50 ms apart: the second ended the wait for the workers, and the pool's
        # SIGTERM only asked them to stop, so the tuning hung for good. It is held now.
        ("SIGINT", 130, "curvtrack: interrupted", 2),
        ("SIGTERM", 143, "curvtrack: terminated (SIGTERM)", 2),
    ],
)
def test_ctrl_c_on_tuning_workers_ends_cleanly_with_every_trial_told(
    write_study: Callable[..., Path],
    tmp_path: Path,
    signum: str,
    status: int,
    said: str,
    times: int,
) -> None:
    """Ctrl-C, sent as a terminal sends it to the whole process group, while two worker
    processes tune: exit status 130, one line on stderr (no worker's traceback, no leaked
    semaphores), and every trial in the storage told, none left running. Sent twice, the
    same: the second is held while the workers tell their batch."""
    import signal
    import time

    import optuna

    study = tuned(write_study, "tune: {{sampler: {{type: random, seed: 2}}, trials: 20000}}\n")
    out = tmp_path / "o"
    process = _tuning_on_two_workers(["-m", "curvtrack"], study, out)
    for k in range(times):
        time.sleep(0.05 * k)
        os.killpg(process.pid, getattr(signal, signum))
    err = _stderr_or_kill(process, timeout=120)
    assert process.returncode == status
    assert err.splitlines() == [said]
    storage = engine_module.open_storage(None, out)
    trials = optuna.load_study(study_name="t", storage=storage).get_trials()
    assert 0 < len(trials) < 20000
    assert {t.state for t in trials} == {optuna.trial.TrialState.COMPLETE}
    assert set(pd.read_csv(out / "trials.csv")["trial"]) == {t.number for t in trials}


def test_tuning_workers_past_their_grace_are_ended_not_waited_for_forever(
    write_study: Callable[..., Path], tmp_path: Path
) -> None:
    """Workers that outlast the grace after Ctrl-C are ended by the pool: its SIGTERM only
    asked them to stop, and the tuning hung for good (here the grace is none at all, so the
    workers are ended in the middle of a batch, maybe of a journal's record)."""
    import signal

    study = tuned(write_study, "tune: {{sampler: {{type: random, seed: 2}}, trials: 20000}}\n")
    out = tmp_path / "o"
    code = (
        "import sys\nfrom curvtrack.tune import engine\nfrom curvtrack.cli import main\n"
        "engine._WORKER_GRACE_S = 0.0\nsys.exit(main(sys.argv[1:]))"
    )
    process = _tuning_on_two_workers(["-c", code], study, out)
    process.send_signal(signal.SIGINT)  # the parent only: the workers tune on
    err = _stderr_or_kill(process, timeout=60)
    # Ended mid-record, a worker leaves the journal to be mended (the message says how).
    assert (process.returncode, err.splitlines()[-1:]) in (
        (130, ["curvtrack: interrupted"]),
        (2, [line for line in err.splitlines()[-1:] if "optuna.journal" in line]),
    ), err


def test_an_interrupt_keeps_the_trials_told(
    write_study: Callable[..., Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    study = tuned(write_study, "tune: {{sampler: {{type: tpe, seed: 5}}, trials: 12, batch: 4}}\n")
    real = engine_module.run_batch
    calls = {"n": 0}

    def interrupted(batch):  # Ctrl-C during the third batch
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(batch)

    monkeypatch.setattr(engine_module, "run_batch", interrupted)
    with pytest.raises(KeyboardInterrupt):
        tune(study, out=tmp_path / "o", plot=False)
    trials = pd.read_csv(tmp_path / "o" / "trials.csv")
    assert sorted(set(trials["trial"])) == list(range(8))  # the two batches told
    monkeypatch.setattr(engine_module, "run_batch", real)
    again = tune(study, out=tmp_path / "o", trials=4, plot=False)
    states = again.per_trial.set_index("trial")["state"]
    assert (states.loc[8:11] == "fail").all()  # the interrupted batch, not left running
    assert (states.loc[12:15] == "complete").all()


def test_trials_csv_is_the_same_file_whatever_the_hash_seed(
    write_study: Callable[..., Path], tmp_path: Path
) -> None:
    """A seeded serial tuning gives the same ``trials.csv`` (but for the wall times) in
    processes whose string hashes differ: its columns once came in a set's order."""
    study = tuned(write_study, "tune: {{sampler: {{type: tpe, seed: 3}}, trials: 6, batch: 3}}\n")
    files: list[Path] = []
    for seed in ("1", "2"):
        out = tmp_path / f"seed{seed}"
        proc = subprocess.run(
            [sys.executable, "-m", "curvtrack", "tune", str(study), "--out", str(out), "--no-plot"],
            capture_output=True,
            text=True,
            timeout=300,
            env={**os.environ, "PYTHONHASHSEED": seed},
        )
        assert proc.returncode == 0, proc.stderr
        files.append(out / "trials.csv")
    header = [f.read_text().splitlines()[0] for f in files]
    assert header[0] == header[1]
    tables = [pd.read_csv(f).drop(columns=["wall_time_s"]) for f in files]
    assert tables[0].equals(tables[1])


def test_a_categorical_with_a_value_no_trial_can_take_is_refused(
    write_study: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``[3, x]``: every trial of ``x`` would fail its validation (and make the column
    text), so the study is bad input, refused before a trial."""
    study = write_study(
        "name: t\nbase: {configs}/paper_table1.yaml\n"
        "parameters: {{tracker.position_error_limit: [3, x]}}\n"
        "tune: {{sampler: {{type: random, seed: 1}}, trials: 6, batch: 2}}\n"
    )
    assert main(["tune", str(study), "--out", str(tmp_path / "o"), "--no-plot"]) == 2
    assert capsys.readouterr().err == (
        "curvtrack: error: parameters.tracker.position_error_limit[1]: `position_error_limit` "
        "must be a number, but got position_error_limit='x'.\n"
    )
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("phase", ["ask", "tell"])
def test_ctrl_c_while_trials_are_asked_or_told_leaves_none_running(
    write_study: Callable[..., Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    phase: str,
) -> None:
    """A real SIGINT in the middle of the third batch's asks or tells (where the tuner
    spends most of its time when runs are fast): the batch is told, failed or complete,
    before the interrupt ends the tuning; no trial is left running."""
    import signal

    import optuna

    study = tuned(write_study, "tune: {{sampler: {{type: tpe, seed: 5}}, trials: 12, batch: 4}}\n")
    real = getattr(optuna.Study, phase)
    calls = {"n": 0}

    def interrupted(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        calls["n"] += self.study_name == "t"  # not the sampler's rehearsal in memory
        if calls["n"] == 10:  # the second of the third batch's four
            signal.raise_signal(signal.SIGINT)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(optuna.Study, phase, interrupted)
    # A suite run in the background inherits SIGINT ignored: Python's handler, as in a
    # terminal, for the length of the test.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            tune(study, out=tmp_path / "o", plot=False)
        # The tuner's holding handler is gone, Python's back.
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)
    monkeypatch.setattr(optuna.Study, phase, real)
    stored = optuna.load_study(
        study_name="t", storage=engine_module.open_storage(None, tmp_path / "o")
    ).get_trials(deepcopy=False)
    states = [t.state.name for t in stored]
    assert "RUNNING" not in states
    if phase == "ask":  # the batch's two trials asked, told failed
        assert states == ["COMPLETE"] * 8 + ["FAIL"] * 2
    else:  # the batch's runs were done: it is told in full, and kept in the table
        assert states == ["COMPLETE"] * 12
        assert sorted(set(pd.read_csv(tmp_path / "o" / "trials.csv")["trial"])) == list(range(12))


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"trials": 0}, ValueError, r"^`trials >= 1` must hold, but got trials=0\.$"),
        ({"trials": 1.5}, TypeError, r"^`trials` must be a whole number, but got trials=1\.5\.$"),
        ({"workers": 0}, ValueError, r"^`workers >= 1` must hold, but got workers=0\.$"),
        (
            {"workers": 17},
            ValueError,
            r"^`workers <= 16` must hold \(8 for each of the 2 CPUs this process may use\), "
            r"but got workers=17\.$",
        ),
    ],
)
def test_tune_names_a_bad_argument_before_making_its_folder(
    kwargs: dict[str, object],
    error: type,
    message: str,
    write_study: Callable[..., Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    study = tuned(write_study, "tune: {{trials: 2}}\n")
    with pytest.raises(error, match=message):
        tune(study, out=tmp_path / "o", plot=False, **kwargs)  # type: ignore[arg-type]
    assert not (tmp_path / "o").exists()


def test_workers_beyond_the_trials_start_no_processes(
    write_study: Callable[..., Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """One trial with two workers is one trial here: a second process would have none."""
    from curvtrack.tune import engine

    def no_pool(method: str) -> None:
        raise AssertionError(f"a {method} pool was started for one trial")

    monkeypatch.setattr(engine, "get_context", no_pool)
    study = tuned(write_study, "tune: {{trials: 1}}\n")
    outcome = tune(study, out=tmp_path / "o", workers=2, plot=False)
    assert outcome.told == 1
    assert list(outcome.per_trial["trial"]) == [0]


def test_a_parameter_of_numbers_and_texts_resumes_over_parts_of_either_type(
    write_study: Callable[..., Path], tmp_path: Path
) -> None:
    """A trial's part holds the one value it drew: a column of texts in one part (an
    integer past 64 bits, which Arrow holds as its text), of numbers in another, which
    Arrow would not concatenate (resuming crashed). The long arm's trials fail at their
    run (a length above 1e9 mm), not before: its type is a number's."""
    out = tmp_path / "o"
    huge = 2**70
    drawn: set[object] = set()
    for seed in range(1, 9):
        study = write_study(
            "name: t\nbase: {configs}/paper_table1.yaml\n"
            f"parameters:\n  mechanism.l1: [500, {huge}]\n"
            f"tune: {{{{trials: 1, sampler: {{{{type: random, seed: {seed}}}}}}}}}\n",
            f"seed{seed}.yaml",
        )
        outcome = tune(study, out=out, plot=False)
        drawn = set(outcome.trials["mechanism.l1"].astype(str))
        if drawn == {"500", str(huge)}:
            break
    assert drawn == {"500", str(huge)}, "no seed drew both values"
    states = outcome.trials.set_index(outcome.trials["mechanism.l1"].astype(str))
    assert set(states.loc[str(huge), ["status"]].to_numpy().ravel()) == {"failed"}
    assert set(states.loc["500", ["status"]].to_numpy().ravel()) == {"ok"}
    stored = pd.read_parquet(out / "trials.parquet")
    assert set(stored["mechanism.l1"]) == {"500", str(huge)}  # one type: texts
    assert len(stored) == len(pd.read_csv(out / "trials.csv")) == outcome.trials.shape[0]


def test_a_tuned_range_whose_step_outspans_it_is_refused(
    write_study: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Optuna shrank ``[1, 5]`` with step 10 to ``[1, 1]`` and tuned one value, warning only."""
    study = write_study(
        "name: t\nbase: {configs}/paper_table1.yaml\nparameters:\n"
        "  tracker.position_error_limit: {{low: 1, high: 5, step: 10}}\n"
        "  tracker.theta_gain: {{low: 0.2, high: 0.8}}\ntune: {{trials: 2}}\n"
    )
    assert main(["tune", str(study), "--out", str(tmp_path / "o"), "--no-plot"]) == 2
    assert capsys.readouterr().err == (
        "curvtrack: error: parameters.tracker.position_error_limit: `step <= high - low` must "
        "hold to tune a range, but got (low=1.0, high=5.0, step=10.0)\n"
    )
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("command", "design", "message"),
    [
        (
            "sweep",
            "design: {{type: random, samples: 4}}\n",
            "a sampled design needs at least one parameter",
        ),
        ("tune", "tune: {{trials: 2}}\n", "tuning needs at least one parameter to vary"),
    ],
)
def test_a_study_without_parameters_to_sample_or_tune_is_refused(
    command: str,
    design: str,
    message: str,
    write_study: Callable[..., Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    study = write_study("name: t\nbase: {configs}/paper_table1.yaml\n" + design)
    assert main([command, str(study), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == f"curvtrack: error: parameters: {message}\n"


def _tuned_with_a_lock(
    write_study: Callable[..., Path], tmp_path: Path, age: float
) -> tuple[list[str], Path]:
    """A tuning's command, run once, and its journal's lock made ``age`` seconds ago (as a
    process killed while writing leaves it)."""
    study = tuned(write_study, "tune: {{trials: 2}}\n")
    args = ["tune", str(study), "--out", str(tmp_path / "o"), "--no-plot"]
    assert main(args) == 0
    journal = tmp_path / "o" / "optuna.journal"
    lock = journal.with_name("optuna.journal.lock")
    lock.symlink_to(journal)
    made = time.time() - age
    os.utime(lock, (made, made), follow_symlinks=False)
    return args, lock


def test_a_stale_journal_lock_is_refused_not_waited_for(
    write_study: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A process killed while writing leaves Optuna's lock (a symbolic link beside the
    journal), and every later tuning waited for it forever, warning every 10 s."""
    args, lock = _tuned_with_a_lock(write_study, tmp_path, age=3600.0)
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(
        f"curvtrack: error: --storage: {str(lock)!r} is a lock of the journal left by a "
        "process stopped while writing (3600 s old;"
    )
    assert err.endswith("when no process is tuning with the journal, delete the lock\n")
    lock.unlink()
    assert main([*args, "--trials", "1"]) == 0


@pytest.mark.parametrize("released", [True, False])
def test_a_young_journal_lock_is_waited_for_until_released_or_stale(
    write_study: Callable[..., Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    released: bool,
) -> None:
    """A tuning resumed at once after a kill met its lock a second old, and Optuna waited
    half a minute, warning in three lines every 10 s. Another process's lock goes within
    milliseconds (here, a tenth of a second): then the tuning goes on."""
    import threading

    args, lock = _tuned_with_a_lock(write_study, tmp_path, age=1.0)
    if released:
        threading.Timer(0.1, lock.unlink).start()
    capsys.readouterr()
    status = main([*args, "--trials", "1"])
    err = capsys.readouterr().err
    if released:
        assert (status, err) == (0, "")
    else:
        assert status == 2
        assert re.match(
            rf"curvtrack: error: --storage: {re.escape(repr(str(lock)))} is a lock of the "
            r"journal left by a process stopped while writing \(5 s old;",
            err,
        ), err


def test_an_interrupt_before_any_trial_is_told_leaves_a_trials_table_with_its_header(
    write_study: Callable[..., Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``trials.csv`` was a single line break, which pandas cannot read."""

    def interrupted(batch: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(engine_module, "run_batch", interrupted)
    study = tuned(write_study, "tune: {{trials: 4, batch: 4}}\n")
    with pytest.raises(KeyboardInterrupt):
        tune(study, out=tmp_path / "o", plot=False)
    trials = pd.read_csv(tmp_path / "o" / "trials.csv")
    assert trials.empty
    assert list(trials.columns[:3]) == ["trial", "path", "tracker.position_error_limit"]
    assert {"run_id", "status", "steps", "max_position_error"} <= set(trials.columns)
    assert pd.read_parquet(tmp_path / "o" / "trials.parquet").empty


def _default_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
