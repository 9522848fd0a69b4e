"""Ctrl-C held while a command stores what it has finished: a second Ctrl-C (or SIGTERM,
which the command line takes as Ctrl-C) in the middle of a table's write lost the table,
or printed a traceback."""

from __future__ import annotations

import signal
import threading
from typing import Any

__all__ = ["InterruptHeld"]


class InterruptHeld:
    """Ctrl-C (SIGINT) held for the block and noted in ``pending``, for the caller to act on
    when the block is done. Only in the main thread, where Python takes signals, and not
    where SIGINT is ignored (a tuning's worker process, whose parent stops it)."""

    def __init__(self) -> None:
        self.pending = False
        self._previous: Any = None

    def _hold(self, signum: int, frame: Any) -> None:
        self.pending = True

    def __enter__(self) -> InterruptHeld:
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGINT)
            if previous is not None and previous is not signal.SIG_IGN:
                self._previous = signal.signal(signal.SIGINT, self._hold)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None
