"""Lockstep numpy tracking across many runs, measured against the compiled loop.

The project compiles the per-run loop of :func:`curvtrack.tracker.track` with numba
(:mod:`curvtrack._kernel`). The alternative it did not measure is to keep the loop in
Python but advance many runs at once: every run's state is an array over runs, one
lockstep iteration is one pass of the reference's ``while`` loop for every run still
going, and masks stand in for the branches runs take differently (a correction, a
switch of the driving variable, a termination). This script implements that on the
paper's polynomial path, checks it against the reference and times both.

Run ``python benchmarks/lockstep.py [--quick] [--out FILE]``.

Where it differs from the reference
-----------------------------------
* The closest point E after a step. The reference (``DesiredPath.closest`` with a hint
  and a window) takes Newton's method from the hint when a curvature bound proves the
  squared distance convex in the window, and otherwise samples the window, refines the
  sampled minima and walks downhill past the window's edge. Here every lane takes at most
  ``NEWTON_ITERATIONS`` safeguarded Newton steps from the same hint (the previous E moved
  along its tangent by C's displacement), kept inside a bracket that starts as the same
  window and shrinks by the sign of ``(p - C) . p'``; a step leaving the bracket is
  replaced by bisection, and a lane stops at the reference's convergence test. The
  reference starts from this hint too, not from the previous u itself. Where the
  reference's convex case applies (on the paper's path with the benchmark's settings it
  did in every search when this was written) and no bisection step is taken, this is the
  same iteration, the same bits given the same hint. Lanes that
  have not converged, or whose answer lies on a window edge inside the path (the
  minimum is beyond the window), are handed to the reference's own scalar
  ``path.closest`` one by one; the report counts them. The loop over Newton steps ends
  early once every lane has converged, which changes no result.
* Elementwise numpy (``np.hypot``, ``np.sin``, ``x ** 3``, ...) is not guaranteed to give
  CPython's ``math`` bits, so a threshold decision can in principle differ; the check
  against the reference reports how often it does.
* Only the polynomial path (the paper's) and the RR arm are implemented; every setting
  of :class:`~curvtrack.settings.TrackerSettings` is honoured per run. The per-step log is
  not kept; the summary figures compared are the steps, the corrections, the switches,
  the termination and the largest position error.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from curvtrack import _kernel as k
from curvtrack import fast
from curvtrack.config import build_run, load_track_config, packaged_config
from curvtrack.mechanisms.rr import RRArm
from curvtrack.paths.polynomial import PolynomialPath
from curvtrack.settings import TrackerSettings
from curvtrack.sweep.designs import RandomDesign, Range
from curvtrack.tracker import track

#: Newton steps per closest-point search: from the projected hint the iteration meets the
#: reference's stopping test in three or four steps on this path (the report prints the
#: mean); the rest are a margin, and lanes still short of it go to the scalar search.
NEWTON_ITERATIONS = 6
#: Lanes are compacted (finished runs dropped from every state array) once fewer than this
#: fraction of the current width is live: compacting costs a copy of every array, masking
#: costs arithmetic on dead lanes, and this keeps both small.
COMPACT_BELOW = 0.75
TERMINATIONS = ("path_end", "workspace_boundary", "max_steps")
#: The benchmark's random design (``curvtrack bench``), seed 1.
DESIGN = (
    Range(name="position_error_limit", low=3.0, high=15.0),
    Range(name="increment_large_deg", low=1.0, high=3.0),
    Range(name="theta_gain", low=0.2, high=0.9),
)

Array = np.ndarray


# -- the path, vectorised over runs -----------------------------------------------------------


class VectorPolynomial:
    """``PolynomialPath`` geometry on arrays of ``u``, operation for operation as in
    ``paths.base`` and ``paths.polynomial`` (the terms that multiply the path's zero
    ``x''`` and ``x'''`` are left out: they add exact zeros)."""

    def __init__(self, path: PolynomialPath) -> None:
        self.path = path
        self.sigma = path.sigma
        self.h0, self.h1, self.h2, self.h3 = path._horner
        self.u_start, self.u_end = path.u_start, path.u_end

    @staticmethod
    def _horner(coeffs: tuple[float, ...], x: Array) -> Array:
        # The reference's first step, 0.0 * x + c0, is c0 exactly: start from c0 * x.
        if len(coeffs) == 1:
            return np.full_like(x, coeffs[0])
        acc = coeffs[0] * x + coeffs[1]
        for c in coeffs[2:]:
            acc = acc * x + c
        return acc

    def point(self, u: Array) -> tuple[Array, Array]:
        x = self.sigma * u
        return x, self._horner(self.h0, x)

    def speed(self, u: Array) -> Array:
        s = self.sigma
        return np.hypot(s, s * self._horner(self.h1, s * u))

    def newton_terms(self, u: Array) -> tuple[Array, Array, float, Array, Array]:
        """``x, y, x', y', y''`` (``x'`` is the constant sigma, ``x'' = 0``)."""
        s = self.sigma
        x = s * u
        return (
            x,
            self._horner(self.h0, x),
            s,
            s * self._horner(self.h1, x),
            self._horner(self.h2, x),
        )

    def at(self, u: Array) -> tuple[Array, Array, Array, Array, Array, Array]:
        """``x, y, tx, ty, curvature, curvature rate`` (``DesiredPath.at``)."""
        s = self.sigma
        x = s * u
        y = self._horner(self.h0, x)
        dx = s
        dy = s * self._horner(self.h1, x)
        ddy = self._horner(self.h2, x)
        d3y = s * self._horner(self.h3, x)
        v2 = dx * dx + dy * dy
        v = np.sqrt(v2)
        cross = dx * ddy
        kappa = cross / (v2 * v)
        dkappa_du = (dx * d3y) / (v2 * v) - 3.0 * cross * (dy * ddy) / (v2 * v2 * v)
        return x, y, dx / v, dy / v, kappa, dkappa_du / v


# -- the RR arm's speed ratios, vectorised ----------------------------------------------------


def _ratio(num: Array, den: Array) -> Array:
    """``speed_ratios._ratio``: a signed infinity, or NaN for 0/0, where ``den`` is 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        q = num / den
    at_dwell = np.where(num != 0.0, np.copysign(np.inf, num), np.nan)
    return np.where(den == 0.0, at_dwell, q)


def _speed_ratios(
    l1: float, l2: float, lam: Array, mu: Array, tx: Array, ty: Array, curvature: Array
) -> tuple[Array, Array, Array, Array]:
    """``rr_speed_ratios``: n, n', m, m' (the pole and the inflection circle)."""
    c1, s1 = np.cos(lam), np.sin(lam)
    a = lam + mu
    vx, vy = l2 * np.cos(a), l2 * np.sin(a)
    x_c = vx * s1 - vy * c1
    y_c = vx * c1 + vy * s1
    t_x = tx * s1 - ty * c1
    t_y = tx * c1 + ty * s1
    y_p = _ratio(x_c * t_x, t_y) + y_c
    n = _ratio(-(l1 + y_p), y_p)
    m = _ratio(-y_p, l1 + y_p)
    rx, ry = x_c, y_c - y_p
    r = np.hypot(rx, ry)
    # The reference returns NaN second-order ratios at a stretched or folded arm.
    degenerate = (r == 0.0) | (rx == 0.0) | ~np.isfinite(y_p)
    ux, uy = rx / r, ry / r
    pj_y = -y_p * (l1 + y_p) / l1
    sgn_omega = np.where(y_p > 0.0, -1.0, 1.0)
    along = sgn_omega * (-uy * t_x + ux * t_y)
    kappa = np.where(along >= 0.0, curvature, -curvature)
    d_dot_u = r - kappa * r * r * sgn_omega
    pj_x = (d_dot_u - pj_y * uy) / ux
    n_prime = np.where(degenerate, np.nan, _ratio(-l1 * l1 * pj_x, y_p**3))
    m_prime = np.where(degenerate, np.nan, _ratio(-l1 * l1 * pj_x, (l1 + y_p) ** 3))
    return n, n_prime, m, m_prime


def _abs_or_inf(value: Array) -> Array:
    return np.where(np.isfinite(value), np.abs(value), np.inf)


# -- the lanes ------------------------------------------------------------------------------


class Lanes:
    """The state of every run still in the arrays, one element per run (a lane).

    Finished lanes stay (masked by ``live``) until the next compaction drops them.
    """

    # Per-lane settings (from the rows of ``fast.settings_row``).
    limit_e: Array
    limit_t: Array
    ratio_limit: Array
    big: Array
    small: Array
    kappa_limit: Array
    rate_limit: Array
    gain: Array
    max_steps: Array
    keep_current: Array
    use_rate: Array
    lookahead: Array
    chord: Array
    margin: Array
    # The run's state, as the reference's local variables.
    idx: Array  # the run's row in the settings matrix
    live: Array
    branch0: Array
    lam: Array
    mu: Array
    cx: Array
    cy: Array
    cmx: Array  # C_mu, the pose's partial in mu (its C_lam is (-cy, cx))
    cmy: Array
    u: Array
    ex: Array
    ey: Array
    etx: Array
    ety: Array
    ekappa: Array
    erate: Array
    err: Array
    mu_driving: Array
    base_d: Array
    base_o: Array
    r1: Array
    r2: Array
    sign: Array
    h: Array
    vx: Array
    vy: Array
    theta: Array
    step: Array
    correction: Array
    first: Array
    # What the summary needs.
    corr_lambda: Array
    corr_mu: Array
    switches: Array
    worst: Array
    last_step: Array

    def fields(self) -> list[str]:
        return list(type(self).__annotations__)

    def keep(self, mask: Array) -> None:
        """Drop the lanes outside ``mask`` from every array."""
        for name in self.fields():
            setattr(self, name, getattr(self, name)[mask])

    def log(self, where: Array | None = None) -> None:
        """``StepLog.append``'s part of the summary, for the lanes ``where`` (or all)."""
        sel = slice(None) if where is None else where
        err = self.err[sel]
        self.worst[sel] = np.where(err > self.worst[sel], err, self.worst[sel])
        self.last_step[sel] = self.step[sel]


@dataclasses.dataclass
class LockstepResult:
    """Per run (indexed like the settings rows) and per call."""

    status: Array  # _kernel.OK, INITIAL_POSE or UNHANDLED
    steps: Array
    corrections_lambda: Array
    corrections_mu: Array
    switches: Array
    termination: Array  # index into TERMINATIONS
    max_position_error: Array
    iterations: int = 0  # lockstep iterations
    live_lane_sum: int = 0  # live lanes summed over iterations
    width_sum: int = 0  # lanes computed (live or not yet compacted) summed over iterations
    correction_lane_sum: int = 0  # lanes taking the correction branch, summed
    newton_steps: int = 0  # vectorised Newton steps, summed over iterations
    fallbacks: int = 0  # closest-point searches handed to the scalar reference search


def _initial_lanes(vp: VectorPolynomial, arm: RRArm, settings: Array, res: LockstepResult) -> Lanes:
    """The state before the loop; runs whose initial pose the reference rejects are
    marked and left out."""
    path = vp.path
    count = len(settings)
    L = Lanes()
    col = settings.T  # one row per setting, so that each column below is contiguous
    L.limit_e = col[k.S_LIMIT_E].copy()
    L.limit_t = col[k.S_LIMIT_T].copy()
    L.ratio_limit = col[k.S_SPEED_RATIO].copy()
    L.big = col[k.S_BIG].copy()
    L.small = col[k.S_SMALL].copy()
    L.kappa_limit = col[k.S_CURVATURE].copy()
    L.rate_limit = col[k.S_RATE].copy()
    L.gain = col[k.S_GAIN].copy()
    L.max_steps = col[k.S_MAX_STEPS].astype(np.int64)
    L.keep_current = col[k.S_KEEP_CURRENT] != 0.0
    L.use_rate = col[k.S_USE_RATE] != 0.0
    L.lookahead = col[k.S_LOOKAHEAD].copy()
    L.chord = col[k.S_CHORD] != 0.0
    L.margin = col[k.S_BOUNDARY].copy()
    L.mu_driving = col[k.S_MU_FIRST] != 0.0
    L.lam = col[k.S_LAM0].copy()
    L.mu = col[k.S_MU0].copy()

    # The global closest-point search is scalar: it is done once per distinct initial
    # pose (one, in a settings study), not once per run.
    L.u = np.empty(count)
    pose = np.stack([L.lam, L.mu], axis=1)
    unique, which = np.unique(pose, axis=0, return_inverse=True)
    which = which.reshape(-1)
    for j, (lam0, mu0) in enumerate(unique.tolist()):
        cx0, cy0 = arm.position(lam0, mu0)
        L.u[which == j] = path.closest(cx0, cy0)

    a = L.lam + L.mu
    c12, s12 = arm.l2 * np.cos(a), arm.l2 * np.sin(a)
    L.cx, L.cy = arm.l1 * np.cos(L.lam) + c12, arm.l1 * np.sin(L.lam) + s12
    L.cmx, L.cmy = -s12, c12
    L.ex, L.ey, L.etx, L.ety, L.ekappa, L.erate = vp.at(L.u)
    L.err = np.hypot(L.cx - L.ex, L.cy - L.ey)
    L.branch0 = np.sign(np.sin(L.mu))
    zeros = np.zeros(count)
    L.base_d, L.base_o, L.r1, L.r2, L.h, L.theta = (zeros.copy() for _ in range(6))
    L.sign = np.ones(count)
    L.vx, L.vy = L.etx.copy(), L.ety.copy()
    L.step = np.zeros(count, dtype=np.int64)
    L.correction = np.ones(count, dtype=bool)
    L.first = np.ones(count, dtype=bool)
    L.corr_lambda, L.corr_mu, L.switches, L.last_step = (
        np.zeros(count, dtype=np.int64) for _ in range(4)
    )
    L.worst = np.full(count, -np.inf)
    L.idx = np.arange(count)
    L.live = np.ones(count, dtype=bool)

    rejected = L.err > L.limit_e
    res.status[rejected] = k.INITIAL_POSE
    L.keep(~rejected)
    return L


def _finish(L: Lanes, res: LockstepResult, mask: Array, termination: Array | int) -> None:
    """Write the summary of the lanes in ``mask`` and mark them dead."""
    sel = np.flatnonzero(mask)
    if sel.size == 0:
        return
    rows = L.idx[sel]
    res.steps[rows] = L.last_step[sel]
    res.corrections_lambda[rows] = L.corr_lambda[sel]
    res.corrections_mu[rows] = L.corr_mu[sel]
    res.switches[rows] = L.switches[sel]
    res.max_position_error[rows] = L.worst[sel]
    res.termination[rows] = termination if isinstance(termination, int) else termination[sel]
    L.live[sel] = False


def _correct(L: Lanes, ci: Array, l1: float, l2: float) -> None:
    """Section 3.3 for the lanes ``ci`` (gathered, computed, scattered back)."""
    etx, ety = L.etx[ci], L.ety[ci]
    cx, cy = L.cx[ci], L.cy[ci]
    ox, oy = cx - L.ex[ci], cy - L.ey[ci]
    vx, vy, theta = L.vx[ci], L.vy[ci], L.theta[ci]
    gain = L.gain[ci]
    side = np.where(-ety * ox + etx * oy >= 0.0, 1.0, -1.0)
    approaching = vx * ox + vy * oy < 0.0
    # Both rotated cases share one rotation; only its angle differs.
    abs_theta = np.abs(theta)
    angle = np.where(approaching, gain * theta, -side * gain * abs_theta)
    rotate = ~approaching | (abs_theta > L.limit_t[ci])
    c, s = np.cos(angle), np.sin(angle)
    keep = L.keep_current[ci]
    first = L.first[ci]
    tcx = np.where(rotate, c * etx - s * ety, np.where(keep, vx, etx))
    tcy = np.where(rotate, s * etx + c * ety, np.where(keep, vy, ety))
    tcx = np.where(first, etx, tcx)
    tcy = np.where(first, ety, tcy)

    lam, mu = L.lam[ci], L.mu[ci]
    n, n_p, m, m_p = _speed_ratios(l1, l2, lam, mu, tcx, tcy, L.ekappa[ci])
    mu_drv = L.mu_driving[ci]
    own = _abs_or_inf(np.where(mu_drv, m_p, n_p))
    other = _abs_or_inf(np.where(mu_drv, n_p, m_p))
    switch = (own > L.ratio_limit[ci]) & (other < own)
    mu_drv = mu_drv ^ switch
    L.switches[ci] += switch & ~first  # the choice at the start is no switch
    r1 = np.where(mu_drv, m, n)
    L.base_d[ci] = np.where(mu_drv, mu, lam)
    L.base_o[ci] = np.where(mu_drv, lam, mu)
    L.r1[ci] = r1
    L.r2[ci] = np.where(mu_drv, m_p, n_p)
    # The increment sign makes C advance along the corrected tangent; C_lam = (-cy, cx).
    p0, p1, p2, p3 = -cy, cx, L.cmx[ci], L.cmy[ci]
    dx = np.where(mu_drv, p2 + r1 * p0, p0 + r1 * p2)
    dy = np.where(mu_drv, p3 + r1 * p1, p1 + r1 * p3)
    L.sign[ci] = np.where(dx * tcx + dy * tcy >= 0.0, 1.0, -1.0)
    L.h[ci] = 0.0
    L.mu_driving[ci] = mu_drv
    L.corr_mu[ci] += mu_drv
    L.corr_lambda[ci] += ~mu_drv
    L.first[ci] = False


def _closest(
    vp: VectorPolynomial, L: Lanes, prev_x: Array, prev_y: Array, res: LockstepResult
) -> Array:
    """The new E's parameter for every lane: the reference's hint and window, then
    safeguarded Newton steps in lockstep (see the module docstring)."""
    u_start, u_end = vp.u_start, vp.u_end
    cx, cy = L.cx, L.cy
    mx, my = cx - prev_x, cy - prev_y
    moved = np.hypot(mx, my)
    ahead_u = L.u + (mx * L.etx + my * L.ety) / vp.speed(L.u)
    hint = np.minimum(np.maximum(ahead_u, u_start), u_end)
    window = 0.25 * (moved + L.err) + 1.0
    du = np.maximum(window, 1e-6) / vp.speed(hint)
    lo = np.maximum(u_start, hint - du)
    hi = np.minimum(u_end, hint + du)

    u = hint.copy()
    bracket_lo, bracket_hi = lo.copy(), hi.copy()
    # Dead lanes count as converged, so that their stale state cannot keep the loop going.
    done = ~L.live
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(NEWTON_ITERATIONS):
            res.newton_steps += 1
            px, py, dx, dy, ddy = vp.newton_terms(u)
            ex, ey = px - cx, py - cy
            g = ex * dx + ey * dy
            gp = dx * dx + dy * dy + ey * ddy
            beyond = g > 0.0
            bracket_hi = np.where(beyond, u, bracket_hi)
            bracket_lo = np.where(beyond, bracket_lo, u)
            new = np.where(gp > 0.0, u - g / gp, np.nan)
            outside = ~((bracket_lo <= new) & (new <= bracket_hi))  # NaN counts as outside
            new = np.where(outside, 0.5 * (bracket_lo + bracket_hi), new)
            converged = np.abs(new - u) <= 1e-13 * (1.0 + np.abs(u))
            u = np.where(done, u, new)
            done |= converged
            if done.all():
                break
    edge_tol = 1e-9 * (hi - lo)
    on_edge = ((u - lo <= edge_tol) & (lo > u_start)) | ((hi - u <= edge_tol) & (hi < u_end))
    # Dead lanes carry stale state: never hand them to the scalar search.
    fallback = np.flatnonzero(L.live & (~done | on_edge))
    res.fallbacks += fallback.size
    for i in fallback.tolist():
        u[i] = vp.path.closest(float(cx[i]), float(cy[i]), float(hint[i]), float(window[i]))
    return u


def track_lockstep(path: PolynomialPath, arm: RRArm, settings: Array) -> LockstepResult:
    """:func:`curvtrack.tracker.track` for every row of ``settings`` (rows of
    :func:`curvtrack.fast.settings_row`), all runs advanced together."""
    l1, l2 = float(arm.l1), float(arm.l2)
    vp = VectorPolynomial(path)
    count = len(settings)
    res = LockstepResult(
        status=np.full(count, k.OK),
        steps=np.zeros(count, dtype=np.int64),
        corrections_lambda=np.zeros(count, dtype=np.int64),
        corrections_mu=np.zeros(count, dtype=np.int64),
        switches=np.zeros(count, dtype=np.int64),
        termination=np.full(count, -1),
        max_position_error=np.full(count, np.nan),
    )
    L = _initial_lanes(vp, arm, settings, res)
    u_end = vp.u_end
    u_end_tol = 1e-9 * max(1.0, abs(u_end))
    any_lookahead = bool((L.lookahead > 0.0).any())
    any_chord = bool(L.chord.any())

    live_count = len(L.idx)
    while live_count:
        res.iterations += 1
        res.live_lane_sum += live_count
        res.width_sum += len(L.idx)

        # Section 3.3: the correction branch, for the lanes that take it only.
        ci = np.flatnonzero(L.correction & L.live)
        res.correction_lane_sum += ci.size
        if ci.size:
            _correct(L, ci, l1, l2)
        L.log()

        at_end = L.u >= u_end - u_end_tol
        stop = L.live & (at_end | (L.step >= L.max_steps))
        _finish(L, res, stop, np.where(at_end, k.PATH_END, k.MAX_STEPS))

        # Section 3.1: the binary step-size rule and the Taylor coordination.
        kappa, rate = L.ekappa, L.erate
        if any_lookahead:
            look = L.lookahead > 0.0
            ahead_u = np.minimum(u_end, L.u + L.lookahead / vp.speed(L.u))
            ahead = vp.at(ahead_u)
            kappa = np.where(look, np.maximum(np.abs(kappa), np.abs(ahead[4])), kappa)
            rate = np.where(look, np.maximum(np.abs(rate), np.abs(ahead[5])), rate)
        coarse = (np.abs(kappa) <= L.kappa_limit) & (~L.use_rate | (np.abs(rate) <= L.rate_limit))
        L.h += L.sign * np.where(coarse, L.big, L.small)
        d_new = L.base_d + L.h
        o_new = L.base_o + (L.r1 + 0.5 * L.r2 * L.h) * L.h
        new_lam = np.where(L.mu_driving, o_new, d_new)
        new_mu = np.where(L.mu_driving, d_new, o_new)
        crossed = L.live & (np.sign(np.sin(new_mu)) != L.branch0)
        _finish(L, res, crossed, k.WORKSPACE_BOUNDARY)

        L.lam, L.mu = new_lam, new_mu
        L.step += 1
        prev_x, prev_y = L.cx, L.cy
        a = L.lam + L.mu
        c12, s12 = l2 * np.cos(a), l2 * np.sin(a)
        L.cx, L.cy = l1 * np.cos(L.lam) + c12, l1 * np.sin(L.lam) + s12
        L.cmx, L.cmy = -s12, c12

        # Section 3.2: sense the errors.
        L.u = _closest(vp, L, prev_x, prev_y, res)
        L.ex, L.ey, L.etx, L.ety, L.ekappa, L.erate = vp.at(L.u)
        L.err = np.hypot(L.cx - L.ex, L.cy - L.ey)
        slope = L.r1 + L.r2 * L.h
        p0 = -L.cy  # C_lam is (-cy, cx)
        vx = L.sign * np.where(L.mu_driving, L.cmx + slope * p0, p0 + slope * L.cmx)
        vy = L.sign * np.where(L.mu_driving, L.cmy + slope * L.cx, L.cx + slope * L.cmy)
        if any_chord:
            vx = np.where(L.chord, L.cx - prev_x, vx)
            vy = np.where(L.chord, L.cy - prev_y, vy)
        norm = np.hypot(vx, vy)
        # The reference raises ZeroDivisionError there: such runs are reported unhandled.
        degenerate = L.live & (norm == 0.0)
        if degenerate.any():
            res.status[L.idx[degenerate]] = k.UNHANDLED
            L.live &= ~degenerate
        with np.errstate(divide="ignore", invalid="ignore"):
            L.vx, L.vy = vx / norm, vy / norm
        L.theta = np.arctan2(L.etx * L.vy - L.ety * L.vx, L.etx * L.vx + L.ety * L.vy)

        # The edge of the workspace: logged once more, then the end.
        r_c = np.hypot(L.cx, L.cy)
        r_e = np.hypot(L.ex, L.ey)
        r_max, r_min = l1 + l2, abs(l1 - l2)
        outside = L.live & (
            (np.minimum(r_max - r_c, r_c - r_min) <= L.margin)
            | (np.minimum(r_max - r_e, r_e - r_min) < 0.0)
        )
        if outside.any():
            L.log(outside)
            _finish(L, res, outside, k.WORKSPACE_BOUNDARY)
        L.correction = (L.err > L.limit_e) | (np.abs(L.theta) > L.limit_t)

        live_count = int(L.live.sum())
        if live_count < COMPACT_BELOW * len(L.idx):
            L.keep(L.live)
    return res


# -- the benchmark --------------------------------------------------------------------------


def design_rows(setup: Any, runs: int) -> tuple[list[TrackerSettings], Array]:
    """The benchmark's random settings (seed 1) and their settings matrix."""
    points = RandomDesign(samples=runs, seed_value=1).points(list(DESIGN))
    settings = [dataclasses.replace(setup.settings, **point) for point in points]
    rows = [fast.settings_row(st, setup.lam0, setup.mu0) for st in settings]
    return settings, np.array(rows, dtype=float).reshape(-1, k.N_SETTINGS)


def check(setup: Any, runs: int) -> dict[str, Any]:
    """Compare the lockstep (and the compiled) summaries with the reference's."""
    arm, path = setup.mechanism, setup.path
    settings, matrix = design_rows(setup, runs)
    lock = track_lockstep(path, arm, matrix)
    out = np.zeros((runs, k.N_RESULTS))
    no_trace = np.zeros((0, 4))
    k.track_many(fast.kernel_path(path), float(arm.l1), float(arm.l2), matrix, out, no_trace)
    agree = agree_steps = agree_corr = compiled_agree = 0
    worst_diff = 0.0
    for i, st in enumerate(settings):
        ref = track(arm, path, st, setup.lam0, setup.mu0).summary
        same_steps = int(lock.steps[i]) == ref.steps
        same_corr = (
            int(lock.corrections_lambda[i]) == ref.corrections_lambda
            and int(lock.corrections_mu[i]) == ref.corrections_mu
        )
        agree_steps += same_steps
        agree_corr += same_corr
        agree += bool(
            same_steps
            and same_corr
            and int(lock.switches[i]) == ref.switches
            and TERMINATIONS[int(lock.termination[i])] == ref.termination
            and int(lock.status[i]) == k.OK
        )
        if same_steps and same_corr:
            diff = abs(float(lock.max_position_error[i]) - ref.max_position_error)
            worst_diff = max(worst_diff, diff)
        compiled_agree += bool(
            int(out[i, k.R_STEPS]) == ref.steps
            and int(out[i, k.R_CORR_LAMBDA]) == ref.corrections_lambda
            and int(out[i, k.R_CORR_MU]) == ref.corrections_mu
        )
    return {
        "runs": runs,
        "lockstep_agree_steps": agree_steps,
        "lockstep_agree_corrections": agree_corr,
        "lockstep_agree_steps_corrections_switches_termination": agree,
        "lockstep_max_position_error_diff_mm": worst_diff,
        "compiled_agree_steps_and_corrections": compiled_agree,
        "lockstep_fallbacks": lock.fallbacks,
    }


def _rate(runs: int, times: list[float]) -> dict[str, float]:
    # The machine is shared: the best of the repeats is the least disturbed one, the
    # median says how much the disturbance moved it.
    return {
        "runs_per_s_best": runs / min(times),
        "runs_per_s_median": runs / statistics.median(times),
        "seconds_best": min(times),
    }


def time_both(setup: Any, runs: int, repeat: int) -> dict[str, Any]:
    """Runs per second of the lockstep tracker and the compiled loop on the same
    ``runs`` settings, one process, one core, timed alternately so that both see the same
    disturbances; only the tracking call is timed (the settings matrix is built before)."""
    arm, path = setup.mechanism, setup.path
    _, matrix = design_rows(setup, runs)
    encoded = fast.kernel_path(path)
    l1, l2 = float(arm.l1), float(arm.l2)
    no_trace = np.zeros((0, 4))
    # Load numba's cache (or compile) before anything is timed.
    k.track_many(encoded, l1, l2, matrix[:4], np.zeros((4, k.N_RESULTS)), no_trace)
    out = np.zeros((runs, k.N_RESULTS))
    lock_times: list[float] = []
    compiled_times: list[float] = []
    res: LockstepResult | None = None
    for _ in range(repeat):
        start = time.perf_counter()
        res = track_lockstep(path, arm, matrix)
        lock_times.append(time.perf_counter() - start)
        start = time.perf_counter()
        k.track_many(encoded, l1, l2, matrix, out, no_trace)
        compiled_times.append(time.perf_counter() - start)
    assert res is not None
    same = int(
        np.sum(
            (res.steps == out[:, k.R_STEPS])
            & (res.corrections_lambda == out[:, k.R_CORR_LAMBDA])
            & (res.corrections_mu == out[:, k.R_CORR_MU])
        )
    )
    return {
        "runs": runs,
        "repeats": repeat,
        "lockstep": {
            **_rate(runs, lock_times),
            "iterations": res.iterations,
            "mean_steps": float(res.steps.mean()),
            "max_steps": int(res.steps.max()),
            "live_fraction_of_n": res.live_lane_sum / (res.iterations * runs),
            "live_fraction_of_width": res.live_lane_sum / res.width_sum,
            "correction_fraction_of_live": res.correction_lane_sum / res.live_lane_sum,
            "newton_steps_per_iteration": res.newton_steps / res.iterations,
            "fallbacks": res.fallbacks,
            "agree_with_compiled_steps_and_corrections": same,
        },
        "compiled": _rate(runs, compiled_times),
    }


def run(quick: bool) -> dict[str, Any]:
    setup = build_run(load_track_config(packaged_config("paper_table1")))
    assert isinstance(setup.path, PolynomialPath)
    assert isinstance(setup.mechanism, RRArm)
    sizes = [2000] if quick else [1000, 20000]
    return {
        "quick": quick,
        "check": check(setup, 50 if quick else 200),
        "timing": [time_both(setup, n, 3 if quick else (9 if n < 5000 else 5)) for n in sizes],
    }


def report(result: dict[str, Any]) -> str:
    c = result["check"]
    lines = [
        f"agreement with tracker.track().summary on {c['runs']} random settings: lockstep "
        f"steps {c['lockstep_agree_steps']}/{c['runs']}, corrections "
        f"{c['lockstep_agree_corrections']}/{c['runs']}, steps+corrections+switches+termination "
        f"{c['lockstep_agree_steps_corrections_switches_termination']}/{c['runs']} "
        f"(max position error off by <= {c['lockstep_max_position_error_diff_mm']:.1e} mm); "
        f"compiled loop steps+corrections {c['compiled_agree_steps_and_corrections']}/{c['runs']}",
    ]
    for t in result["timing"]:
        lo, co = t["lockstep"], t["compiled"]
        lines += [
            f"N={t['runs']}, best (median) of {t['repeats']}, one core: lockstep numpy "
            f"{lo['runs_per_s_best']:.0f} ({lo['runs_per_s_median']:.0f}) runs/s, compiled "
            f"loop {co['runs_per_s_best']:.0f} ({co['runs_per_s_median']:.0f}) runs/s, "
            f"ratio {lo['runs_per_s_best'] / co['runs_per_s_best']:.2f}",
            f"  {lo['iterations']} lockstep iterations for {lo['mean_steps']:.1f} mean steps per "
            f"run (max {lo['max_steps']}); live lanes per iteration {lo['live_fraction_of_n']:.1%}"
            f" of N (pure masking), {lo['live_fraction_of_width']:.1%} of the width computed "
            f"(with compaction); correction branch on {lo['correction_fraction_of_live']:.1%} "
            f"of live lanes; {lo['newton_steps_per_iteration']:.1f} Newton steps per iteration; "
            f"{lo['fallbacks']} scalar closest-point fallbacks; steps+corrections equal to the "
            f"compiled loop's in {lo['agree_with_compiled_steps_and_corrections']}/{t['runs']}",
        ]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 2,000 only (a few seconds)")
    parser.add_argument("--out", type=Path, help="write the figures as JSON")
    args = parser.parse_args()
    result = run(args.quick)
    print(report(result))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))
        print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
