"""The CPUs this process may use, and how many workers a command may start on them."""

from __future__ import annotations

import os

from curvtrack._numbers import is_whole_number

__all__ = ["WORKERS_PER_CPU", "available_cpus", "limit_reason", "max_workers", "require_workers"]

#: The most workers a sweep or a tuning may start for each CPU it may use. A worker is a
#: CPU-bound thread or process: past the CPUs more of them add no speed, and each worker
#: process holds an interpreter of its own with numpy and the compiled loop, so a mistyped
#: count (``--workers 2000``) would fill the memory before it did any good.
WORKERS_PER_CPU = 8


def available_cpus() -> int:
    """The CPUs this process may run on (its affinity, which a container or ``taskset``
    narrows), the default count of workers."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def max_workers() -> int:
    return WORKERS_PER_CPU * available_cpus()


def limit_reason() -> str:
    """Why :func:`max_workers` is what it is, for an error message."""
    return f"{WORKERS_PER_CPU} for each of the {available_cpus()} CPUs this process may use"


def require_workers(workers: object) -> int:
    """``workers`` when it is a whole number from 1 to :func:`max_workers`; else the
    error that says which bound it breaks."""
    if not is_whole_number(workers):
        raise TypeError(f"`workers` must be a whole number, but got {workers=!r}.")
    count: int = int(workers)  # type: ignore[call-overload]
    if count < 1:
        raise ValueError(f"`workers >= 1` must hold, but got {workers=!r}.")
    limit = max_workers()
    if count > limit:
        reason = limit_reason()
        raise ValueError(f"`workers <= {limit}` must hold ({reason}), but got {workers=!r}.")
    return count
