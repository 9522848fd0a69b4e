"""The fast engine: the tracking loop compiled with numba, for sweeps and tuning.

It runs the same algorithm as :func:`curvtrack.tracker.track`, the reference, operation for
operation (see :mod:`curvtrack._kernel`), and returns the same summary; it keeps no
per-step log. It handles the RR arm on the four path types of :mod:`curvtrack.paths`. A
run it cannot handle (another mechanism or path class, an initial pose the reference
rejects, a step the reference would fail on) is reported as such, never guessed: callers
then run the reference engine, which gives the result or the error.

The first call in a process loads the compiled code from numba's on-disk cache (about a
second), or compiles it when there is none: two to three minutes on a 2-core machine, after
an install or an edit of :mod:`curvtrack._kernel` (see :func:`load_compiled`).
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from curvtrack.mechanisms.rr import RRArm
from curvtrack.paths import CirclePath, LinePath, PolynomialPath, WaypointsPath
from curvtrack.results import TrackSummary, build_summary
from curvtrack.settings import TrackerSettings, is_uniform
from curvtrack.tracker import Termination, reachable_length

if TYPE_CHECKING:
    from curvtrack.mechanisms.base import Mechanism
    from curvtrack.paths.base import DesiredPath

__all__ = [
    "FastPath",
    "encode_path",
    "fast_summaries",
    "kernel_path",
    "load_compiled",
    "run_matrix",
    "settings_matrix",
    "settings_row",
    "summary_columns",
    "supports",
    "trace",
]

_TERMINATIONS = (Termination.PATH_END, Termination.WORKSPACE_BOUNDARY, Termination.MAX_STEPS)

#: Seconds after which :func:`load_compiled` takes the load for a compilation, and says so.
COMPILE_NOTICE_S = 3.0
COMPILE_NOTICE = (
    "compiling the fast engine's loop; the first time after an install this takes about "
    "three minutes, more on a busy machine (numba caches it for the next)"
)


def load_compiled(
    notice: Callable[[str], object] | None = None, after_s: float | None = None
) -> None:
    """Load the compiled loop into this process, by one run on a short line: from numba's
    cache, or by compiling it. ``notice`` is given :data:`COMPILE_NOTICE` when that takes
    more than ``after_s`` seconds (default :data:`COMPILE_NOTICE_S`): a command would
    otherwise sit silent for minutes.

    A sweep's worker processes find the cache this fills, rather than each compiling
    the loop at once (each needing the memory of a compilation)."""
    timer = None
    if notice is not None:
        wait = COMPILE_NOTICE_S if after_s is None else after_s
        timer = threading.Timer(wait, notice, args=(COMPILE_NOTICE,))
        timer.daemon = True
        timer.start()
    try:
        arm = RRArm(l1=500.0, l2=500.0)
        line = LinePath((-50.0, 300.0), (50.0, 300.0))
        lam0, mu0 = arm.inverse(*line.start, 1)
        fast_summaries(arm, line, [settings_row(TrackerSettings(), lam0, mu0)])
    finally:
        if timer is not None:
            timer.cancel()


class FastPath(NamedTuple):
    """A path as the compiled loop reads it (see :mod:`curvtrack._kernel`)."""

    kind: int
    fp: np.ndarray
    hc: np.ndarray
    hl: np.ndarray
    sk: np.ndarray
    sc: np.ndarray
    tk: np.ndarray
    tpx: np.ndarray
    tpy: np.ndarray
    tc: np.ndarray
    kb: np.ndarray


def supports(mechanism: Mechanism, path: DesiredPath) -> bool:
    """Whether the fast engine runs this mechanism on this path (exact classes only: a
    subclass may change what a method computes)."""
    return type(mechanism) is RRArm and type(path) in (
        PolynomialPath,
        CirclePath,
        LinePath,
        WaypointsPath,
    )


def _require_support(mechanism: Mechanism, path: DesiredPath) -> None:
    """A mechanism or path the compiled loop does not model is an error, not a run of the
    wrong geometry (a subclass's own methods would be ignored)."""
    if not supports(mechanism, path):
        raise TypeError(
            "the fast engine runs an RRArm on a PolynomialPath, CirclePath, LinePath or "
            f"WaypointsPath (those classes exactly), but got ({type(mechanism).__name__}, "
            f"{type(path).__name__}); use curvtrack.tracker.track"
        )


def encode_path(path: DesiredPath) -> FastPath:
    """The arrays of a path; kept in the path's memo, since a path does not change."""
    if "fast_path" not in path.memo:
        path.memo["fast_path"] = _encode(path)
    found: FastPath = path.memo["fast_path"]
    return found


def kernel_path(path: DesiredPath) -> tuple[Any, ...]:
    """:func:`encode_path` as a plain tuple, the form the compiled loop is called with: numba
    reads a plain tuple's type in C, a named tuple's in Python (2.3 us a call, against 5.1,
    for a run of some 60 us)."""
    if "kernel_path" not in path.memo:
        path.memo["kernel_path"] = tuple(encode_path(path))
    found: tuple[Any, ...] = path.memo["kernel_path"]
    return found


def _encode(path: DesiredPath) -> FastPath:
    from curvtrack import _kernel as k

    empty1 = np.zeros(2)
    empty2 = np.zeros((1, 8))
    hc = np.zeros((4, 1))
    hl = np.zeros(4, dtype=np.int64)
    sk, sc = empty1, empty2
    if isinstance(path, PolynomialPath):
        kind, own = k.POLYNOMIAL, [path.sigma]
        width = max(len(h) for h in path._horner)
        hc = np.zeros((4, width))
        for j, h in enumerate(path._horner):
            hc[j, : len(h)] = h
            hl[j] = len(h)
    elif isinstance(path, CirclePath):
        kind = k.CIRCLE
        own = [path._cx, path._cy, path.radius, path._theta0, path._dir]
    elif isinstance(path, LinePath):
        kind, own = k.LINE, [path._x0, path._y0, path._tx, path._ty]
    elif isinstance(path, WaypointsPath):
        kind, own = k.WAYPOINTS, []
        sk = np.array(path._spline_knots)
        sc = np.array(path._coefficients, dtype=float).reshape(-1, 8)
    else:  # pragma: no cover - supports() is asked first
        raise TypeError(f"the fast engine cannot run a {type(path).__name__}")
    fp = np.array(
        [
            path.u_start,
            path.u_end,
            1.0 if path.closed else 0.0,
            float(path.table_segments),
            path.seam_tolerance,
            path.convex_margin,
            *own,
        ]
    )
    if kind in (k.POLYNOMIAL, k.WAYPOINTS):
        knots = path._table()[0]
        points = path._table_points()
        tk = np.array(knots)
        tpx = np.array([p[0] for p in points])
        tpy = np.array([p[1] for p in points])
        tc = np.array(path._table()[1])
        kb = np.array(path._curvature_bounds())
    else:
        tk = tpx = tpy = tc = kb = empty1
    return FastPath(kind, fp, hc, hl, sk, sc, tk, tpx, tpy, tc, kb)


def settings_row(
    settings: TrackerSettings | Mapping[str, Any], lam0: float, mu0: float
) -> list[float]:
    """A run's settings and initial pose (radians) as the compiled loop reads them: one
    row of :func:`settings_matrix`.

    ``settings`` is a :class:`TrackerSettings` or the tracker section of a resolved config.
    """
    get: Callable[[str], Any] = (
        settings.__getitem__ if isinstance(settings, Mapping) else settings.__getattribute__
    )
    tracker = {f.name: [get(f.name)] for f in dataclasses.fields(TrackerSettings)}
    row: list[float] = settings_matrix(tracker, lam0, mu0)[0].tolist()
    return row


def settings_matrix(tracker: Mapping[str, Sequence[Any]], lam0: float, mu0: float) -> np.ndarray:
    """:func:`settings_row` for many runs: ``tracker`` has one column of values a tracker
    key (as a resolved config's tracker section has them), the rows are the runs."""
    from curvtrack import _kernel as k

    n = len(tracker["position_error_limit"])
    out = np.empty((n, k.N_SETTINGS))

    # A key the sweep does not vary (as a rule, all but a few) is set once for every row.
    def number(key: str, convert: Callable[[Any], float] | None = None) -> Any:
        column = tracker[key]
        if is_uniform(column):
            return column[0] if convert is None else convert(column[0])
        return column if convert is None else list(map(convert, column))

    def choice(key: str, value: str) -> list[float] | float:
        column = tracker[key]
        if is_uniform(column):
            return 1.0 if str(column[0]) == value else 0.0
        return [1.0 if str(v) == value else 0.0 for v in column]

    out[:, k.S_LIMIT_E] = number("position_error_limit")
    out[:, k.S_LIMIT_T] = number("tangential_error_limit_deg", math.radians)
    out[:, k.S_SPEED_RATIO] = number("speed_ratio_limit")
    out[:, k.S_BIG] = number("increment_large_deg", math.radians)
    out[:, k.S_SMALL] = number("increment_small_deg", math.radians)
    out[:, k.S_CURVATURE] = number("curvature_limit")
    out[:, k.S_RATE] = number("curvature_rate_limit")
    out[:, k.S_GAIN] = number("theta_gain")
    out[:, k.S_MAX_STEPS] = number("max_steps")
    out[:, k.S_MU_FIRST] = choice("initial_driving", "mu")
    out[:, k.S_KEEP_CURRENT] = choice("approach_tangent", "current")
    out[:, k.S_USE_RATE] = choice("step_rule_measure", "geometric")
    out[:, k.S_LOOKAHEAD] = number("step_rule_lookahead")
    out[:, k.S_CHORD] = choice("tangent_estimate", "chord")
    out[:, k.S_BOUNDARY] = number("boundary_margin")
    out[:, k.S_LAM0] = lam0
    out[:, k.S_MU0] = mu0
    return out


def run_matrix(
    arm: RRArm,
    path: DesiredPath,
    settings: np.ndarray,
    entering: Callable[[], object] | None = None,
) -> np.ndarray:
    """The compiled loop on every row of a :func:`settings_matrix`: one row of outcomes a
    run (``_kernel.R_*``). It holds no lock, so threads run it in parallel. ``entering``
    is called last before the loop starts (see ``sweep.lanes``)."""
    from curvtrack import _kernel as k

    _require_support(arm, path)
    out = np.zeros((len(settings), k.N_RESULTS))
    encoded, l1, l2 = kernel_path(path), float(arm.l1), float(arm.l2)
    if entering is not None:
        entering()
    k.track_many(encoded, l1, l2, settings, out, _NO_TRACE)
    return out


_NO_TRACE = np.zeros((0, 4))


def summary_columns(
    arm: RRArm, path: DesiredPath, settings: np.ndarray, out: np.ndarray
) -> dict[str, Any]:
    """The summaries of :func:`run_matrix`'s runs, one array a
    :class:`~curvtrack.results.TrackSummary` field; only meaningful for the rows whose
    status is ``OK`` (the others are left to the reference)."""
    names = [str(t) for t in _TERMINATIONS]
    # A run left to the reference logged nothing: its row divides by zero, and is not used.
    with np.errstate(divide="ignore", invalid="ignore"):
        return _summary_columns(arm, path, settings, out, names)


def _summary_columns(
    arm: RRArm, path: DesiredPath, settings: np.ndarray, out: np.ndarray, names: list[str]
) -> dict[str, Any]:
    from curvtrack import _kernel as k
    from curvtrack.results import build_summary_columns

    return build_summary_columns(
        path_length=path.length,
        reachable_length=reachable_length(path, arm),
        position_error_limit=settings[:, k.S_LIMIT_E],
        steps=out[:, k.R_STEPS],
        corrections_lambda=out[:, k.R_CORR_LAMBDA],
        corrections_mu=out[:, k.R_CORR_MU],
        switches=out[:, k.R_SWITCHES],
        max_position_error=out[:, k.R_WORST],
        sum_sq_position_error=out[:, k.R_SUM_SQ],
        logged=out[:, k.R_COUNT],
        max_abs_tangential_error=out[:, k.R_MAX_THETA],
        termination=[names[int(t)] for t in out[:, k.R_TERMINATION].tolist()],
        traversed_length=out[:, k.R_TRAVERSED],
    )


def _run(
    arm: RRArm, path: DesiredPath, rows: Sequence[Sequence[float]] | np.ndarray, trace_rows: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The settings matrix of ``rows``, and the compiled loop's outcomes and trace."""
    from curvtrack import _kernel as k

    _require_support(arm, path)
    settings = np.array(rows, dtype=float).reshape(-1, k.N_SETTINGS)
    out = np.zeros((len(settings), k.N_RESULTS))
    trace_out = np.zeros((trace_rows, 4))
    k.track_many(kernel_path(path), float(arm.l1), float(arm.l2), settings, out, trace_out)
    return settings, out, trace_out


def fast_summaries(
    arm: RRArm, path: DesiredPath, rows: Sequence[Sequence[float]] | np.ndarray
) -> list[TrackSummary | None]:
    """The summary of each run (a :func:`settings_row`, or a row of a
    :func:`settings_matrix`), or None for a run the fast engine left to the reference."""
    settings, out, _ = _run(arm, path, rows, 0)
    return _summaries(arm, path, settings, out)


def _summaries(
    arm: RRArm, path: DesiredPath, settings: np.ndarray, out: np.ndarray
) -> list[TrackSummary | None]:
    """One summary a run, by the scalar :func:`~curvtrack.results.build_summary`: for a
    handful of runs (a tuning trial's) it is faster than :func:`summary_columns`."""
    from curvtrack import _kernel as k

    reach = reachable_length(path, arm)
    found: list[TrackSummary | None] = []
    limits = settings[:, k.S_LIMIT_E].tolist()
    for limit, r in zip(limits, out.tolist(), strict=True):
        if r[k.R_STATUS] != k.OK:
            found.append(None)
            continue
        found.append(
            build_summary(
                path=path,
                position_error_limit=limit,
                reachable_length=reach,
                steps=int(r[k.R_STEPS]),
                corrections_lambda=int(r[k.R_CORR_LAMBDA]),
                corrections_mu=int(r[k.R_CORR_MU]),
                switches=int(r[k.R_SWITCHES]),
                max_position_error=r[k.R_WORST],
                sum_sq_position_error=r[k.R_SUM_SQ],
                logged=int(r[k.R_COUNT]),
                max_abs_tangential_error=r[k.R_MAX_THETA],
                u_first=r[k.R_U_FIRST],
                u_last=r[k.R_U_LAST],
                termination=str(_TERMINATIONS[int(r[k.R_TERMINATION])]),
                traversed_length=r[k.R_TRAVERSED],
            )
        )
    return found


def trace(
    arm: RRArm, path: DesiredPath, settings: TrackerSettings, lam0: float, mu0: float
) -> tuple[TrackSummary | None, np.ndarray]:
    """One run with its per-step position error, tangential error (rad), correction flag
    and driving variable (0 lambda, 1 mu), one row per entry of the reference's log; for
    checking the engine against the reference."""
    from curvtrack import _kernel as k

    rows = [settings_row(settings, lam0, mu0)]
    matrix, out, steps = _run(arm, path, rows, settings.max_steps + 2)
    (summary,) = _summaries(arm, path, matrix, out)
    return summary, steps[: int(out[0, k.R_COUNT])]
