"""Tracker settings: every parameter of the paper's Table 1 and every choice it leaves open."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from enum import StrEnum
from typing import TYPE_CHECKING, Any

from curvtrack._numbers import MAX_LENGTH, is_whole_number, require_numbers

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "ApproachTangent",
    "Driving",
    "StepRuleMeasure",
    "TangentEstimate",
    "TrackerSettings",
    "choices_of",
    "is_uniform",
    "setting_problem",
    "valid_settings",
]


class Driving(StrEnum):
    """The driving variable: the control variable that is incremented."""

    LAMBDA = "lambda"
    MU = "mu"

    @property
    def other(self) -> Driving:
        return Driving.MU if self is Driving.LAMBDA else Driving.LAMBDA


class ApproachTangent(StrEnum):
    """Corrected tangent at a correction point where C already heads towards the path.

    The paper: "the tangent direction is not corrected even if the position error is
    exceeded". ``current`` keeps the present direction of motion of C; ``desired`` uses
    the desired tangent at E. (Open choice 1 of the notes.)
    """

    CURRENT = "current"
    DESIRED = "desired"


class StepRuleMeasure(StrEnum):
    """What "curvature" and "rate of change of curvature" mean in the step-size rule.

    ``geometric``: the signed curvature kappa (1/mm) and d(kappa)/ds (1/mm^2) of the desired
    path at E. ``curvature_only``: kappa alone, the rate limit unused. (Open choice 2.)
    """

    GEOMETRIC = "geometric"
    CURVATURE_ONLY = "curvature_only"


class TangentEstimate(StrEnum):
    """How the direction of motion of C, and so the tangential error, is measured.

    ``taylor``: the derivative of the active Taylor coordination at the current cumulative
    increment. ``chord``: the chord from the previous position of C. (Open choice 5.)
    """

    TAYLOR = "taylor"
    CHORD = "chord"


@dataclass(frozen=True, kw_only=True, slots=True)
class TrackerSettings:
    """Parameters of the tracking algorithm (defaults: the paper's Table 1).

    Lengths are in mm, angles in degrees, curvature in 1/mm, its rate in 1/mm^2.
    """

    position_error_limit: float = 10.0
    tangential_error_limit_deg: float = 5.0
    speed_ratio_limit: float = 25.0
    increment_large_deg: float = 1.5
    increment_small_deg: float = 0.5
    curvature_limit: float = 0.0015
    curvature_rate_limit: float = 0.0015
    theta_gain: float = 0.5
    max_steps: int = 5000
    # The choices the paper leaves open.
    initial_driving: Driving = Driving.LAMBDA
    approach_tangent: ApproachTangent = ApproachTangent.CURRENT
    step_rule_measure: StepRuleMeasure = StepRuleMeasure.GEOMETRIC
    step_rule_lookahead: float = 0.0
    tangent_estimate: TangentEstimate = TangentEstimate.TAYLOR
    boundary_margin: float = 0.1

    def __post_init__(self) -> None:
        require_numbers(**{key: getattr(self, key) for key in (*_POSITIVE, *_NON_NEGATIVE)})
        for key in _POSITIVE:
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"`{key} > 0` must hold, but got {key}={value!r}.")
        for key in _NON_NEGATIVE:
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"`{key} >= 0` must hold, but got {key}={value!r}.")
        for key, (upper, unit) in _UPPER.items():
            value = getattr(self, key)
            if value > upper:
                bound = f"{upper:g}".replace("e+0", "e")  # 1e9, not 1e+09
                raise ValueError(f"`{key} <= {bound}` must hold ({unit}), but got {key}={value!r}.")
        steps = self.max_steps
        if not is_whole_number(steps):
            raise TypeError(f"`max_steps` must be a whole number, but got max_steps={steps!r}.")
        if not 1 <= steps <= MAX_STEPS:
            raise ValueError(
                f"`1 <= max_steps <= {MAX_STEPS}` must hold, but got max_steps={steps!r}."
            )
        object.__setattr__(self, "max_steps", int(steps))
        if self.increment_small_deg > self.increment_large_deg:
            raise ValueError(
                "`increment_small_deg <= increment_large_deg` must hold, but got "
                f"(increment_small_deg={self.increment_small_deg!r}, "
                f"increment_large_deg={self.increment_large_deg!r})."
            )
        # Coerce strings to the enums so that configs may pass plain names.
        for f in fields(self):
            if f.name in _ENUMS:
                kind, value = _ENUMS[f.name], getattr(self, f.name)
                try:
                    object.__setattr__(self, f.name, kind(value))
                except ValueError:
                    choices = ", ".join(m.value for m in kind)
                    raise ValueError(
                        f"`{f.name}` must be one of {choices}, but got {f.name}={value!r}."
                    ) from None


#: The most steps a run may take: far more than any run needs (a step is some 10 us in
#: the fast engine, so this is hours), and a count both engines hold exactly (the fast
#: engine's settings are a row of floats, its counters 64-bit integers).
MAX_STEPS = 1_000_000_000

_POSITIVE = (
    "position_error_limit",
    "tangential_error_limit_deg",
    "speed_ratio_limit",
    "increment_large_deg",
    "increment_small_deg",
    "curvature_limit",
    "curvature_rate_limit",
    "theta_gain",
)
_NON_NEGATIVE = ("step_rule_lookahead", "boundary_margin")
#: Upper bounds, and their units. Lengths: the scale every length of a config keeps to
#: (a limit of 1e308 mm overflowed the overshoot to -inf). Angles: a tangential error is
#: at most 180 degrees, and a larger increment of a joint turns it past where it was.
_UPPER = {
    "position_error_limit": (MAX_LENGTH, "mm"),
    "step_rule_lookahead": (MAX_LENGTH, "mm"),
    "boundary_margin": (MAX_LENGTH, "mm"),
    "tangential_error_limit_deg": (180.0, "degrees"),
    "increment_large_deg": (180.0, "degrees"),
    "increment_small_deg": (180.0, "degrees"),
    # theta_new = gain * theta_cr, a part of the tangential error: a gain of 1e308 overflowed
    # the corrected tangent's angle to inf, and past 1 the correction turns C further from
    # the desired tangent than it was.
    "theta_gain": (1.0, "a fraction of the tangential error"),
}


def valid_settings(columns: Mapping[str, Sequence[Any]]) -> np.ndarray:
    """Which rows of a table of tracker values (one column a field, every field, numbers
    of the field's type and open choices among their names) :class:`TrackerSettings`
    accepts: its checks, a column at a time, for a sweep's many settings."""
    import numpy as np

    def column(key: str) -> np.ndarray:
        values = columns[key]
        # A key the sweep does not vary: its one value, checked once (broadcast).
        return np.asarray(values[:1] if is_uniform(values) else values, dtype=float)

    with np.errstate(invalid="ignore"):
        ok = np.ones(len(columns["position_error_limit"]), dtype=bool)
        for key in _POSITIVE:
            values = column(key)
            ok &= np.isfinite(values) & (values > 0)
        for key in _NON_NEGATIVE:
            values = column(key)
            ok &= np.isfinite(values) & (values >= 0)
        for key, (upper, _) in _UPPER.items():
            ok &= column(key) <= upper
        steps = column("max_steps")
        ok &= (steps >= 1) & (steps <= MAX_STEPS)
        ok &= column("increment_small_deg") <= column("increment_large_deg")
    for key, enum in _ENUMS.items():
        names = {str(e.value) for e in enum}
        choices = columns[key]
        if is_uniform(choices):
            ok &= str(choices[0]) in names
        else:
            ok &= np.array([str(v) in names for v in choices], dtype=bool)
    return ok


def is_uniform(column: Sequence[Any]) -> bool:
    """Whether ``column`` (a list or tuple; other sequences count as not) has one value
    in every row, equal to its first, as a key the sweep does not vary has: a table of
    settings then takes that value once. By ``list.count``, which compares identical
    objects without calling ``==``: a few microseconds for a thousand rows."""
    if not isinstance(column, list | tuple) or not column:
        return False
    return column.count(column[0]) == len(column)


_ENUMS: dict[str, type[StrEnum]] = {
    "initial_driving": Driving,
    "approach_tangent": ApproachTangent,
    "step_rule_measure": StepRuleMeasure,
    "tangent_estimate": TangentEstimate,
}


def choices_of(key: str) -> tuple[str, ...] | None:
    """The names a setting takes when it is an open choice (``initial_driving``, ...);
    None for a number."""
    enum = _ENUMS.get(key)
    return None if enum is None else tuple(str(e.value) for e in enum)


#: The settings that bound another, at a value that bounds nothing: a setting's own checks
#: are then the only ones that can fail.
_UNBOUNDING = {
    "increment_small_deg": {"increment_large_deg": 180.0},
    "increment_large_deg": {"increment_small_deg": math.ulp(0.0)},
}


def setting_problem(key: str, value: Any) -> str | None:
    """Why ``value`` can be the setting ``key`` in no run, whatever the other settings:
    its type or its own bounds (the message :class:`TrackerSettings` gives); None when it
    can be. A study refuses such a value before it runs; the checks between settings
    (``increment_small_deg <= increment_large_deg``) are left to each run."""
    try:
        TrackerSettings(**{**_UNBOUNDING.get(key, {}), key: value})
    except (TypeError, ValueError) as exc:
        return str(exc)
    return None
