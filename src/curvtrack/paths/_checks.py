"""Validation shared by the path constructors."""

from __future__ import annotations

import math

__all__ = ["require_finite"]


def require_finite(**values: float | tuple[float, ...]) -> None:
    """Raise ``ValueError`` naming the first keyword whose value holds a non-finite number."""
    for key, value in values.items():
        numbers = value if isinstance(value, tuple) else (value,)
        if not all(math.isfinite(v) for v in numbers):
            raise ValueError(f"`{key}` must be finite, but got {key}={value!r}.")
