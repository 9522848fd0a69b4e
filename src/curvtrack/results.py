"""Results of one tracking run: the per-step log, the summary, tables and figures."""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

from curvtrack.settings import Driving, TrackerSettings

if TYPE_CHECKING:
    from pathlib import Path

    import numpy as np
    import pandas as pd
    from matplotlib.figure import Figure

    from curvtrack.mechanisms.base import Mechanism
    from curvtrack.paths.base import DesiredPath

__all__ = [
    "STEP_COLUMNS",
    "StepLog",
    "TrackResult",
    "TrackSummary",
    "build_summary",
    "build_summary_columns",
]

STEP_COLUMNS = (
    "step",
    "lambda_deg",
    "mu_deg",
    "x",
    "y",
    "ex",
    "ey",
    "s",
    "position_error",
    "tangential_error_deg",
    "driving",
    "increment_deg",
    "correction",
    "n",
    "n_prime",
    "m",
    "m_prime",
)


#: The per-step columns that are not floats: as pandas writes them, so as they are.
_EXACT_STEP_COLUMNS = frozenset({"step", "driving", "correction"})


def _float_cell(value: float) -> str:
    """A float as pandas' CSV writer gives it: its shortest digits, NaN empty."""
    return "" if value != value else repr(float(value))


@dataclass(kw_only=True, slots=True)
class StepLog:
    """Columns of the per-step table, appended to by the tracker loop (plain lists)."""

    step: list[int] = field(default_factory=list)
    lam: list[float] = field(default_factory=list)
    mu: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    u: list[float] = field(default_factory=list)
    ex: list[float] = field(default_factory=list)
    ey: list[float] = field(default_factory=list)
    position_error: list[float] = field(default_factory=list)
    tangential_error: list[float] = field(default_factory=list)
    driving: list[Driving] = field(default_factory=list)
    increment: list[float] = field(default_factory=list)
    correction: list[bool] = field(default_factory=list)
    n: list[float] = field(default_factory=list)
    n_prime: list[float] = field(default_factory=list)
    m: list[float] = field(default_factory=list)
    m_prime: list[float] = field(default_factory=list)
    corrections_lambda: int = 0
    corrections_mu: int = 0
    switches: int = 0

    def __repr__(self) -> str:
        # Its columns are lists of every step: a repr of them was tens of kB.
        return (
            f"StepLog({len(self.step)} rows, corrections_lambda={self.corrections_lambda}, "
            f"corrections_mu={self.corrections_mu}, switches={self.switches})"
        )

    def count_correction(self, driving: Driving) -> None:
        if driving is Driving.LAMBDA:
            self.corrections_lambda += 1
        else:
            self.corrections_mu += 1

    def extend(self, rows: list[tuple[Any, ...]]) -> None:
        """Append steps given as rows: ``step, lam, mu, x, y, e, position_error,
        tangential_error, driving, increment, correction, n, n_prime, m, m_prime``, with
        ``e`` the :class:`~curvtrack.paths.base.PathPoint` E. The tracker keeps a step as
        one tuple, which costs less in its loop than seventeen appends."""
        if not rows:
            return
        step, lam, mu, x, y, e, *rest = zip(*rows, strict=True)
        self.step.extend(step)
        self.lam.extend(lam)
        self.mu.extend(mu)
        self.x.extend(x)
        self.y.extend(y)
        self.u.extend(p.u for p in e)
        self.ex.extend(p.x for p in e)
        self.ey.extend(p.y for p in e)
        columns: tuple[list[Any], ...] = (
            self.position_error,
            self.tangential_error,
            self.driving,
            self.increment,
            self.correction,
            self.n,
            self.n_prime,
            self.m,
            self.m_prime,
        )
        for column, values in zip(columns, rest, strict=True):
            column.extend(values)


@dataclass(frozen=True, kw_only=True, slots=True)
class TrackSummary:
    """The figures of merit of one run (lengths in mm, angles in degrees)."""

    steps: int
    corrections: int
    corrections_lambda: int
    corrections_mu: int
    switches: int
    max_position_error: float
    overshoot_pct: float
    rms_position_error: float
    max_tangential_error_deg: float
    coverage: float
    termination: str
    path_length: float
    reachable_length: float
    traversed_length: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def build_summary(
    *,
    path: DesiredPath,
    position_error_limit: float,
    reachable_length: float,
    steps: int,
    corrections_lambda: int,
    corrections_mu: int,
    switches: int,
    max_position_error: float,
    sum_sq_position_error: float,
    logged: int,
    max_abs_tangential_error: float,
    u_first: float,
    u_last: float,
    termination: str,
    traversed_length: float | None = None,
) -> TrackSummary:
    """The summary of a run from the figures both engines keep (angles in radians): the
    one place where they become the metrics.

    ``traversed_length``, when given, is ``path.arc_length(u_last) - path.arc_length(u_first)``
    as the caller computed it with the same arithmetic (the fast engine, in its loop).
    """
    worst, limit, reach = max_position_error, position_error_limit, reachable_length
    traversed = (
        path.arc_length(u_last) - path.arc_length(u_first)
        if traversed_length is None
        else traversed_length
    )
    return TrackSummary(
        steps=steps,
        corrections=corrections_lambda + corrections_mu,
        corrections_lambda=corrections_lambda,
        corrections_mu=corrections_mu,
        switches=switches,
        max_position_error=worst,
        overshoot_pct=100.0 * (worst - limit) / limit,
        rms_position_error=math.sqrt(sum_sq_position_error / logged),
        max_tangential_error_deg=math.degrees(max_abs_tangential_error),
        coverage=min(1.0, traversed / reach) if reach > 0.0 else 0.0,
        termination=termination,
        path_length=path.length,
        reachable_length=reach,
        traversed_length=traversed,
    )


def build_summary_columns(
    *,
    path_length: float,
    reachable_length: float,
    position_error_limit: np.ndarray,
    steps: np.ndarray,
    corrections_lambda: np.ndarray,
    corrections_mu: np.ndarray,
    switches: np.ndarray,
    max_position_error: np.ndarray,
    sum_sq_position_error: np.ndarray,
    logged: np.ndarray,
    max_abs_tangential_error: np.ndarray,
    termination: list[str],
    traversed_length: np.ndarray,
) -> dict[str, Any]:
    """:func:`build_summary` for many runs on one path at once, one array a field: the
    same operations in the same order (so the same bits, ``tests/test_fast.py``)."""
    import numpy as np

    worst, limit, reach = max_position_error, position_error_limit, reachable_length
    if reach > 0.0:
        ratio = traversed_length / reach
        # min(1.0, x) keeps 1.0 unless x < 1.0 (also for a NaN x).
        coverage = np.where(ratio < 1.0, ratio, 1.0)
    else:
        coverage = np.zeros(len(worst))
    n = len(worst)
    return {
        "steps": steps.astype(np.int64),
        "corrections": (corrections_lambda + corrections_mu).astype(np.int64),
        "corrections_lambda": corrections_lambda.astype(np.int64),
        "corrections_mu": corrections_mu.astype(np.int64),
        "switches": switches.astype(np.int64),
        "max_position_error": worst,
        "overshoot_pct": 100.0 * (worst - limit) / limit,
        "rms_position_error": np.sqrt(sum_sq_position_error / logged),
        "max_tangential_error_deg": max_abs_tangential_error * _RAD_TO_DEG,
        "coverage": coverage,
        "termination": termination,
        "path_length": np.full(n, path_length),
        "reachable_length": np.full(n, reach),
        "traversed_length": traversed_length,
    }


#: ``math.degrees``'s factor (CPython multiplies by 180 / pi as one double).
_RAD_TO_DEG = 180.0 / math.pi


@dataclass(frozen=True, kw_only=True)
class TrackResult:
    """One tracking run: what the tracker logged and what it ran on."""

    log: StepLog
    termination: str
    settings: TrackerSettings
    mechanism: Mechanism
    path: DesiredPath
    reachable_length: float

    def __repr__(self) -> str:
        # What a run did, not its every step (the log's repr) nor the path's address.
        s = self.summary
        return (
            f"TrackResult(steps={s.steps}, corrections={s.corrections}, switches={s.switches}, "
            f"max_position_error={s.max_position_error:.6g} mm, "
            f"termination={s.termination!r}, path={self.path.name!r}, "
            f"mechanism={self.mechanism!r})"
        )

    @property
    def summary(self) -> TrackSummary:
        log = self.log
        sum_sq = 0.0
        for v in log.position_error:
            sum_sq += v * v
        return build_summary(
            path=self.path,
            position_error_limit=self.settings.position_error_limit,
            reachable_length=self.reachable_length,
            steps=log.step[-1],
            corrections_lambda=log.corrections_lambda,
            corrections_mu=log.corrections_mu,
            switches=log.switches,
            max_position_error=max(log.position_error),
            sum_sq_position_error=sum_sq,
            logged=len(log.position_error),
            max_abs_tangential_error=max(abs(t) for t in log.tangential_error),
            u_first=log.u[0],
            u_last=log.u[-1],
            termination=str(self.termination),
        )

    def to_pandas(self) -> pd.DataFrame:
        """The per-step table, one row per step (step 0 is the initial pose)."""
        import pandas as pd

        return pd.DataFrame(self.step_columns(), columns=list(STEP_COLUMNS))

    def write_steps_csv(self, file: Path) -> None:
        """The per-step table as ``to_pandas().to_csv(file, index=False)`` writes it, the
        same bytes, without pandas (whose import was a third of ``curvtrack track``): a
        float as its ``repr`` (numpy's shortest digits are the same), a missing one
        (NaN) empty, a boolean as ``True`` or ``False``."""
        columns = self.step_columns()
        cells = [
            columns[name] if name in _EXACT_STEP_COLUMNS else list(map(_float_cell, columns[name]))
            for name in STEP_COLUMNS
        ]
        with file.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow(STEP_COLUMNS)
            writer.writerows(zip(*cells, strict=True))

    def step_columns(self) -> dict[str, list[Any]]:
        """The per-step table's columns (:data:`STEP_COLUMNS`), one value a step."""
        log = self.log
        deg = math.degrees
        data: dict[str, list[Any]] = {
            "step": log.step,
            "lambda_deg": [deg(v) for v in log.lam],
            "mu_deg": [deg(v) for v in log.mu],
            "x": log.x,
            "y": log.y,
            "ex": log.ex,
            "ey": log.ey,
            "s": [self.path.arc_length(u) for u in log.u],
            "position_error": log.position_error,
            "tangential_error_deg": [deg(v) for v in log.tangential_error],
            "driving": [str(d) for d in log.driving],
            "increment_deg": [deg(v) for v in log.increment],
            "correction": log.correction,
            "n": log.n,
            "n_prime": log.n_prime,
            "m": log.m,
            "m_prime": log.m_prime,
        }
        return data

    def plot(self) -> tuple[Figure, Figure]:
        """The Fig. 6- and Fig. 7-style figures of this run."""
        from curvtrack.visualization import plot_joints_error, plot_path

        return plot_path(self), plot_joints_error(self)
