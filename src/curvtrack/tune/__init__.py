"""Tuning with Optuna: find tracker settings for a path, under hard accuracy limits.

:func:`tune` runs the ``tune`` section of a study file and returns a
:class:`~curvtrack.tune.engine.TuneOutcome`; the pieces: :mod:`~.spec` (the section),
:mod:`~.samplers`, :mod:`~.engine` (trials, storage, workers), :mod:`~.report` (outputs),
:mod:`~.plots` and :mod:`~.autotune` (the one-command form for a new path).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from curvtrack.sweep.study import Study
    from curvtrack.tune.engine import TuneOutcome

__all__ = ["tune"]


def tune(
    study: Study | str | Path,
    *,
    trials: int | None = None,
    workers: int = 1,
    storage: str | None = None,
    out: str | Path | None = None,
    plot: bool = True,
    progress: bool = False,
) -> TuneOutcome:
    """Run (or resume) the tuning of ``study``; write its outputs into ``out``."""
    from curvtrack._cpus import require_workers
    from curvtrack._numbers import is_whole_number
    from curvtrack._signals import InterruptHeld
    from curvtrack.config import require_file_path
    from curvtrack.sweep.study import Study, load_study
    from curvtrack.tune.engine import Tuner, run_workers
    from curvtrack.tune.report import collect, write_outputs

    # Checked before the study's folders are made.
    if trials is not None:
        if not is_whole_number(trials):
            raise TypeError(f"`trials` must be a whole number, but got {trials=!r}.")
        if trials < 1:
            raise ValueError(f"`trials >= 1` must hold, but got {trials=!r}.")
    workers = require_workers(workers)
    if not isinstance(study, Study):
        study = load_study(require_file_path("study", study))
    folder = Path("runs") / study.name if out is None else Path(out)
    tuner = Tuner(study, out=folder, storage=storage)
    count = tuner.spec.trials if trials is None else trials
    try:
        told = run_workers(tuner, trials=count, workers=workers, progress=progress)
    except KeyboardInterrupt:
        # Every trial told so far is in the storage; write the outputs of those, then stop
        # (Ctrl-C again meanwhile is held: it lost the tables half written).
        with InterruptHeld():
            write_outputs(collect(tuner), tuner, plot=False)
        raise
    outcome = collect(tuner, told)
    write_outputs(outcome, tuner, plot=plot)
    return outcome
