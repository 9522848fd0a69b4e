"""Designs of a parameter study: which settings to run.

A parameter is varied by its dotted config key and given as a list (categorical) or a
range. A design turns the parameters into points, each a mapping from dotted key to value:

* ``grid``: the Cartesian product; a range needs ``num`` (evenly or log-spaced) or ``step``;
* ``random``, ``sobol``, ``lhs``: ``samples`` points from a seeded generator (scipy's
  ``qmc`` for Sobol and Latin hypercube); ranges are continuous, lists are categorical;
* ``list``: explicit runs.
"""

from __future__ import annotations

import itertools
import math
import sys
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, cast

import numpy as np

__all__ = [
    "MAX_RUNS",
    "Categorical",
    "Design",
    "GridDesign",
    "ListDesign",
    "Parameter",
    "QMCDesign",
    "RandomDesign",
    "Range",
    "StudyError",
    "WorkerLost",
    "unknown_keys",
]

Value = float | int | str | bool


class StudyError(ValueError):
    """A study file is invalid; the message is one line naming the key and the value."""


class WorkerLost(RuntimeError):
    """A sweep's worker process ended abruptly (killed, out of memory): not the study's
    fault. Here, beside :class:`StudyError`, so that the command line can catch it
    without importing the engine."""


def unknown_keys(data: Mapping[Any, Any], valid: Iterable[str]) -> list[Any]:
    """The keys of ``data`` not in ``valid``, in the file's order (a YAML key may be a
    number as well as a text, so they are not sorted)."""
    allowed = set(valid)
    return [key for key in data if key not in allowed]


@dataclass(frozen=True, kw_only=True)
class Categorical:
    """A parameter taking one of listed values."""

    name: str
    values: tuple[Value, ...]

    def __post_init__(self) -> None:
        if not self.values:
            raise StudyError(f"parameters.{self.name}: the list of values is empty")

    def grid(self) -> list[Value]:
        return list(self.values)

    def grid_size(self) -> int:
        return len(self.values)

    def from_unit(self, u: float) -> Value:
        return self.from_units(np.array([u]))[0]

    def from_units(self, units: np.ndarray) -> list[Value]:
        """The value at each point of ``[0, 1)``: ``values[min(int(u * n), n - 1)]``."""
        n = len(self.values)
        index = np.minimum((units * n).astype(np.int64), n - 1)
        return [self.values[k] for k in index.tolist()]


#: The most steps a range's `step` may cut it into: past this the values are rounding.
_MAX_STEPS_IN_RANGE = 1e15


@dataclass(frozen=True, kw_only=True)
class Range:
    """A numeric parameter in ``[low, high]``, log-spaced if ``log``, quantised by ``step``."""

    name: str
    low: float
    high: float
    log: bool = False
    num: int | None = None
    step: float | None = None
    integer: bool = False

    def __post_init__(self) -> None:
        where = f"parameters.{self.name}"
        low, high = self.low, self.high
        if not (math.isfinite(low) and math.isfinite(high)):
            raise StudyError(f"{where}: `low` and `high` must be finite, but got ({low=}, {high=})")
        if low > high:
            raise StudyError(f"{where}: `low <= high` must hold, but got ({low=}, {high=})")
        if not math.isfinite(high - low):
            # Its values, low + u (high - low), would be infinite or NaN.
            raise StudyError(f"{where}: `high - low` must be finite, but got ({low=}, {high=})")
        if self.log and low <= 0:
            raise StudyError(f"{where}: a log range needs `low > 0`, but got ({low=}, {high=})")
        if self.num is not None and self.num < 1:
            raise StudyError(f"{where}: `num >= 1` must hold, but got num={self.num}")
        if self.step is not None:
            if not (math.isfinite(self.step) and self.step > 0):
                raise StudyError(
                    f"{where}: `step` must be a finite number > 0, but got step={self.step}"
                )
            if self.num is not None:
                raise StudyError(f"{where}: give `num` or `step`, not both")
            if self.log:
                raise StudyError(f"{where}: `step` cannot be used with `log: true`")
            if (high - low) / self.step > _MAX_STEPS_IN_RANGE:
                # Its values could not be counted (a sampled design's quantisation overflowed,
                # Optuna's decimal arithmetic failed); a grid of them would be far too large.
                raise StudyError(
                    f"{where}: `step >= (high - low) / 1e15` must hold, but got "
                    f"({low=}, {high=}, step={self.step})"
                )
        if self.integer and not all(
            v is None or float(v).is_integer() for v in (low, high, self.step)
        ):
            # Else the ends and the step are rounded (an Optuna range would truncate them).
            raise StudyError(
                f"{where}: an integer range (`int: true`) needs whole-number `low`, `high` "
                f"and `step`, but got ({low=}, {high=}, step={self.step})"
            )

    def _cast(self, value: float) -> Value:
        if self.integer:
            return round(value)
        # Round away float noise so that equal settings hash equally across designs.
        return float(f"{value:.12g}")

    def grid_size(self) -> int | None:
        """How many values :meth:`grid` gives at most (fewer where the cast makes two
        equal), without making them; None without `num` or `step` (no grid)."""
        if self.step is not None:
            # A step too small for the span's floats counts as 2**62 values, more than any
            # study may have (the float itself may be infinite).
            return math.floor(min((self.high - self.low) / self.step + 1e-9, 2.0**62)) + 1
        return self.num

    def grid(self) -> list[Value]:
        if self.step is not None:
            count = self.grid_size()
            assert count is not None
            values = [self.low + k * self.step for k in range(count)]
        elif self.num is not None:
            space = np.geomspace if self.log else np.linspace
            values = [float(v) for v in space(self.low, self.high, self.num)]
        else:
            raise StudyError(
                f"parameters.{self.name}: a grid needs `num` or `step` for a range, "
                f"but got neither (low={self.low}, high={self.high})"
            )
        out: list[Value] = []
        for v in values:
            cast = self._cast(v)
            if cast not in out:
                out.append(cast)
        return out

    def from_unit(self, u: float) -> Value:
        return self.from_units(np.array([u]))[0]

    def from_units(self, units: np.ndarray) -> list[Value]:
        """The value at each point of ``[0, 1]``: ``low + u (high - low)`` (of the logs,
        when ``log``), on the ``step`` grid when there is one, cast as :meth:`grid` casts.

        Array arithmetic where it is IEEE's (the same bits as one value at a time),
        ``math.exp`` for the exponential (numpy's may differ in the last bit).
        """
        if self.log:
            lo = math.log(self.low)
            inner = lo + units * (math.log(self.high) - lo)
            values = np.array([math.exp(v) for v in inner.tolist()])
        else:
            values = self.low + units * (self.high - self.low)
        size = self.grid_size()
        if self.step is not None and size is not None:
            # np.rint rounds half to even, as round() does; the last step is the grid's.
            values = self.low + np.minimum(np.rint((values - self.low) / self.step), size - 1) * (
                self.step
            )
        if self.integer:
            return [round(v) for v in values.tolist()]
        # Round away float noise so that equal settings hash equally across designs.
        return cast(list[Value], round_significant(values))


Parameter = Categorical | Range

#: The powers of ten that are floats exactly (``10**22`` is the last).
_POW10 = np.array([float(10**k) for k in range(23)])


def round_significant(values: np.ndarray) -> list[float]:
    """``[float(f"{v:.12g}") for v in values]`` (each value rounded to 12 significant
    digits), the same bits, a few times faster for many values.

    A value's 12 digits are ``m = rint(v * 10**s)`` with ``s = 11 - floor(log10|v|)``,
    and its rounded value is ``m / 10**s``: a correctly rounded quotient of two exact
    floats, so the nearest float to ``m`` times ``10**-s``, as parsing the text gives.
    The product ``v * 10**s`` (below 1e12) is off from its exact value by at most 6e-5,
    which can change the rounding only near half a unit, so a value within 1e-3 of half
    a unit, outside 1e-11 <= |v| < 1e12, at the edge of its decade, zero or not finite
    takes the text route (about one value in 500).
    """
    with np.errstate(all="ignore"):
        size = np.abs(values)
        shift = 11.0 - np.floor(np.log10(size))
        fast = np.isfinite(shift) & (shift >= 0) & (shift <= 22)
        scale = _POW10[np.where(fast, shift, 0).astype(np.intp)]
        scaled = values * scale
        digits = np.rint(scaled)
        fast &= (np.abs(scaled) >= 1e11 + 1) & (np.abs(scaled) < 1e12 - 1)
        fast &= np.abs(np.abs(scaled - np.trunc(scaled)) - 0.5) > 1e-3
        rounded: list[float] = (digits / scale).tolist()
    if not fast.all():
        for j in np.flatnonzero(~fast).tolist():
            rounded[j] = float(f"{float(values[j]):.12g}")
    return rounded


def check_varied_keys(keys: Sequence[str], prefix: str) -> None:
    """The keys a study varies together (its parameters, or one run of a list design):
    dotted keys, not ``path`` whole (the results table's ``path`` column names the path
    each run took; whole paths are the study's ``paths``), and none inside another, which
    would replace it or be replaced by it as the keys happen to be ordered. ``prefix``
    and a key name it in the study file (``parameters.``, ``design.runs[0].``)."""
    from curvtrack.config import dotted_key_problem, overlapping_keys

    for key in keys:
        problem = dotted_key_problem(key)
        if problem is not None:
            raise StudyError(f"{prefix}{key}: {problem}")
        if key == "path":
            raise StudyError(
                f"{prefix}{key}: a whole path is not a varied key (the table's `path` column "
                "names each run's path); list the paths under `paths:`, or vary keys inside "
                "one, such as path.radius"
            )
    overlap = overlapping_keys(keys)
    if overlap is not None:
        outer, inner = overlap
        raise StudyError(
            f"{prefix}{inner}: lies inside {prefix}{outer}, and one would replace the other"
        )


def parse_parameter(name: str, spec: Any) -> Parameter:
    """A parameter from its study-file form: a list, or a mapping with ``low`` and ``high``."""
    # Here, not at the top: the store imports this module, and needs no config (pydantic).
    from curvtrack.config import dotted_key_problem

    where = f"parameters.{name}"
    problem = dotted_key_problem(name)
    if problem is not None:
        raise StudyError(f"{where}: {problem}")
    if isinstance(spec, list):
        for v in spec:
            if not isinstance(v, int | float | str | bool) or (
                isinstance(v, float) and not math.isfinite(v)
            ):
                raise StudyError(
                    f"{where}: values must be finite numbers or strings, but got {v!r}"
                )
        return Categorical(name=name, values=tuple(spec))
    if isinstance(spec, Mapping):
        allowed = {"low", "high", "log", "num", "step", "int"}
        unknown = unknown_keys(spec, allowed)
        if unknown:
            raise StudyError(
                f"{where}: unknown key {unknown[0]!r}; valid keys: {', '.join(sorted(allowed))}"
            )
        for key in ("low", "high"):
            if key not in spec:
                raise StudyError(f"{where}: a range needs `{key}`, but got {dict(spec)!r}")
            v = spec[key]
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise StudyError(f"{where}.{key}: must be a number, but got {v!r}")
        for key, kind, words in (
            ("log", bool, "true or false"),
            ("int", bool, "true or false"),
            ("num", int, "a whole number"),
            ("step", int | float, "a number"),
        ):
            if key in spec and (
                not isinstance(spec[key], kind)
                or (kind is not bool and isinstance(spec[key], bool))
            ):
                raise StudyError(f"{where}.{key}: must be {words}, but got {spec[key]!r}")
        for key in ("low", "high", "step"):
            v = spec.get(key)
            if isinstance(v, int) and not -_FLOAT_MAX <= v <= _FLOAT_MAX:
                raise StudyError(
                    f"{where}.{key}: must be within the floats' range (about 1.8e308), but got "
                    f"an integer of {len(str(abs(v)))} digits"
                )
        return Range(
            name=name,
            low=float(spec["low"]),
            high=float(spec["high"]),
            log=bool(spec.get("log", False)),
            num=spec.get("num"),
            step=None if spec.get("step") is None else float(spec["step"]),
            integer=bool(spec.get("int", False)),
        )
    raise StudyError(
        f"{where}: must be a list of values or a range {{low, high, ...}}, but got {spec!r}"
    )


#: The largest finite float: an integer past it has no float.
_FLOAT_MAX = sys.float_info.max


class Design(ABC):
    """A strategy that turns parameters into the points of a study."""

    @abstractmethod
    def points(self, parameters: Sequence[Parameter]) -> list[dict[str, Value]]: ...

    @abstractmethod
    def size_problem(self, parameters: Sequence[Parameter], paths: int) -> str | None:
        """Why the study's runs, its points on each of ``paths`` paths, would be more than
        :data:`MAX_RUNS`, counted without making the points; None when they are not (or
        cannot be counted yet: a range without a grid, an error :meth:`points` reports)."""

    @property
    def seed(self) -> int | None:
        return None

    #: Whether every point has the parameters' names as its keys, in their order (a list
    #: design's runs set keys of their own).
    keys_are_parameters: ClassVar[bool] = True


#: The most runs a study may have. A sweep keeps every run's summary row in memory, some
#: 3.5 kB a run (its config text, id and metrics): about 17 GB at this limit. A design past
#: it is a slip (a `num` of 1e9), which would fill the memory before the first run.
MAX_RUNS = 5_000_000


def _on_paths(paths: int) -> str:
    return "on 1 path" if paths == 1 else f"on {paths} paths"


def _too_many(key: str, runs: int, what: str) -> str | None:
    if runs <= MAX_RUNS:
        return None
    return (
        f"{key}: the study would have {runs:,} runs ({what}), more than the {MAX_RUNS:,} a "
        "sweep holds (it keeps every run's summary row in memory, some 3.5 kB a run); "
        "split it into several studies"
    )


@dataclass(frozen=True, kw_only=True)
class GridDesign(Design):
    def points(self, parameters: Sequence[Parameter]) -> list[dict[str, Value]]:
        names = [p.name for p in parameters]
        axes = [p.grid() for p in parameters]
        return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes)]

    def size_problem(self, parameters: Sequence[Parameter], paths: int) -> str | None:
        sizes = [p.grid_size() for p in parameters]
        known = [size for size in sizes if size is not None]
        if len(known) < len(sizes):
            return None
        counts = ", ".join(f"{p.name} {size:,}" for p, size in zip(parameters, known, strict=True))
        what = f"a grid of {counts} values, {_on_paths(paths)}"
        return _too_many("parameters", math.prod(known) * paths, what)


@dataclass(frozen=True, kw_only=True)
class _SampledDesign(Design):
    samples: int
    seed_value: int = 0

    def __post_init__(self) -> None:
        if self.samples < 1:
            raise StudyError(f"design.samples: `samples >= 1` must hold, but got {self.samples}")

    @property
    def seed(self) -> int | None:
        return self.seed_value

    def size_problem(self, parameters: Sequence[Parameter], paths: int) -> str | None:
        what = f"{self.samples:,} samples {_on_paths(paths)}"
        return _too_many("design.samples", self.samples * paths, what)

    @abstractmethod
    def _unit(self, dim: int) -> np.ndarray: ...

    def points(self, parameters: Sequence[Parameter]) -> list[dict[str, Value]]:
        if not parameters:
            raise StudyError("parameters: a sampled design needs at least one parameter")
        unit = self._unit(len(parameters))
        names = [p.name for p in parameters]
        columns = [p.from_units(unit[:, j]) for j, p in enumerate(parameters)]
        return _points_of(names, columns)


def _points_of(names: list[str], columns: list[list[Value]]) -> list[dict[str, Value]]:
    """The points of ``columns`` (one a name, a value a point), as mappings: for up to
    three names by a dict display, three times as fast as ``dict(zip(...))`` a point,
    and a design may have 100k points."""
    if len(names) == 1:
        (a,) = names
        return [{a: x} for x in columns[0]]
    if len(names) == 2:
        a, b = names
        return [{a: x, b: y} for x, y in zip(*columns, strict=True)]
    if len(names) == 3:
        a, b, c = names
        return [{a: x, b: y, c: z} for x, y, z in zip(*columns, strict=True)]
    return list(map(dict, map(zip, itertools.repeat(names), zip(*columns, strict=True))))


@dataclass(frozen=True, kw_only=True)
class RandomDesign(_SampledDesign):
    def _unit(self, dim: int) -> np.ndarray:
        return np.random.default_rng(self.seed_value).random((self.samples, dim))


@dataclass(frozen=True, kw_only=True)
class QMCDesign(_SampledDesign):
    """Scrambled Sobol or Latin hypercube sampling."""

    method: str = "sobol"

    def _unit(self, dim: int) -> np.ndarray:
        from scipy.stats import qmc

        rng = np.random.default_rng(self.seed_value)
        engine: qmc.QMCEngine
        if self.method == "sobol":
            engine = qmc.Sobol(dim, scramble=True, rng=rng)
        else:
            engine = qmc.LatinHypercube(dim, rng=rng)
        return np.asarray(engine.random(self.samples))


@dataclass(frozen=True, kw_only=True)
class ListDesign(Design):
    runs: tuple[Mapping[str, Value], ...]
    keys_are_parameters = False

    def __post_init__(self) -> None:
        if not self.runs:
            raise StudyError("design.runs: a list design needs at least one run, but got []")

    def points(self, parameters: Sequence[Parameter]) -> list[dict[str, Value]]:
        return [dict(run) for run in self.runs]

    def size_problem(self, parameters: Sequence[Parameter], paths: int) -> str | None:
        what = f"{len(self.runs):,} listed {_on_paths(paths)}"
        return _too_many("design.runs", len(self.runs) * paths, what)


def parse_design(spec: Any) -> Design:
    """A design from its study-file form, e.g. ``{type: sobol, samples: 256, seed: 1}``."""
    if not isinstance(spec, Mapping) or "type" not in spec:
        raise StudyError(f"design: must be a mapping with a `type`, but got {spec!r}")
    kind = spec["type"]
    keys: dict[str, set[str]] = {
        "grid": {"type"},
        "random": {"type", "samples", "seed"},
        "sobol": {"type", "samples", "seed"},
        "lhs": {"type", "samples", "seed"},
        "list": {"type", "runs"},
    }
    if not isinstance(kind, str) or kind not in keys:
        raise StudyError(f"design.type: unknown design {kind!r}; valid types: {', '.join(keys)}")
    unknown = unknown_keys(spec, keys[kind])
    if unknown:
        raise StudyError(
            f"design: unknown key {unknown[0]!r} for type {kind}; "
            f"valid keys: {', '.join(sorted(keys[kind]))}"
        )
    if kind == "grid":
        return GridDesign()
    if kind == "list":
        runs = spec.get("runs")
        if not isinstance(runs, list) or not all(isinstance(r, Mapping) for r in runs):
            raise StudyError(f"design.runs: must be a list of mappings, but got {runs!r}")
        for k, run in enumerate(runs):
            for key in run:
                if not isinstance(key, str):
                    raise StudyError(
                        f"design.runs[{k}]: keys must be dotted config keys (text), but got {key!r}"
                    )
                value = run[key]
                if isinstance(value, float) and not math.isfinite(value):
                    # As a parameter's values: the run would only fail.
                    raise StudyError(f"design.runs[{k}].{key}: must be finite, but got {value!r}")
            check_varied_keys(list(run), f"design.runs[{k}].")
        return ListDesign(runs=tuple(runs))
    if "samples" not in spec:
        raise StudyError(f"design.samples: required key missing for type {kind}")
    samples, seed = spec.get("samples"), spec.get("seed", 0)
    for key, value in (("samples", samples), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int):
            raise StudyError(f"design.{key}: must be an integer, but got {value!r}")
    assert isinstance(samples, int)
    assert isinstance(seed, int)
    if seed < 0:
        # numpy's generators take non-negative seeds only.
        raise StudyError(f"design.seed: `seed >= 0` must hold, but got seed={seed}")
    if kind == "random":
        return RandomDesign(samples=samples, seed_value=seed)
    return QMCDesign(samples=samples, seed_value=seed, method=kind)
