"""What counts as a number where curvtrack takes one from Python code: a real number (numpy's
scalars included), never a bool (``True`` is an int to Python, but no length or limit)."""

from __future__ import annotations

import numbers

__all__ = ["is_number", "is_whole_number", "require_numbers"]


def is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def is_whole_number(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def require_numbers(**values: object) -> None:
    """Raise ``TypeError`` naming the first keyword whose value is not :func:`is_number`."""
    for key, value in values.items():
        if not is_number(value):
            raise TypeError(f"`{key}` must be a number, but got {key}={value!r}.")
