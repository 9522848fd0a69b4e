"""What a tuning run leaves: the trials table, the chosen setting, the Pareto set, a summary."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from curvtrack.config import config_from_dict, run_track
from curvtrack.sweep.store import atomic_write, atomic_write_text, column_array
from curvtrack.tune.engine import TuneOutcome, Tuner, run_columns

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["collect", "summary_text", "write_outputs"]


def collect(tuner: Tuner, told: int = 0) -> TuneOutcome:
    """Read every trial back from the storage and the run store, and choose the setting."""
    import numpy as np
    import pandas as pd
    from optuna.trial import TrialState

    from curvtrack.sweep.plots import pareto_mask

    spec = tuner.spec
    study = tuner.optuna_study()
    names = list(tuner.dists)
    records = []
    for t in study.get_trials(deepcopy=False):
        if t.state not in (TrialState.COMPLETE, TrialState.FAIL):
            continue
        rec: dict[str, Any] = {"trial": t.number, "state": t.state.name.lower()}
        rec.update({n: t.params.get(n) for n in names})
        values = t.values if t.values is not None else [math.nan] * len(spec.objectives)
        for o, v in zip(spec.objectives, values, strict=True):
            rec[o.metric] = v
        for c in spec.constraints:
            rec[f"constraint: {c.text}"] = t.constraints.get(c.text, math.inf)
            rec.setdefault(c.metric, t.user_attrs.get(c.metric, math.nan))
        rec["feasible"] = t.state == TrialState.COMPLETE and all(
            t.constraints.get(c.text, math.inf) <= 0.0 for c in spec.constraints
        )
        rec["error"] = t.user_attrs.get("error", "")
        records.append(rec)
    per_trial = pd.DataFrame(records)
    if per_trial.empty:
        per_trial = pd.DataFrame(columns=["trial", "state", *names, "feasible", "error"])

    stored = tuner.store.load()
    if stored.empty:
        # No trial told yet (interrupted at once): the table's header all the same, for
        # readers of trials.csv (an empty file is no CSV to pandas).
        stored = pd.DataFrame(columns=["trial", "path", *names, *run_columns()])
    elif "trial" in stored:
        stored = pd.concat(
            [pd.read_parquet(f) for f in tuner.store.part_files()], ignore_index=True
        ).drop_duplicates(["trial", "path"], keep="last")
        # The trials told: a process killed after storing a batch's rows, before telling
        # it, left them running in the storage.
        told_trials = stored["trial"].isin(per_trial["trial"] if not per_trial.empty else [])
        stored = (
            stored[told_trials].sort_values(["trial", "path"], kind="stable").reset_index(drop=True)
        )
    chosen: int | None = None
    pareto = None
    feasible = per_trial[per_trial["feasible"].astype(bool)] if not per_trial.empty else per_trial
    if not feasible.empty:
        signed = np.column_stack(
            [o.sign * feasible[o.metric].to_numpy(float) for o in spec.objectives]
        )
        if spec.multi_objective:
            mask = pareto_mask(signed)
            pareto = feasible[mask].sort_values(spec.objectives[0].metric, kind="stable")
        # The chosen setting: best in the first objective; ties go to the later objectives,
        # then to the smaller max position error, then to the earlier trial.
        keys = [signed[:, k] for k in reversed(range(signed.shape[1]))]
        if "max_position_error" in feasible:
            keys.insert(0, feasible["max_position_error"].to_numpy(float))
        order = np.lexsort([feasible["trial"].to_numpy(), *keys])
        chosen = int(feasible.iloc[int(order[0])]["trial"])
    return TuneOutcome(
        study=tuner.study,
        spec=spec,
        trials=stored,
        per_trial=per_trial,
        chosen=chosen,
        pareto=pareto,
        out=tuner.out,
        told=told,
        tuner=tuner,
    )


def chosen_configs(outcome: TuneOutcome, tuner: Tuner) -> list[tuple[str, dict[str, Any]]]:
    """The chosen setting's resolved config on each path."""
    if outcome.chosen is None:
        return []
    row = outcome.per_trial[outcome.per_trial["trial"] == outcome.chosen].iloc[0]
    point = {n: _plain(row[n]) for n in tuner.dists}
    return [(path, config) for path, _, config, _ in tuner.configs(point) if config is not None]


def _plain(value: Any) -> Any:
    """numpy scalars from a DataFrame as plain Python values, for configs and YAML."""
    return value.item() if hasattr(value, "item") else value


def _write_parquet(frame: pd.DataFrame, file: Path) -> None:
    """``frame`` as Parquet; a column that Arrow cannot hold as one type (an integer past 64
    bits among others) as texts, as the sweep's store keeps it."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pa.Table.from_pandas(frame, preserve_index=False)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        columns = {}
        for name in frame.columns:
            column = frame[name]
            try:
                columns[name] = pa.Array.from_pandas(column)
            except (pa.ArrowInvalid, pa.ArrowTypeError):
                columns[name] = column_array([None if pd.isna(v) else v for v in column])
        table = pa.table(columns)
    pq.write_table(table, file)


def write_outputs(outcome: TuneOutcome, tuner: Tuner, *, plot: bool = True) -> list[Path]:
    """``trials.parquet``/``.csv``, ``best.yaml``, ``pareto.csv``, the figures."""
    out = outcome.out
    written: list[Path] = []
    table = outcome.trials
    atomic_write(out / "trials.parquet", lambda tmp: _write_parquet(table, tmp))
    atomic_write(out / "trials.csv", lambda tmp: table.to_csv(tmp, index=False))
    written.extend([out / "trials.parquet", out / "trials.csv"])
    for stale in out.glob("best*.yaml"):
        stale.unlink()
    configs = chosen_configs(outcome, tuner)
    for k, (path_name, config) in enumerate(configs):
        name = "best.yaml" if k == 0 else f"best_{path_name}.yaml"
        header = (
            f"# The setting chosen by `curvtrack tune` (trial {outcome.chosen}) on path "
            f"{path_name}.\n# `curvtrack track {name}` reproduces the metrics tuning reported.\n"
        )
        config = {**config, "name": f"{tuner.study.name}_best_{path_name}"}
        atomic_write_text(out / name, header + yaml.safe_dump(config, sort_keys=False))
        written.append(out / name)
    pareto = outcome.pareto
    if pareto is not None:
        atomic_write(out / "pareto.csv", lambda tmp: pareto.to_csv(tmp, index=False))
        written.append(out / "pareto.csv")
    else:
        # One objective now: a Pareto set of an earlier tuning here would be taken for this.
        (out / "pareto.csv").unlink(missing_ok=True)
    summary = {
        "study": tuner.study.name,
        "trials": len(outcome.per_trial),
        "feasible": int(outcome.per_trial["feasible"].astype(bool).sum())
        if len(outcome.per_trial)
        else 0,
        "chosen_trial": outcome.chosen,
        "objectives": [f"{o.direction} {o.metric}" for o in outcome.spec.objectives],
        "constraints": [c.text for c in outcome.spec.constraints],
        "aggregate": outcome.spec.aggregate.kind,
    }
    atomic_write_text(out / "tune_summary.json", json.dumps(summary, indent=2, default=str))
    written.append(out / "tune_summary.json")
    if plot:
        from curvtrack.tune.plots import write_tune_figures

        written.extend(write_tune_figures(outcome, tuner, configs))
    return written


def summary_text(outcome: TuneOutcome, tuner: Tuner) -> str:
    """The printed summary: the chosen setting against the base settings, per path."""
    spec = outcome.spec
    per = outcome.per_trial
    n_feasible = int(per["feasible"].astype(bool).sum()) if len(per) else 0
    lines = [
        f"study {tuner.study.name}: {len(per)} trials ({outcome.told} new), "
        f"{n_feasible} feasible; objectives: "
        + ", ".join(f"{o.direction} {o.metric}" for o in spec.objectives)
        + (
            "; constraints: " + ", ".join(c.text for c in spec.constraints)
            if spec.constraints
            else ""
        )
        + f"; aggregate over paths: {spec.aggregate.kind}"
    ]
    if outcome.chosen is None:
        failed = per[per["state"] == "fail"] if len(per) else per
        if len(per) and len(failed) == len(per):
            # Not a matter of the constraints: no trial's runs gave a result.
            common = failed["error"].value_counts()
            lines.append(
                f"no feasible setting was found: every trial failed ({common.iloc[0]} of "
                f"{len(failed)} with {common.index[0]})"
            )
        else:
            lines.append(
                "no feasible setting was found: no trial met every constraint on every path"
            )
        return "\n".join(lines)
    row = per[per["trial"] == outcome.chosen].iloc[0]
    lines += ["", f"chosen setting (trial {outcome.chosen}):"]
    width = max(len(n) for n in tuner.dists)
    for name in tuner.dists:
        value = _plain(row[name])
        shown = f"{value:.6g}" if isinstance(value, float) else str(value)
        lines.append(f"  {name:<{width}}  {shown}")
    if outcome.pareto is not None:
        lines.append(
            f"Pareto set: {len(outcome.pareto)} non-dominated feasible settings (pareto.csv)"
        )
    chosen = {
        path: run_track(config_from_dict(cfg)).summary
        for path, cfg in chosen_configs(outcome, tuner)
    }
    lines += ["", "chosen against the base settings, per path:"]
    lines.append(
        f"  {'path':<12} {'settings':<8} {'steps':>6} {'corrections':>11} "
        f"{'max error (mm)':>15} {'overshoot (%)':>14} {'coverage':>9}"
    )
    for path_name, default, error in tuner.base_summaries:
        for label, s in (("chosen", chosen.get(path_name)), ("base", default)):
            if s is None:
                lines.append(f"  {path_name:<12} {label:<8} failed: {error}")
                continue
            lines.append(
                f"  {path_name:<12} {label:<8} {s.steps:>6} {s.corrections:>11} "
                f"{s.max_position_error:>15.3f} {s.overshoot_pct:>14.1f} {s.coverage:>9.4f}"
            )
    return "\n".join(lines)
