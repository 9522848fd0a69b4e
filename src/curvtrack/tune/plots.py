"""Figures of a tuning run: history, trade-off, parameter importances, chosen vs base.

As elsewhere, ``*_data`` computes what is drawn and ``plot_*`` only draws it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from curvtrack.tune.engine import TuneOutcome, Tuner

__all__ = [
    "HistoryData",
    "ImportanceData",
    "TradeoffData",
    "history_data",
    "importance_data",
    "plot_history",
    "plot_importances",
    "plot_tradeoff",
    "tradeoff_data",
    "write_tune_figures",
]


@dataclass(frozen=True, kw_only=True)
class HistoryData:
    metric: str
    direction: str
    trial: list[int]
    value: list[float]
    feasible: list[bool]
    best_so_far: list[float]  # best feasible value up to each trial (NaN before the first)


def history_data(outcome: TuneOutcome) -> list[HistoryData]:
    per = outcome.per_trial.sort_values("trial", kind="stable")
    out = []
    for o in outcome.spec.objectives:
        best = math.nan
        trail = []
        for v, ok in zip(per[o.metric].astype(float), per["feasible"].astype(bool), strict=True):
            if ok and not math.isnan(v) and (math.isnan(best) or o.sign * v < o.sign * best):
                best = v
            trail.append(best)
        out.append(
            HistoryData(
                metric=o.metric,
                direction=o.direction,
                trial=[int(t) for t in per["trial"]],
                value=[float(v) for v in per[o.metric]],
                feasible=[bool(f) for f in per["feasible"]],
                best_so_far=trail,
            )
        )
    return out


def plot_history(data: Sequence[HistoryData]) -> Figure:
    from matplotlib.figure import Figure

    from curvtrack.sweep.plots import metric_label

    fig = Figure(figsize=(8.0, 2.2 + 2.4 * len(data)), layout="constrained")
    axes = fig.subplots(len(data), 1, squeeze=False)[:, 0]
    for ax, h in zip(axes, data, strict=True):
        t = np.array(h.trial)
        v = np.array(h.value)
        ok = np.array(h.feasible, dtype=bool)
        ax.plot(t[ok], v[ok], "o", ms=3, color="tab:blue", label="feasible")
        ax.plot(t[~ok], v[~ok], "x", ms=3, color="0.6", label="infeasible or failed")
        ax.step(t, h.best_so_far, where="post", color="tab:red", label="best feasible so far")
        ax.set_ylabel(metric_label(h.metric))
        ax.grid(True, lw=0.3)
        ax.legend(fontsize="small", loc="upper right")
    axes[-1].set_xlabel("trial")
    fig.suptitle("Optimisation history")
    return fig


@dataclass(frozen=True, kw_only=True)
class TradeoffData:
    steps: list[float]
    max_error: list[float]
    feasible: list[bool]
    front: list[tuple[float, float]]  # non-dominated feasible trials, by steps
    chosen: tuple[float, float] | None
    defaults: list[tuple[str, float, float]]  # the base settings, per path (aggregated first)


def tradeoff_data(outcome: TuneOutcome, defaults: Sequence[tuple[str, Any, str]]) -> TradeoffData:
    """Steps against max position error per trial (aggregated over paths as tuned)."""
    from curvtrack.sweep.plots import pareto_mask

    trials = outcome.trials
    spec = outcome.spec
    per = outcome.per_trial
    agg: dict[int, tuple[float, float]] = {}
    if not trials.empty:
        ok = trials[trials["status"] == "ok"]
        for number, group in ok.groupby("trial"):
            agg[int(str(number))] = (
                spec.aggregate(group["steps"].astype(float).tolist(), 1.0),
                spec.aggregate(group["max_position_error"].astype(float).tolist(), 1.0),
            )
    numbers = [int(t) for t in per["trial"] if int(t) in agg]
    feasible_by = dict(zip(per["trial"].astype(int), per["feasible"].astype(bool), strict=True))
    xs = [agg[n][0] for n in numbers]
    ys = [agg[n][1] for n in numbers]
    ok_mask = [feasible_by[n] for n in numbers]
    pts = np.array([[x, y] for x, y, f in zip(xs, ys, ok_mask, strict=True) if f]).reshape(-1, 2)
    front = sorted(map(tuple, pts[pareto_mask(pts)])) if len(pts) else []
    chosen = agg.get(outcome.chosen) if outcome.chosen is not None else None
    dflt = [
        (p, float(s.steps), float(s.max_position_error)) for p, s, _ in defaults if s is not None
    ]
    return TradeoffData(
        steps=xs,
        max_error=ys,
        feasible=ok_mask,
        front=[(float(a), float(b)) for a, b in front],
        chosen=chosen,
        defaults=dflt,
    )


def plot_tradeoff(data: TradeoffData) -> Figure:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.add_subplot()
    x, y, ok = np.array(data.steps), np.array(data.max_error), np.array(data.feasible, dtype=bool)
    if len(x):
        ax.plot(x[ok], y[ok], "o", ms=3, color="tab:blue", alpha=0.6, label="feasible trials")
        ax.plot(x[~ok], y[~ok], "x", ms=3, color="0.6", label="infeasible trials")
    if data.front:
        fx, fy = zip(*data.front, strict=True)
        ax.step(fx, fy, where="post", color="tab:red", lw=1.2, label="non-dominated (feasible)")
    if data.chosen is not None:
        ax.plot(*data.chosen, "*", ms=14, color="tab:red", mec="k", label="chosen")
    for k, (path, s, e) in enumerate(data.defaults):
        ax.plot(
            s, e, "s", ms=9, color="tab:orange", mec="k", label="base settings" if k == 0 else None
        )
        ax.annotate(path, (s, e), xytext=(6, 4), textcoords="offset points", fontsize="small")
    # Zoom on where the trade-off is: the bulk of the trials, the front and the base settings.
    keep_x = [*data.steps, *(s for _, s, _ in data.defaults)]
    keep_y = [*data.max_error, *(e for _, _, e in data.defaults)]
    if len(keep_x) > 10:
        marks_x = [*(s for _, s, _ in data.defaults), *(p[0] for p in data.front)]
        marks_y = [*(e for _, _, e in data.defaults), *(p[1] for p in data.front)]
        ax.set_xlim(0, 1.1 * max(float(np.percentile(keep_x, 90)), *marks_x))
        ax.set_ylim(0, 1.1 * max(float(np.percentile(keep_y, 90)), *marks_y))
    ax.set_xlabel("steps")
    ax.set_ylabel("max position error (mm)")
    ax.set_title("Steps against max position error: trials, front, chosen and base settings")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize="small")
    return fig


@dataclass(frozen=True, kw_only=True)
class ImportanceData:
    metric: str
    names: list[str]
    importance: list[float]


def importance_data(outcome: TuneOutcome, tuner: Tuner) -> ImportanceData | None:
    """PED-ANOVA importances of the parameters for the first objective (None: too few trials).

    PED-ANOVA is Optuna's own, deterministic estimator; fANOVA would need scikit-learn.
    """
    import warnings

    import optuna
    from optuna.importance import PedAnovaImportanceEvaluator, get_param_importances
    from optuna.trial import TrialState

    study = tuner.optuna_study()
    complete = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]
    if len({tuple(sorted(t.params.items())) for t in complete}) < 4:
        return None
    sign = outcome.spec.objectives[0].sign
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        # It warns whenever a target is given; ours is signed so that low is good.
        warnings.filterwarnings("ignore", message="PedAnovaImportanceEvaluator computes")
        values = get_param_importances(
            study,
            evaluator=PedAnovaImportanceEvaluator(),
            target=lambda t: sign * t.values[0],
        )
    return ImportanceData(
        metric=outcome.spec.objectives[0].metric,
        names=list(values),
        importance=[float(v) for v in values.values()],
    )


def plot_importances(data: ImportanceData) -> Figure:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 1.2 + 0.45 * len(data.names)), layout="constrained")
    ax = fig.add_subplot()
    ax.barh(range(len(data.names)), data.importance, color="tab:blue")
    ax.set_yticks(range(len(data.names)), [n.rsplit(".", 1)[-1] for n in data.names])
    ax.invert_yaxis()
    ax.set_xlabel(f"importance for {data.metric} (PED-ANOVA)")
    ax.grid(True, axis="x", lw=0.3)
    return fig


def write_tune_figures(
    outcome: TuneOutcome,
    tuner: Tuner,
    configs: Sequence[tuple[str, dict[str, Any]]],
    dpi: int = 150,
) -> list[Path]:
    from curvtrack.sweep.report import RunRef, write_overlay

    out = outcome.out
    written = []
    if len(outcome.per_trial):
        fig = plot_history(history_data(outcome))
        fig.savefig(out / "fig_tune_history.png", dpi=dpi)
        written.append(out / "fig_tune_history.png")
        fig = plot_tradeoff(tradeoff_data(outcome, tuner.base_summaries))
        fig.savefig(out / "fig_tune_pareto.png", dpi=dpi)
        written.append(out / "fig_tune_pareto.png")
    imp = importance_data(outcome, tuner)
    if imp is not None:
        plot_importances(imp).savefig(out / "fig_tune_importances.png", dpi=dpi)
        written.append(out / "fig_tune_importances.png")
    if configs:
        path_name, config = configs[0]
        base = tuner.study.config_for({}, dict(tuner.study.paths)[path_name])
        refs = [
            RunRef(label=f"chosen (trial {outcome.chosen})", config=config),
            RunRef(label="base settings", config=base, optional=True),
        ]
        written.append(write_overlay(refs, out / "fig_tune_overlay.png", dpi=dpi).path)
    return written
