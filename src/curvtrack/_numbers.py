"""What counts as a number where curvtrack takes one from Python code: a real number (numpy's
scalars included), never a bool (``True`` is an int to Python, but no length or limit)."""

from __future__ import annotations

import math
import numbers

__all__ = [
    "MAX_LENGTH",
    "MIN_LENGTH",
    "beyond",
    "is_number",
    "is_whole_number",
    "require_length",
    "require_numbers",
]

#: The lengths (mm) an arm's link, a circle's radius or a line may have: a micrometre to a
#: thousand kilometres. Far outside them the arithmetic of a run (squares of lengths, the
#: cube of the pole's distance) overflows or underflows, and a run ends in an
#: OverflowError or a division by zero, or reports a path of 0 mm.
MIN_LENGTH = 1e-3
MAX_LENGTH = 1e9


def is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def is_whole_number(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def require_numbers(**values: object) -> None:
    """Raise ``TypeError`` naming the first keyword whose value is not :func:`is_number`."""
    for key, value in values.items():
        if not is_number(value):
            raise TypeError(f"`{key}` must be a number, but got {key}={value!r}.")


def require_length(key: str, value: float) -> None:
    """Raise ``ValueError`` when ``value`` (mm, a number) is not a finite positive length
    within [:data:`MIN_LENGTH`, :data:`MAX_LENGTH`]."""
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"`{key} > 0` must hold, but got {key}={value!r}.")
    if not MIN_LENGTH <= value <= MAX_LENGTH:
        raise ValueError(f"`0.001 <= {key} <= 1e9` must hold (mm), but got {key}={value!r}.")


def beyond(value: float, limit: float, digits: int = 6) -> str:
    """``value`` written with ``digits`` significant digits, or more where fewer would read
    as the ``limit`` it is compared with: ``10.0000004`` against a limit of 10 reads
    ``10.0000004``, not ``10``."""
    for width in range(digits, 18):
        text = f"{value:.{width}g}"
        if float(text) != limit:
            return text
    return repr(value)
