"""Validation shared by the path constructors: a wrong argument is an error that names it,
not an error from deep inside (``too many values to unpack``) or a path of NaNs."""

from __future__ import annotations

import math

from curvtrack._numbers import is_number

__all__ = ["as_point", "require_finite"]


def require_finite(**values: float | tuple[float, ...]) -> None:
    """Raise ``ValueError`` naming the first keyword whose value holds a non-finite number."""
    for key, value in values.items():
        numbers = value if isinstance(value, tuple) else (value,)
        if not all(math.isfinite(v) for v in numbers):
            raise ValueError(f"`{key}` must be finite, but got {key}={value!r}.")


def as_point(key: str, value: object) -> tuple[float, float]:
    """``value`` (a tuple, a list or an array of two numbers) as the point ``(x, y)`` in mm;
    anything else is a ``TypeError`` naming ``key``."""
    try:
        x, y = value  # type: ignore[misc]
    except (TypeError, ValueError):
        x = y = None
    if isinstance(value, str | bytes) or not (is_number(x) and is_number(y)):
        raise TypeError(
            f"`{key}` must be a point (x, y) of two numbers (mm), but got {key}={value!r}."
        )
    return float(x), float(y)  # type: ignore[arg-type]
