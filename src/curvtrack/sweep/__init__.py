"""Parameter studies: many tracker runs from one YAML study file.

``curvtrack.sweep.run(study)`` runs a study and returns its results table; the pieces are
split by concern: :mod:`~curvtrack.sweep.designs` (which settings), :mod:`~.study` (the
study file), :mod:`~.engine` (running them in parallel, resumably), :mod:`~.lanes` (the
fast engine's runs as arrays, on threads), :mod:`~.store` (the results on disk) and
:mod:`~.plots` (comparison figures).

The names below load on first use, so that importing one submodule (the plots, say)
does not import pandas and the engine with it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from curvtrack._lazy import attach

if TYPE_CHECKING:
    from curvtrack.sweep.designs import StudyError
    from curvtrack.sweep.engine import SweepOutcome, run, run_study
    from curvtrack.sweep.study import Study, load_study

__all__ = ["Study", "StudyError", "SweepOutcome", "load_study", "run", "run_study"]

_HOMES = {
    "StudyError": "curvtrack.sweep.designs",
    "SweepOutcome": "curvtrack.sweep.engine",
    "run": "curvtrack.sweep.engine",
    "run_study": "curvtrack.sweep.engine",
    "Study": "curvtrack.sweep.study",
    "load_study": "curvtrack.sweep.study",
}

__getattr__, __dir__ = attach(__name__, _HOMES)
