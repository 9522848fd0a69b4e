"""The ``tune`` section of a study file: objectives, hard constraints, sampler, budget.

.. code-block:: yaml

    tune:
      objectives:
        - {metric: steps, direction: minimize}
        - {metric: max_position_error, direction: minimize}   # two or more: a Pareto front
      constraints: ["max_position_error <= 5", "coverage >= 0.99"]
      sampler: {type: tpe, seed: 1}    # tpe | nsga2 | gp | cmaes | random | qmc
      trials: 300
      aggregate: worst                 # over the study's paths: worst | mean | quantile:0.9
      batch: 8                         # trials asked for, run and told together

A constraint is a hard requirement, given to Optuna with ``trial.set_constraint``: a
setting is feasible only if it holds on every path (after aggregation).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from curvtrack.sweep.designs import StudyError, unknown_keys
from curvtrack.sweep.study import METRICS

__all__ = ["Aggregate", "Constraint", "Objective", "SamplerSpec", "TuneSpec", "parse_tune"]

#: Metrics of a track run that tuning can optimise or constrain: the numeric ones.
NUMERIC_METRICS = tuple(m for m in METRICS if m != "termination")
SAMPLERS = ("tpe", "nsga2", "gp", "cmaes", "random", "qmc")
#: Samplers that optimise one objective only.
SINGLE_OBJECTIVE_SAMPLERS = ("cmaes",)

_CONSTRAINT = re.compile(r"^\s*([a-z_]+)\s*(<=|>=|<|>)\s*([-+0-9.eE]+)\s*$")


def _check_metric(metric: object, where: str) -> str:
    if metric not in NUMERIC_METRICS:
        raise StudyError(
            f"{where}: unknown metric {metric!r}; valid metrics: {', '.join(NUMERIC_METRICS)}"
        )
    assert isinstance(metric, str)
    return metric


@dataclass(frozen=True, kw_only=True)
class Objective:
    metric: str
    direction: str = "minimize"

    @property
    def sign(self) -> float:
        """+1 where larger is worse."""
        return 1.0 if self.direction == "minimize" else -1.0


@dataclass(frozen=True, kw_only=True)
class Constraint:
    """``metric <= bound`` or ``metric >= bound``."""

    metric: str
    op: str
    bound: float
    text: str

    @property
    def sign(self) -> float:
        """+1 where larger is worse (an upper bound)."""
        return 1.0 if self.op == "<=" else -1.0

    def violation(self, value: float) -> float:
        """Optuna's constraint value: feasible when it is zero or less."""
        if math.isnan(value):
            return math.inf
        return self.sign * (value - self.bound)

    def holds(self, value: float) -> bool:
        return self.violation(value) <= 0.0


@dataclass(frozen=True, kw_only=True)
class Aggregate:
    """How one setting's metric over the study's paths becomes one number."""

    kind: str  # worst | mean | quantile
    q: float = 1.0

    def __call__(self, values: Sequence[float], sign: float) -> float:
        """Aggregate ``values``; ``sign`` +1 when larger is worse."""
        if any(math.isnan(v) for v in values):
            return math.nan
        if self.kind == "mean":
            return sum(values) / len(values)
        ordered = sorted(values, key=lambda v: sign * v)
        if self.kind == "worst":
            return ordered[-1]
        # The q-quantile towards the worse side, linearly interpolated.
        pos = self.q * (len(ordered) - 1)
        lo = math.floor(pos)
        hi = min(lo + 1, len(ordered) - 1)
        return ordered[lo] + (pos - lo) * (ordered[hi] - ordered[lo])


@dataclass(frozen=True, kw_only=True)
class SamplerSpec:
    type: str
    seed: int | None = None
    options: Mapping[str, Any] | None = None


@dataclass(frozen=True, kw_only=True)
class TuneSpec:
    objectives: tuple[Objective, ...]
    constraints: tuple[Constraint, ...]
    sampler: SamplerSpec
    trials: int
    aggregate: Aggregate
    batch: int = 8

    @property
    def multi_objective(self) -> bool:
        return len(self.objectives) > 1


#: Optuna's samplers seed numpy's legacy generator, which takes 32-bit seeds only.
MAX_SAMPLER_SEED = 2**32 - 1


def check_sampler_seed(seed: object, where: str) -> None:
    """A sampler's seed is a whole number in ``[0, 2**32 - 1]``; else a one-line error."""
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise StudyError(f"{where}: must be an integer, but got {seed!r}")
    if not 0 <= seed <= MAX_SAMPLER_SEED:
        raise StudyError(f"{where}: `0 <= seed <= 2**32 - 1` must hold, but got seed={seed}")


def parse_constraint(text: object, where: str) -> Constraint:
    if not isinstance(text, str):
        raise StudyError(
            f"{where}: a constraint is a string like 'max_position_error <= 5', but got {text!r}"
        )
    match = _CONSTRAINT.match(text)
    if match is None:
        raise StudyError(
            f"{where}: malformed constraint {text!r}; expected 'METRIC <= NUMBER' or "
            "'METRIC >= NUMBER'"
        )
    metric, op, number = match.groups()
    if op in ("<", ">"):
        # Optuna counts a trial feasible at a violation of 0: `steps < 100` held at 100.
        raise StudyError(
            f"{where}: strict constraint {text!r}; give {op}= (a bound is met at equality)"
        )
    try:
        bound = float(number)
    except ValueError:
        raise StudyError(
            f"{where}: malformed constraint {text!r}: {number!r} is not a number"
        ) from None
    if not math.isfinite(bound):
        raise StudyError(f"{where}: constraint {text!r} needs a finite bound")
    return Constraint(metric=_check_metric(metric, where), op=op, bound=bound, text=text.strip())


def parse_aggregate(value: object) -> Aggregate:
    where = "tune.aggregate"
    if value in ("worst", "mean"):
        return Aggregate(kind=str(value))
    if isinstance(value, str) and value.startswith("quantile:"):
        try:
            q = float(value.split(":", 1)[1])
        except ValueError:
            q = math.nan
        if not 0.0 <= q <= 1.0:
            raise StudyError(f"{where}: the quantile must be in [0, 1], but got {value!r}")
        return Aggregate(kind="quantile", q=q)
    raise StudyError(f"{where}: must be worst, mean or quantile:Q, but got {value!r}")


def parse_tune(data: object) -> TuneSpec:
    """The ``tune`` section; raise :class:`StudyError` with a one-line message."""
    if not isinstance(data, Mapping):
        raise StudyError(f"tune: must be a mapping, but got {data!r}")
    keys = ("objectives", "constraints", "sampler", "trials", "aggregate", "batch")
    unknown = unknown_keys(data, keys)
    if unknown:
        raise StudyError(f"tune: unknown key {unknown[0]!r}; valid keys: {', '.join(keys)}")

    raw_objectives = data.get("objectives", [{"metric": "steps", "direction": "minimize"}])
    if not isinstance(raw_objectives, list) or not raw_objectives:
        raise StudyError(f"tune.objectives: must be a non-empty list, but got {raw_objectives!r}")
    objectives = []
    for k, item in enumerate(raw_objectives):
        where = f"tune.objectives[{k}]"
        if not isinstance(item, Mapping) or set(item) - {"metric", "direction"}:
            raise StudyError(f"{where}: must be {{metric: ..., direction: ...}}, but got {item!r}")
        direction = item.get("direction", "minimize")
        if direction not in ("minimize", "maximize"):
            raise StudyError(
                f"{where}.direction: must be minimize or maximize, but got {direction!r}"
            )
        objectives.append(
            Objective(metric=_check_metric(item.get("metric"), where), direction=direction)
        )
    for k, objective in enumerate(objectives):
        first = next(j for j, o in enumerate(objectives) if o.metric == objective.metric)
        if first < k:
            raise StudyError(
                f"tune.objectives[{k}]: metric {objective.metric!r} is tune.objectives[{first}]'s "
                "already; a metric is an objective once"
            )

    raw_constraints = data.get("constraints", [])
    if not isinstance(raw_constraints, list):
        raise StudyError(
            f"tune.constraints: must be a list of strings, but got {raw_constraints!r}"
        )
    constraints = tuple(
        parse_constraint(text, f"tune.constraints[{k}]") for k, text in enumerate(raw_constraints)
    )
    for k, constraint in enumerate(constraints):
        key = (constraint.metric, constraint.sign, constraint.bound)
        first = next(j for j, c in enumerate(constraints) if (c.metric, c.sign, c.bound) == key)
        if first < k:
            # Optuna would count it twice in a trial's violation, and warn of nothing else.
            raise StudyError(
                f"tune.constraints[{k}]: {constraint.text!r} repeats tune.constraints[{first}] "
                f"({constraints[first].text!r})"
            )

    raw_sampler = data.get("sampler", {"type": "tpe"})
    if isinstance(raw_sampler, str):
        raw_sampler = {"type": raw_sampler}
    if not isinstance(raw_sampler, Mapping) or "type" not in raw_sampler:
        raise StudyError(f"tune.sampler: must be a mapping with a `type`, but got {raw_sampler!r}")
    kind = raw_sampler["type"]
    if kind not in SAMPLERS:
        raise StudyError(
            f"tune.sampler.type: unknown sampler {kind!r}; valid samplers: {', '.join(SAMPLERS)}"
        )
    if kind in SINGLE_OBJECTIVE_SAMPLERS and len(objectives) > 1:
        raise StudyError(
            f"tune.sampler.type: {kind} optimises a single objective, but {len(objectives)} "
            "objectives are given; use tpe, nsga2, gp, random or qmc"
        )
    seed = raw_sampler.get("seed")
    if seed is not None:
        check_sampler_seed(seed, "tune.sampler.seed")
    options = {k: v for k, v in raw_sampler.items() if k not in ("type", "seed")}

    trials = data.get("trials", 100)
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise StudyError(f"tune.trials: must be a whole number >= 1, but got {trials!r}")
    batch = data.get("batch", 8)
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise StudyError(f"tune.batch: must be a whole number >= 1, but got {batch!r}")
    return TuneSpec(
        objectives=tuple(objectives),
        constraints=constraints,
        sampler=SamplerSpec(type=kind, seed=seed, options=options or None),
        trials=trials,
        aggregate=parse_aggregate(data.get("aggregate", "worst")),
        batch=batch,
    )
