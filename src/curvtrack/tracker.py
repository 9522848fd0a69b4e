"""The incremental tracking algorithm of the paper's Section 3.

One run: from an initial pose on (or near) the desired path, increment the driving
variable step by step and move the other control variable by the coordinating Taylor
series about the last correction point (eqs. 9-10, Section 3.1). After every step sense
the position error and the tangential error (Section 3.2); when either exceeds its limit,
make a correction: new speed ratios for a corrected tangent and curvature (Section 3.3),
and switch the driving variable when its second-order speed ratio is over the limit.

The per-step loop works on plain floats: it runs millions of times in a study.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Any

from curvtrack._numbers import beyond, require_numbers
from curvtrack.mechanisms.base import Mechanism
from curvtrack.paths.base import DesiredPath
from curvtrack.results import StepLog, TrackResult
from curvtrack.settings import (
    ApproachTangent,
    Driving,
    StepRuleMeasure,
    TangentEstimate,
    TrackerSettings,
)

__all__ = ["InitialPoseError", "SingularPoseError", "Termination", "reachable_length", "track"]


class Termination(StrEnum):
    """Why a run ended."""

    PATH_END = "path_end"
    WORKSPACE_BOUNDARY = "workspace_boundary"
    MAX_STEPS = "max_steps"


class InitialPoseError(ValueError):
    """The initial pose puts C too far from the desired path to start tracking, or on the
    edge of the reach, a singular pose."""


class SingularPoseError(ValueError):
    """A run reached a singular pose of the arm, where the coordination breaks down: the
    speed ratios are not finite (the joint angles become NaN), or C does not move."""


def reachable_length(path: DesiredPath, mechanism: Mechanism) -> float:
    """Arc length (mm) from the path's start to where it first leaves the workspace.

    It depends on the path and the mechanism only, so it is kept in the path's memo.
    """
    key = ("reachable_length", mechanism)
    if key not in path.memo:
        path.memo[key] = _reachable_length(path, mechanism)
    length: float = path.memo[key]
    return length


def _reachable_length(path: DesiredPath, mechanism: Mechanism) -> float:
    knots = path._table()[0]
    prev = knots[0]
    if mechanism.reach_margin(*path.point(prev)) < 0.0:
        return 0.0
    for u in knots[1:]:
        if mechanism.reach_margin(*path.point(u)) < 0.0:
            lo, hi = prev, u
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if mechanism.reach_margin(*path.point(mid)) < 0.0:
                    hi = mid
                else:
                    lo = mid
            return path.arc_length(lo)
        prev = u
    return path.length


def _start_parameter(path: DesiredPath, cx: float, cy: float, limit_e: float) -> float:
    """The parameter of E at the start: the closest point, but on a closed path a C just
    before the seam, within the position error limit of the start point, starts the loop
    rather than ending it (a run from there would end after one step)."""
    u = path.closest(cx, cy)
    if path.closed and u > 0.5 * (path.u_start + path.u_end):
        sx, sy = path.start
        if math.hypot(cx - sx, cy - sy) <= limit_e:
            return path.u_start
    return u


def _rotate(tx: float, ty: float, angle: float) -> tuple[float, float]:
    c, s = math.cos(angle), math.sin(angle)
    return c * tx - s * ty, s * tx + c * ty


def _singular(when: str, lam: float, mu: float, why: str) -> SingularPoseError:
    return SingularPoseError(
        f"the run reached a singular pose {when} (lambda = {math.degrees(lam):.6g} deg, "
        f"mu = {math.degrees(mu):.6g} deg): {why}"
    )


def _abs_or_inf(value: float) -> float:
    return abs(value) if math.isfinite(value) else math.inf


def track(
    mechanism: Mechanism,
    path: DesiredPath,
    settings: TrackerSettings,
    lam0: float,
    mu0: float,
) -> TrackResult:
    """Track ``path`` with ``mechanism`` from the pose ``(lam0, mu0)`` (radians)."""
    if not isinstance(settings, TrackerSettings):
        raise TypeError(f"`settings` must be a TrackerSettings, but got {settings!r}.")
    if not isinstance(path, DesiredPath):
        raise TypeError(f"`path` must be a DesiredPath, but got {path!r}.")
    try:
        hash(mechanism)
    except TypeError:  # it failed only after the run, keying the path's memo
        raise TypeError(
            f"`mechanism` must be hashable (a frozen dataclass, say): a path keeps what it "
            f"derives with it, but got {mechanism!r}."
        ) from None
    require_numbers(lam0=lam0, mu0=mu0)
    if not (math.isfinite(lam0) and math.isfinite(mu0)):
        raise ValueError(f"`lam0` and `mu0` must be finite (rad), but got ({lam0=}, {mu0=}).")
    st = settings
    limit_e = st.position_error_limit
    limit_t = math.radians(st.tangential_error_limit_deg)
    big = math.radians(st.increment_large_deg)
    small = math.radians(st.increment_small_deg)
    use_rate = st.step_rule_measure is StepRuleMeasure.GEOMETRIC
    keep_current = st.approach_tangent is ApproachTangent.CURRENT
    chord = st.tangent_estimate is TangentEstimate.CHORD
    gain = st.theta_gain
    ratio_limit = st.speed_ratio_limit
    lookahead = st.step_rule_lookahead
    kappa_limit, rate_limit = st.curvature_limit, st.curvature_rate_limit
    max_steps, boundary_margin = st.max_steps, st.boundary_margin
    u_start, u_end = path.u_start, path.u_end
    u_end_tol = 1e-9 * max(1.0, abs(u_end))
    # Bound methods, looked up once: the loop below runs millions of times in a study.
    closest, at_speed = path.closest, path._at_speed
    position, partials = mechanism.position, mechanism.partials
    reach_margin, branch_of = mechanism.reach_margin, mechanism.branch

    lam, mu = lam0, mu0
    cx, cy = mechanism.position(lam, mu)
    margin = mechanism.reach_margin(cx, cy)
    if not margin > 0.0:
        # On the edge of the reach the pose is singular: no speed ratio there is finite.
        raise InitialPoseError(
            f"the initial pose puts C at ({cx:.3f}, {cy:.3f}) mm, on the edge of the arm's "
            f"reach ({margin=:.3g} mm), where the pose is singular"
        )
    u = _start_parameter(path, cx, cy, limit_e)
    e, speed = path._at_speed(u)  # speed: the path's, mm per unit of u, at E
    err = math.hypot(cx - e.x, cy - e.y)
    if err > limit_e:
        raise InitialPoseError(
            f"the initial pose puts C at ({cx:.3f}, {cy:.3f}) mm, {beyond(err, limit_e)} mm "
            f"from the desired path, more than position_error_limit={limit_e}"
        )
    branch0 = mechanism.branch(lam, mu)
    if branch0 == 0:
        # Stretched or folded (mu = 0 or pi) with C a rounding inside the reach: its speed
        # ratios are not finite, and NaN angles would pass the branch test below.
        raise InitialPoseError(
            f"the initial pose puts C at ({cx:.3f}, {cy:.3f}) mm with the arm stretched or "
            f"folded (mu0 = {math.degrees(mu0):.6g} deg), a singular pose"
        )
    log = StepLog()
    rows: list[tuple[Any, ...]] = []  # the steps, for ``log.extend``
    add_row = rows.append

    driving = st.initial_driving
    lam_drives = driving is Driving.LAMBDA
    # State of the active coordination, set at each correction point.
    base_d = base_o = 0.0  # driving and other variable at the correction point
    r1 = r2 = 0.0  # first- and second-order speed ratios for the active driving variable
    n = n_p = m = m_p = math.nan
    sign = 1.0  # sign of the driving increment
    h = 0.0  # cumulative driving increment since the correction point
    vx, vy = e.tx, e.ty  # direction of motion of C
    theta = 0.0  # tangential error, signed, rad
    step = 0
    increment = 0.0
    correction = True
    first = True
    termination = Termination.MAX_STEPS
    prev_x, prev_y = cx, cy

    while True:
        if correction:
            # Section 3.3: corrected tangent, curvature of the desired path at E.
            if first:
                tcx, tcy = e.tx, e.ty
            else:
                ox, oy = cx - e.x, cy - e.y
                side = 1.0 if (-e.ty * ox + e.tx * oy) >= 0.0 else -1.0  # left of the path?
                approaching = vx * ox + vy * oy < 0.0
                if not approaching:
                    tcx, tcy = _rotate(e.tx, e.ty, -side * gain * abs(theta))
                elif abs(theta) > limit_t:
                    tcx, tcy = _rotate(e.tx, e.ty, gain * theta)
                elif keep_current:
                    tcx, tcy = vx, vy
                else:
                    tcx, tcy = e.tx, e.ty
            ratios = mechanism.speed_ratios(lam, mu, tcx, tcy, e.curvature)
            n, n_p, m, m_p = ratios.n, ratios.n_prime, ratios.m, ratios.m_prime
            # Section 3: switch when the active second-order ratio is over the limit and
            # the other variable's is smaller.
            own = _abs_or_inf(n_p if lam_drives else m_p)
            other = _abs_or_inf(m_p if lam_drives else n_p)
            if own > ratio_limit and other < own:
                driving = driving.other
                lam_drives = not lam_drives
                # The choice at the start is a selection, not a switch of a running driver.
                log.switches += 0 if first else 1
            if lam_drives:
                base_d, base_o, r1, r2 = lam, mu, n, n_p
            else:
                base_d, base_o, r1, r2 = mu, lam, m, m_p
            if not (math.isfinite(r1) and math.isfinite(r2)):
                # Neither driving variable has finite ratios: no coordination from here.
                raise _singular(
                    f"at step {step}",
                    lam,
                    mu,
                    "the speed ratios at the correction point are not finite",
                )
            # Section 3.1: the increment sign makes C advance along the corrected tangent.
            p = partials(lam, mu)
            if lam_drives:
                dx, dy = p[0] + r1 * p[2], p[1] + r1 * p[3]
            else:
                dx, dy = p[2] + r1 * p[0], p[3] + r1 * p[1]
            sign = 1.0 if dx * tcx + dy * tcy >= 0.0 else -1.0
            h = 0.0
            log.count_correction(driving)
            first = False

        add_row(
            (step, lam, mu, cx, cy, e, err, theta, driving, increment, correction, n, n_p, m, m_p)
        )
        if u >= u_end - u_end_tol:
            termination = Termination.PATH_END
            break
        if step >= max_steps:
            termination = Termination.MAX_STEPS
            break

        # Section 3.1: binary step-size rule on the curvature properties at E.
        kappa, rate = e.curvature, e.curvature_rate
        if lookahead > 0.0:
            ahead = path.at(min(u_end, u + lookahead / speed))
            kappa = max(abs(kappa), abs(ahead.curvature))
            rate = max(abs(rate), abs(ahead.curvature_rate))
        coarse = abs(kappa) <= kappa_limit and (not use_rate or abs(rate) <= rate_limit)
        increment = sign * (big if coarse else small)
        h += increment
        d_new = base_d + h
        o_new = base_o + (r1 + 0.5 * r2 * h) * h  # eq. (9) or (10)
        if lam_drives:
            new_lam, new_mu = d_new, o_new
        else:
            new_lam, new_mu = o_new, d_new
        if not (math.isfinite(new_lam) and math.isfinite(new_mu)):
            # Past a dwell the speed ratios grow without bound (with no switch of the
            # driving variable to stop them) and the angles leave the floats.
            raise _singular(
                f"after step {step}",
                lam,
                mu,
                "the next joint angles are not finite; a lower "
                f"speed_ratio_limit (now {ratio_limit!r}) switches the driving variable before "
                "such a pose",
            )
        if branch_of(new_lam, new_mu) != branch0:
            termination = Termination.WORKSPACE_BOUNDARY
            break
        lam, mu = new_lam, new_mu
        step += 1
        prev_x, prev_y = cx, cy
        cx, cy = position(lam, mu)

        # Section 3.2: sense the errors. E is searched near where the last E moves when C's
        # displacement is projected on the path's tangent there, within a quarter of the
        # distance C moved plus the last error, so that a step costs O(1); the search
        # follows the distance downhill if E lies beyond.
        mx, my = cx - prev_x, cy - prev_y
        moved = math.hypot(mx, my)
        ahead_u = u + (mx * e.tx + my * e.ty) / speed
        hint = min(max(ahead_u, u_start), u_end)
        u = closest(cx, cy, u_hint=hint, window=0.25 * (moved + err) + 1.0)
        e, speed = at_speed(u)
        err = math.hypot(cx - e.x, cy - e.y)
        if chord:
            vx, vy = cx - prev_x, cy - prev_y
        else:
            p = partials(lam, mu)
            slope = r1 + r2 * h
            if lam_drives:
                vx, vy = p[0] + slope * p[2], p[1] + slope * p[3]
            else:
                vx, vy = p[2] + slope * p[0], p[3] + slope * p[1]
            vx, vy = sign * vx, sign * vy
        norm = math.hypot(vx, vy)
        if norm == 0.0:
            raise _singular(
                f"at step {step}",
                lam,
                mu,
                "C does not move, so its direction of motion, and "
                "the tangential error, are not defined",
            )
        vx, vy = vx / norm, vy / norm
        theta = math.atan2(e.tx * vy - e.ty * vx, e.tx * vx + e.ty * vy)
        # C at the edge of the workspace, or E where the arm cannot follow: the end. This is
        # checked before a correction, which would be computed at a singular pose.
        if reach_margin(cx, cy) <= boundary_margin or reach_margin(e.x, e.y) < 0.0:
            add_row(
                (step, lam, mu, cx, cy, e, err, theta, driving, increment, False, n, n_p, m, m_p)
            )
            termination = Termination.WORKSPACE_BOUNDARY
            break
        correction = err > limit_e or abs(theta) > limit_t

    log.extend(rows)
    return TrackResult(
        log=log,
        termination=termination,
        settings=settings,
        mechanism=mechanism,
        path=path,
        reachable_length=reachable_length(path, mechanism),
    )
