"""The compiled tracking loop of the fast engine (numba, ``nopython``).

Every function mirrors one in the reference (``tracker.track``, ``paths``, ``_rr_speed_ratios``,
``RRArm``) operation for operation, in the same order, so that the floating-point results
are the same bits: threshold decisions then cannot differ. ``hypot`` is CPython's
``math.hypot`` (its correctly rounded ``vector_norm``), not the C library's, which differs
in the last bit now and then. Python's ``min``, ``max``, ``bisect_right`` and ``x ** 3``
(``pow``) are spelled out for the same reason. Two decisions take a shortcut where their
answer is certain (whether C and E are inside the reach, on which elbow branch the arm
is; see :func:`_margin_over` and :func:`_branch`): those values are only compared, so the
results stay the same bits.

A path is a tuple ``(kind, fp, hc, hl, sk, sc, tk, tpx, tpy, tc, kb)`` built by
:func:`curvtrack.fast.encode_path`; a run's settings are one row of floats (``S_*``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import cast

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from curvtrack.paths.base import _GL5
from curvtrack.speed_ratios import _FAR_POLE as FAR_POLE

POLYNOMIAL, CIRCLE, LINE, WAYPOINTS = 0, 1, 2, 3
# fp: the float parameters of a path.
F_U_START, F_U_END, F_CLOSED, F_SEGMENTS, F_SEAM, F_CONVEX = 0, 1, 2, 3, 4, 5
F_A = 6  # the type's own: polynomial sigma; circle cx, cy, r, theta0, dir; line x0, y0, tx, ty
# A run's settings (angles in radians).
(
    S_LIMIT_E,
    S_LIMIT_T,
    S_SPEED_RATIO,
    S_BIG,
    S_SMALL,
    S_CURVATURE,
    S_RATE,
    S_GAIN,
    S_MAX_STEPS,
    S_MU_FIRST,
    S_KEEP_CURRENT,
    S_USE_RATE,
    S_LOOKAHEAD,
    S_CHORD,
    S_BOUNDARY,
    S_LAM0,
    S_MU0,
) = range(17)
N_SETTINGS = 17
# A run's outcome.
(
    R_STATUS,
    R_STEPS,
    R_CORR_LAMBDA,
    R_CORR_MU,
    R_SWITCHES,
    R_WORST,
    R_SUM_SQ,
    R_COUNT,
    R_MAX_THETA,
    R_U_FIRST,
    R_U_LAST,
    R_TERMINATION,
    R_TRAVERSED,
) = range(13)
N_RESULTS = 13
OK, INITIAL_POSE, UNHANDLED = 0, 1, 2
NEWTON_ITERATIONS = 8  # paths.base._NEWTON_ITERATIONS
PATH_END, WORKSPACE_BOUNDARY, MAX_STEPS = 0, 1, 2
#: ``DesiredPath.arc_length``'s 5-point rule, and how this Python's ``sum`` adds floats:
#: from 3.12 on with Neumaier's compensation, before that one addition at a time.
GL5_T = tuple(t for t, _ in _GL5)
GL5_W = tuple(w for _, w in _GL5)
COMPENSATED_SUM = sys.version_info >= (3, 12)

_jit = njit(cache=True, nogil=True, error_model="numpy")
#: Small helpers are inlined into their callers in numba's IR: a call that passes the path
#: tuple costs more than the arithmetic it does. So are the three path functions of every
#: step (the windowed search's direct case, its Newton steps, the point E and the speed
#: there): as calls, passing the tuple (some seventy words) took a fifth of a run.
_inline = njit(cache=True, nogil=True, error_model="numpy", inline="always")
#: For the hot functions of the loop, which allocate nothing (nor may anything they call):
#: without numba's reference counting (its ``_nrt`` option), reading the path tuple's arrays
#: costs no atomic increments and decrements, which took half of a run's time.
_jit_borrowed = njit(cache=True, nogil=True, error_model="numpy", _nrt=False)  # type: ignore[call-overload]


# -- numerics as CPython has them ------------------------------------------------------------


# Three LLVM operations numba does not spell, as intrinsics, cast to what they compute
# (numba's annotations describe the typing function).


def _fma_typing(typingctx, a, b, c):  # type: ignore[no-untyped-def]
    """``a * b + c`` rounded once (LLVM's ``fma``; Python has ``math.fma`` from 3.13)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


def _bits_typing(typingctx, x):  # type: ignore[no-untyped-def]
    """The bits of a float as an integer."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


def _float_typing(typingctx, i):  # type: ignore[no-untyped-def]
    """The float of the bits ``i``."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


_fma = cast("Callable[[float, float, float], float]", intrinsic(_fma_typing))
_bits = cast("Callable[[float], int]", intrinsic(_bits_typing))
_float = cast("Callable[[int], float]", intrinsic(_float_typing))


@_inline
def hypot(a: float, b: float) -> float:
    """CPython's ``math.hypot`` for two arguments, bit for bit: :func:`_hypot_scaled` with
    the scale read off the larger value's exponent bits and the exact products by ``fma``
    (the same bits as ``frexp``, ``ldexp`` and Dekker's products, in 16 ns, not 42: the
    loop takes five a step). Zeros, subnormals, infinities, NaN and the two largest
    exponents take :func:`_hypot_scaled` itself."""
    x = abs(a)
    y = abs(b)
    mx = y if y > x else x
    biased = _bits(mx) >> 52  # frexp's exponent is biased - 1022
    if not 1 <= biased <= 2044:  # (a NaN beside a finite value gives NaN here too)
        return _hypot_scaled(a, b)
    scale = _float((2045 - biased) << 52)  # ldexp(1.0, -e)
    v = x * scale
    hi = v * v
    csum, f1, f2 = _add_exact(1.0, 0.0, 0.0, hi, _fma(v, v, -hi))
    v = y * scale
    hi = v * v
    csum, f1, f2 = _add_exact(csum, f1, f2, hi, _fma(v, v, -hi))
    h = math.sqrt(csum - 1.0 + (f1 + f2))
    hi = -h * h
    csum, f1, f2 = _add_exact(csum, f1, f2, hi, _fma(-h, h, -hi))
    h += (csum - 1.0 + (f1 + f2)) / (2.0 * h)
    # h / scale: the same rounding of the same exact quotient, since 1 / scale is exact.
    return h * _float((biased + 1) << 52)


@_inline
def _add_exact(
    csum: float, f1: float, f2: float, hi: float, lo: float
) -> tuple[float, float, float]:
    """One term ``hi + lo`` (a square, exactly) into ``vector_norm``'s sum: ``csum`` the
    sum's leading part, ``f1`` and ``f2`` the products' and the sums' rounding errors."""
    s = csum + hi
    return s, f1 + lo, f2 + ((csum - s) + hi)


@_inline
def _two_prod(a: float, b: float) -> tuple[float, float]:
    """``a * b`` and its exact rounding error (Dekker)."""
    z = a * b
    t = a * 134217729.0
    ah = t - (t - a)
    al = a - ah
    t = b * 134217729.0
    bh = t - (t - b)
    bl = b - bh
    return z, ((ah * bh - z) + ah * bl + al * bh) + al * bl


@_inline
def _hypot_scaled(a: float, b: float) -> float:
    """CPython's ``math.hypot`` for two arguments, bit for bit, as CPython computes it."""
    x = abs(a)
    y = abs(b)
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    mx = y if y > x else x
    if mx == 0.0:
        return mx
    _, e = math.frexp(mx)
    tiny = 1.0
    if e < -1023:  # subnormal: CPython scales by DBL_MIN first
        tiny = 2.2250738585072014e-308
        x, y = x / tiny, y / tiny
        _, e = math.frexp(y if y > x else x)
    scale = math.ldexp(1.0, -e)
    hi, lo = _two_prod(x * scale, x * scale)
    csum, f1, f2 = _add_exact(1.0, 0.0, 0.0, hi, lo)
    hi, lo = _two_prod(y * scale, y * scale)
    csum, f1, f2 = _add_exact(csum, f1, f2, hi, lo)
    h = math.sqrt(csum - 1.0 + (f1 + f2))
    hi, lo = _two_prod(-h, h)
    csum, f1, f2 = _add_exact(csum, f1, f2, hi, lo)
    h += (csum - 1.0 + (f1 + f2)) / (2.0 * h)
    return tiny * (h / scale)


@_inline
def _min(a: float, b: float) -> float:
    return b if b < a else a


@_inline
def _max(a: float, b: float) -> float:
    return b if b > a else a


@_inline
def _bisect_right(a: np.ndarray, u: float) -> int:
    lo = 0
    hi = len(a)
    while lo < hi:
        mid = (lo + hi) // 2
        if u < a[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


# -- paths ----------------------------------------------------------------------------------


@_inline
def _horner(hc: np.ndarray, hl: np.ndarray, j: int, x: float) -> float:
    acc = 0.0
    for i in range(hl[j]):
        acc = acc * x + hc[j, i]
    return acc


@_inline
def _segment(sk: np.ndarray, u: float) -> int:
    return min(max(_bisect_right(sk, u) - 1, 0), len(sk) - 2)


@_inline
def derivatives(P, u):  # type: ignore[no-untyped-def]
    kind, fp, hc, hl, sk, sc = P[0], P[1], P[2], P[3], P[4], P[5]
    if kind == POLYNOMIAL:
        s = fp[F_A]
        x = s * u
        return (
            x,
            _horner(hc, hl, 0, x),
            s,
            s * _horner(hc, hl, 1, x),
            0.0,
            _horner(hc, hl, 2, x),
            0.0,
            s * _horner(hc, hl, 3, x),
        )
    if kind == CIRCLE:
        r, s = fp[F_A + 2], fp[F_A + 4]
        c, sn = math.cos(fp[F_A + 3] + s * u), math.sin(fp[F_A + 3] + s * u)
        return (
            fp[F_A] + r * c,
            fp[F_A + 1] + r * sn,
            -s * r * sn,
            s * r * c,
            -r * c,
            -r * sn,
            s * r * sn,
            -s * r * c,
        )
    if kind == LINE:
        return (
            fp[F_A] + fp[F_A + 2] * u,
            fp[F_A + 1] + fp[F_A + 3] * u,
            fp[F_A + 2],
            fp[F_A + 3],
            0.0,
            0.0,
            0.0,
            0.0,
        )
    k = _segment(sk, u)
    s = u - sk[k]
    a3, a2, a1, a0, b3, b2, b1, b0 = (
        sc[k, 0],
        sc[k, 1],
        sc[k, 2],
        sc[k, 3],
        sc[k, 4],
        sc[k, 5],
        sc[k, 6],
        sc[k, 7],
    )
    return (
        ((a3 * s + a2) * s + a1) * s + a0,
        ((b3 * s + b2) * s + b1) * s + b0,
        (3.0 * a3 * s + 2.0 * a2) * s + a1,
        (3.0 * b3 * s + 2.0 * b2) * s + b1,
        6.0 * a3 * s + 2.0 * a2,
        6.0 * b3 * s + 2.0 * b2,
        6.0 * a3,
        6.0 * b3,
    )


@_inline
def point(P, u):  # type: ignore[no-untyped-def]
    kind, fp = P[0], P[1]
    if kind == POLYNOMIAL:
        x = fp[F_A] * u
        return x, _horner(P[2], P[3], 0, x)
    if kind == CIRCLE:
        theta = fp[F_A + 3] + fp[F_A + 4] * u
        return fp[F_A] + fp[F_A + 2] * math.cos(theta), fp[F_A + 1] + fp[F_A + 2] * math.sin(theta)
    d = derivatives(P, u)
    return d[0], d[1]


@_inline
def at(P, u):  # type: ignore[no-untyped-def]
    """``PathPoint`` as a tuple: u, x, y, tx, ty, curvature, curvature rate."""
    kind, fp = P[0], P[1]
    if kind == CIRCLE:
        theta = fp[F_A + 3] + fp[F_A + 4] * u
        c, sn = math.cos(theta), math.sin(theta)
        s = fp[F_A + 4]
        r = fp[F_A + 2]
        return (u, fp[F_A] + r * c, fp[F_A + 1] + r * sn, -s * sn, s * c, s / r, 0.0)
    if kind == LINE:
        x, y = point(P, u)
        return (u, x, y, fp[F_A + 2], fp[F_A + 3], 0.0, 0.0)
    return _frame(u, derivatives(P, u))


@_inline
def _frame(u, d):  # type: ignore[no-untyped-def]
    """:func:`at` of a path that has :func:`derivatives` ``d`` at ``u``."""
    x, y, dx, dy, ddx, ddy, d3x, d3y = d
    v2 = dx * dx + dy * dy
    v = math.sqrt(v2)
    cross = dx * ddy - dy * ddx
    kappa = cross / (v2 * v)
    dkappa_du = (dx * d3y - dy * d3x) / (v2 * v) - 3.0 * cross * (dx * ddx + dy * ddy) / (
        v2 * v2 * v
    )
    return (u, x, y, dx / v, dy / v, kappa, dkappa_du / v)


@_inline
def speed(P, u):  # type: ignore[no-untyped-def]
    if P[0] == CIRCLE:
        return P[1][F_A + 2]
    if P[0] == LINE:
        return 1.0
    d = derivatives(P, u)
    return hypot(d[2], d[3])


@_inline
def arc_length(P, u):  # type: ignore[no-untyped-def]
    """``DesiredPath.arc_length`` (and the circle's and line's own)."""
    kind, fp = P[0], P[1]
    u = _min(_max(u, fp[F_U_START]), fp[F_U_END])
    if kind == CIRCLE:
        return fp[F_A + 2] * u
    if kind == LINE:
        return u
    tk, tc = P[6], P[9]
    k = min(_bisect_right(tk, u) - 1, len(tk) - 2)
    a = tk[k]
    h = u - a
    # sum(w * speed(a + h * t) for t, w in _GL5), as CPython's sum adds floats
    total = 0.0
    c = 0.0
    for i in range(len(GL5_T)):
        x = GL5_W[i] * speed(P, a + h * GL5_T[i])
        if COMPENSATED_SUM:
            t = total + x
            if abs(total) >= abs(x):
                c += (total - t) + x
            else:
                c += (x - t) + total
            total = t
        else:
            total += x
    if COMPENSATED_SUM and c != 0.0 and math.isfinite(c):
        total += c
    return tc[k] + h * total


@_jit_borrowed
def _refine(P, x, y, lo, u, hi):  # type: ignore[no-untyped-def]
    for _ in range(50):
        px, py, dx, dy, ddx, ddy, _a, _b = derivatives(P, u)
        ex, ey = px - x, py - y
        g = ex * dx + ey * dy
        gp = dx * dx + dy * dy + ex * ddx + ey * ddy
        if g > 0.0:
            hi = u
        else:
            lo = u
        step = g / gp if gp > 0.0 else math.inf
        new = u - step
        if not lo <= new <= hi:
            new = 0.5 * (lo + hi)
        if abs(new - u) <= 1e-13 * (1.0 + abs(u)):
            return new
        u = new
    return u


@_jit_borrowed
def _search(P, x, y, grid, n, table, work):  # type: ignore[no-untyped-def]
    """The sampled search of ``grid[:n]`` (``DesiredPath._search``); the samples' points
    and squared distances go in rows 1 to 3 of ``work`` (see :func:`scratch`)."""
    if n > work.shape[1]:
        raise ValueError("the search's scratch is too small")  # the reference takes it
    px, py, sq = 1, 2, 3
    for k in range(n):
        if table:
            work[px, k], work[py, k] = P[7][k], P[8][k]
        else:
            work[px, k], work[py, k] = point(P, grid[k])
        ex, ey = work[px, k] - x, work[py, k] - y
        work[sq, k] = ex * ex + ey * ey
    last = n - 1
    best_k = 0
    for k in range(1, n):
        if work[sq, k] < work[sq, best_k]:
            best_k = k
    best_u, best_d = grid[best_k], hypot(work[px, best_k] - x, work[py, best_k] - y)
    for k in range(n):
        left, right = max(k - 1, 0), min(k + 1, last)
        if work[sq, k] > work[sq, left] or work[sq, k] > work[sq, right]:
            continue
        kx, ky = work[px, k], work[py, k]
        spacing = _max(
            hypot(work[px, left] - kx, work[py, left] - ky),
            hypot(kx - work[px, right], ky - work[py, right]),
        )
        if hypot(kx - x, ky - y) - spacing > best_d:
            continue
        u = _refine(P, x, y, grid[left], grid[k], grid[right])
        qx, qy = point(P, u)
        d = hypot(qx - x, qy - y)
        if d < best_d:
            best_u, best_d = u, d
    return best_u


@_jit_borrowed
def _descend(P, x, y, inner, edge):  # type: ignore[no-untyped-def]
    fp = P[1]
    u_start, u_end = fp[F_U_START], fp[F_U_END]
    direction = 1.0 if edge > inner else -1.0
    limit = u_end if direction > 0.0 else u_start
    step_max = (u_end - u_start) / fp[F_SEGMENTS]
    step = _min(abs(edge - inner), step_max)
    a, b = inner, edge
    bx, by = point(P, b)
    db = hypot(bx - x, by - y)
    while True:
        c = b + direction * step
        c = _min(c, limit) if direction > 0.0 else _max(c, limit)
        cx, cy = point(P, c)
        dc = hypot(cx - x, cy - y)
        if dc >= db or c == limit:
            break
        a, b, db = b, c, dc
        step = _min(2.0 * step, step_max)
    if dc < db:
        return c
    lo, hi = _min(a, c), _max(a, c)
    u = _refine(P, x, y, lo, b, hi)
    px, py = point(P, u)
    return u if hypot(px - x, py - y) <= db else b


@_jit_borrowed
def _snap_seam(P, u):  # type: ignore[no-untyped-def]
    fp = P[1]
    if fp[F_CLOSED] != 0.0 and (fp[F_U_END] - u) * speed(P, fp[F_U_END]) <= fp[F_SEAM]:
        return fp[F_U_START]
    return u


@_jit_borrowed
def closest_global(P, x, y, work):  # type: ignore[no-untyped-def]
    kind, fp = P[0], P[1]
    u_start, u_end = fp[F_U_START], fp[F_U_END]
    if kind == LINE:
        along = (x - fp[F_A]) * fp[F_A + 2] + (y - fp[F_A + 1]) * fp[F_A + 3]
        return _min(_max(along, u_start), u_end)
    if kind == CIRCLE:
        ex, ey = x - fp[F_A], y - fp[F_A + 1]
        if ex == 0.0 and ey == 0.0:
            return u_start
        u = (fp[F_A + 4] * (math.atan2(ey, ex) - fp[F_A + 3])) % (2.0 * math.pi)
        if u <= u_end:
            return _snap_seam(P, u)
        sx, sy = point(P, u_start)
        fx, fy = point(P, u_end)
        to_start = (sx - x) ** 2 + (sy - y) ** 2
        to_end = (fx - x) ** 2 + (fy - y) ** 2
        return u_start if to_start <= to_end else u_end
    return _snap_seam(P, _search(P, x, y, P[6], len(P[6]), True, work))


@_inline
def _newton_if_convex(P, x, y, hint, lo, hi, d):  # type: ignore[no-untyped-def]
    """``DesiredPath._newton_if_convex``: Newton alone where the distance is convex, else
    NaN. ``d``: :func:`derivatives` at ``hint``, which the caller has made (the point at
    the hint, and Newton's first step, are the same bits)."""
    tk, tc, kb = P[6], P[9], P[10]
    last = len(tk) - 2
    k_lo = min(_bisect_right(tk, lo) - 1, last)
    # ``min(bisect_right(tk, hi) - 1, last)``: the window spans a table segment or two, so
    # a walk from ``k_lo`` (where ``tk[k_lo] <= lo <= hi``) is shorter than a bisection.
    k_hi = k_lo
    while k_hi < last and tk[k_hi + 1] <= hi:
        k_hi += 1
    ex, ey = d[0] - x, d[1] - y
    reach = math.sqrt(ex * ex + ey * ey) + (tc[k_hi + 1] - tc[k_lo])
    kappa = kb[k_lo]
    for k in range(k_lo + 1, k_hi + 1):
        if kb[k] > kappa:
            kappa = kb[k]
    if not kappa * reach < P[1][F_CONVEX]:
        return math.nan
    u = hint
    edge_tol = 1e-9 * (hi - lo)
    for i in range(NEWTON_ITERATIONS):
        px, py, dx, dy, ddx, ddy, _a, _b = d if i == 0 else derivatives(P, u)
        ex, ey = px - x, py - y
        gp = dx * dx + dy * dy + ex * ddx + ey * ddy
        if not gp > 0.0:
            break
        new = u - (ex * dx + ey * dy) / gp
        if not lo + edge_tol < new < hi - edge_tol:
            break
        if abs(new - u) <= 1e-13 * (1.0 + abs(u)):
            return new
        u = new
    return math.nan


@_inline
def _closest_near_direct(P, x, y, u_hint, window):  # type: ignore[no-untyped-def]
    """:func:`closest_near` where it needs no sampled search: a line or circle, or the
    convex case (:func:`_newton_if_convex`); NaN otherwise."""
    kind, fp = P[0], P[1]
    u_start, u_end = fp[F_U_START], fp[F_U_END]
    if kind == LINE:
        along = (x - fp[F_A]) * fp[F_A + 2] + (y - fp[F_A + 1]) * fp[F_A + 3]
        return _min(_max(along, u_start), u_end)
    hint = _min(_max(u_hint, u_start), u_end)
    if kind == CIRCLE:
        ex, ey = x - fp[F_A], y - fp[F_A + 1]
        if ex == 0.0 and ey == 0.0:
            return hint
        two_pi = 2.0 * math.pi
        u = fp[F_A + 4] * (math.atan2(ey, ex) - fp[F_A + 3])
        u += two_pi * round((hint - u) / two_pi)
        return _min(_max(u, u_start), u_end)
    d = derivatives(P, hint)  # for the speed there (:func:`speed`) and for Newton
    du = _max(window, 1e-6) / hypot(d[2], d[3])
    lo = _max(u_start, hint - du)
    hi = _min(u_end, hint + du)
    return _newton_if_convex(P, x, y, hint, lo, hi, d)


@_jit_borrowed
def closest_near(P, x, y, u_hint, window, work):  # type: ignore[no-untyped-def]
    u = _closest_near_direct(P, x, y, u_hint, window)
    if u == u:  # not NaN
        return u
    fp = P[1]
    u_start, u_end = fp[F_U_START], fp[F_U_END]
    hint = _min(_max(u_hint, u_start), u_end)
    du = _max(window, 1e-6) / speed(P, hint)
    lo = _max(u_start, hint - du)
    hi = _min(u_end, hint + du)
    return _closest_sampled(P, x, y, lo, hi, work)


@_jit_borrowed
def _closest_sampled(P, x, y, lo, hi, work):  # type: ignore[no-untyped-def]
    """The rest of :func:`closest_near`: the sampled search of the window (its grid in row
    0 of ``work``) and the walk on."""
    fp = P[1]
    u_start, u_end = fp[F_U_START], fp[F_U_END]
    n = max(8, math.ceil(fp[F_SEGMENTS] * (hi - lo) / (u_end - u_start)))
    if n + 1 > work.shape[1]:
        raise ValueError("the search's scratch is too small")  # the reference takes it
    grid = work[0]
    for k in range(n):
        grid[k] = lo + (hi - lo) * k / n
    grid[n] = hi
    u = _search(P, x, y, grid, n + 1, False, work)
    edge_tol = 1e-9 * (hi - lo)
    if u - lo <= edge_tol and lo > u_start:
        return _descend(P, x, y, grid[1], lo)
    if hi - u <= edge_tol and hi < u_end:
        return _descend(P, x, y, grid[n - 1], hi)
    return u


@_jit_borrowed
def _at(P, u):  # type: ignore[no-untyped-def]
    """:func:`at` without reference counting, for the loop."""
    return at(P, u)


@_inline
def _at_speed(P, u):  # type: ignore[no-untyped-def]
    """:func:`at` and :func:`speed` at ``u``, for the loop: the loop needs the speed where
    it has the point, and both come of one evaluation of the derivatives (the same bits
    as apart)."""
    if P[0] == CIRCLE or P[0] == LINE:
        return at(P, u), speed(P, u)
    d = derivatives(P, u)
    return _frame(u, d), hypot(d[2], d[3])


# -- the RR arm and its speed ratios ----------------------------------------------------------


@_inline
def _ratio(num: float, den: float) -> float:
    if den == 0.0:
        return math.copysign(math.inf, num) if num != 0.0 else math.nan
    return num / den


@_jit
def speed_ratios(l1, l2, lam, mu, tx, ty, curvature):  # type: ignore[no-untyped-def]
    """``_rr_speed_ratios``: n, n', m, m'."""
    c1, s1 = math.cos(lam), math.sin(lam)
    c12, s12 = math.cos(lam + mu), math.sin(lam + mu)
    vx, vy = l2 * c12, l2 * s12
    x_c = vx * s1 - vy * c1
    y_c = vx * c1 + vy * s1
    t_x = tx * s1 - ty * c1
    t_y = tx * c1 + ty * s1
    y_p = _ratio(x_c * t_x, t_y) + y_c
    if abs(y_p) > FAR_POLE and x_c != 0.0:
        # The pole at infinity (``speed_ratios._translating``).
        kappa = curvature if t_x <= 0.0 else -curvature
        ratio = l1 * (1.0 - l1 * kappa) / x_c
        return -1.0, ratio, -1.0, ratio
    n = _ratio(-(l1 + y_p), y_p)
    m = _ratio(-y_p, l1 + y_p)
    rx, ry = x_c, y_c - y_p
    r = hypot(rx, ry)
    if r == 0.0 or rx == 0.0 or not math.isfinite(y_p):
        return n, math.nan, m, math.nan
    ux, uy = rx / r, ry / r
    pj_y = -y_p * (l1 + y_p) / l1
    sgn_omega = -1.0 if y_p > 0.0 else 1.0
    along = sgn_omega * (-uy * t_x + ux * t_y)
    kappa = curvature if along >= 0.0 else -curvature
    d_dot_u = r - kappa * r * r * sgn_omega
    pj_x = (d_dot_u - pj_y * uy) / ux
    n_prime = _ratio(-l1 * l1 * pj_x, math.pow(y_p, 3.0))
    m_prime = _ratio(-l1 * l1 * pj_x, math.pow(l1 + y_p, 3.0))
    return n, n_prime, m, m_prime


@_inline
def _position(l1, l2, lam, mu):  # type: ignore[no-untyped-def]
    a = lam + mu
    return l1 * math.cos(lam) + l2 * math.cos(a), l1 * math.sin(lam) + l2 * math.sin(a)


@_inline
def _pose(l1, l2, lam, mu):  # type: ignore[no-untyped-def]
    """:func:`_position` and the second half of :func:`_partials` (``C_mu``) at once: the
    partials' ``C_lam`` is then ``(-y, x)``, the same bits, so four sines and cosines
    serve both."""
    a = lam + mu
    c12, s12 = l2 * math.cos(a), l2 * math.sin(a)
    return l1 * math.cos(lam) + c12, l1 * math.sin(lam) + s12, -s12, c12


@_inline
def _partials(l1, l2, lam, mu):  # type: ignore[no-untyped-def]
    """``C_lam`` and ``C_mu`` (the first four of ``RRArm.partials``); ``C_lam`` is
    ``(-y, x)`` of :func:`_position`, the same bits."""
    c1, s1 = math.cos(lam), math.sin(lam)
    a = lam + mu
    c12, s12 = l2 * math.cos(a), l2 * math.sin(a)
    x, y = l1 * c1 + c12, l1 * s1 + s12
    return -y, x, -s12, c12


@_inline
def _reach_margin(l1, l2, x, y):  # type: ignore[no-untyped-def]
    r = hypot(x, y)
    return _min((l1 + l2) - r, r - abs(l1 - l2))


#: How far an approximate reach margin may be from ``_reach_margin``'s, relative to the arm's
#: length: ``sqrt(x*x + y*y)`` is within a few ulps of CPython's ``hypot`` (here 1e-9 of the
#: length is a million times that), so outside this band the comparison is decided.
_MARGIN_BAND = 1e-9


@_inline
def _margin_over(l1, l2, x, y, threshold, strict):  # type: ignore[no-untyped-def]
    """``_reach_margin(l1, l2, x, y) > threshold`` (``>=`` unless ``strict``), decided
    without CPython's exact ``hypot`` where the approximate margin is clearly on one side:
    the loop only compares the margin, never keeps it."""
    r = math.sqrt(x * x + y * y)
    approx = _min((l1 + l2) - r, r - abs(l1 - l2))
    band = _MARGIN_BAND * (l1 + l2 + r)
    if approx > threshold + band:
        return True
    if approx < threshold - band:
        return False
    exact = _reach_margin(l1, l2, x, y)
    return exact > threshold if strict else exact >= threshold


@_inline
def _branch(mu: float) -> int:
    # sin(mu) has the sign of mu well inside (-pi, pi): no sine needed there.
    if 1e-3 < mu < 3.14:
        return 1
    if -3.14 < mu < -1e-3:
        return -1
    s = math.sin(mu)
    return 1 if s > 0.0 else (-1 if s < 0.0 else 0)


@_inline
def _abs_or_inf(value: float) -> float:
    return abs(value) if math.isfinite(value) else math.inf


# -- the tracking loop --------------------------------------------------------------------------


@_jit
def scratch(P):  # type: ignore[no-untyped-def]
    """The sampled searches' working rows (grid, x, y, squared distance), made once for
    many runs, so that nothing in the loop allocates: a window's grid has at most the
    table's segments and two more (:func:`_closest_sampled`), the global search the
    table's knots."""
    return np.empty((4, max(len(P[6]), int(P[1][F_SEGMENTS]) + 2, 9)))


@_jit_borrowed
def start_of(P, l1, l2, lam, mu, work):  # type: ignore[no-untyped-def]
    """Where a run from ``(lam, mu)`` starts: C, its closest point's parameter (by the
    global search), that point (:func:`at`), the path's speed there and the position
    error."""
    cx, cy = _position(l1, l2, lam, mu)
    u = closest_global(P, cx, cy, work)
    e, spd = _at_speed(P, u)
    return cx, cy, u, e, spd, hypot(cx - e[1], cy - e[2])


@_jit_borrowed
def track_one(P, l1, l2, st, out, trace, start, work):  # type: ignore[no-untyped-def]
    """One run of ``tracker.track`` from ``start`` (:func:`start_of` its initial pose): its
    summary figures into ``out``; the per-step position error, tangential error, correction
    flag and driving variable into ``trace`` when it has rows for them."""
    fp = P[1]
    u_start, u_end = fp[F_U_START], fp[F_U_END]
    limit_e = st[S_LIMIT_E]
    limit_t = st[S_LIMIT_T]
    big, small = st[S_BIG], st[S_SMALL]
    use_rate = st[S_USE_RATE] != 0.0
    keep_current = st[S_KEEP_CURRENT] != 0.0
    chord = st[S_CHORD] != 0.0
    max_steps = int(st[S_MAX_STEPS])
    gain = st[S_GAIN]
    lookahead = st[S_LOOKAHEAD]
    u_end_tol = 1e-9 * _max(1.0, abs(u_end))
    record = trace.shape[0]

    lam, mu = st[S_LAM0], st[S_MU0]
    cx, cy, u, e, spd, err = start
    if fp[F_CLOSED] != 0.0 and u > 0.5 * (u_start + u_end):
        # ``tracker._start_parameter``: a C just before the seam starts the loop.
        sx, sy = point(P, u_start)
        if hypot(cx - sx, cy - sy) <= limit_e:
            u = u_start
            e, spd = _at_speed(P, u)
            err = hypot(cx - e[1], cy - e[2])
    if err > limit_e:
        out[R_STATUS] = INITIAL_POSE
        return
    branch0 = _branch(mu)
    if branch0 == 0 or not _margin_over(l1, l2, cx, cy, 0.0, True):
        # The reference's singular starts: on the edge of the reach, or stretched or folded.
        out[R_STATUS] = INITIAL_POSE
        return

    driving = 1 if st[S_MU_FIRST] != 0.0 else 0  # 0: lambda, 1: mu
    corr_lambda = corr_mu = 0
    switches = 0
    count = 0
    worst = 0.0
    sum_sq = 0.0
    max_theta = 0.0
    u_first = u
    last_step = 0

    base_d = base_o = 0.0
    r1 = r2 = 0.0
    n = n_p = m = m_p = math.nan
    sign = 1.0
    h = 0.0
    vx, vy = e[3], e[4]
    theta = 0.0
    step = 0
    correction = True
    first = True
    termination = MAX_STEPS
    prev_x, prev_y = cx, cy

    while True:
        if correction:
            if first:
                tcx, tcy = e[3], e[4]
            else:
                ox, oy = cx - e[1], cy - e[2]
                side = 1.0 if (-e[4] * ox + e[3] * oy) >= 0.0 else -1.0
                approaching = vx * ox + vy * oy < 0.0
                if not approaching:
                    angle = -side * gain * abs(theta)
                    c, s = math.cos(angle), math.sin(angle)
                    tcx, tcy = c * e[3] - s * e[4], s * e[3] + c * e[4]
                elif abs(theta) > limit_t:
                    angle = gain * theta
                    c, s = math.cos(angle), math.sin(angle)
                    tcx, tcy = c * e[3] - s * e[4], s * e[3] + c * e[4]
                elif keep_current:
                    tcx, tcy = vx, vy
                else:
                    tcx, tcy = e[3], e[4]
            n, n_p, m, m_p = speed_ratios(l1, l2, lam, mu, tcx, tcy, e[5])
            own = _abs_or_inf(n_p if driving == 0 else m_p)
            other = _abs_or_inf(m_p if driving == 0 else n_p)
            if own > st[S_SPEED_RATIO] and other < own:
                driving = 1 - driving
                switches += 0 if first else 1
            if driving == 0:
                base_d, base_o, r1, r2 = lam, mu, n, n_p
            else:
                base_d, base_o, r1, r2 = mu, lam, m, m_p
            if not (math.isfinite(r1) and math.isfinite(r2)):
                out[R_STATUS] = UNHANDLED  # the reference raises SingularPoseError
                return
            p0, p1, p2, p3 = _partials(l1, l2, lam, mu)
            if driving == 0:
                dx, dy = p0 + r1 * p2, p1 + r1 * p3
            else:
                dx, dy = p2 + r1 * p0, p3 + r1 * p1
            sign = 1.0 if dx * tcx + dy * tcy >= 0.0 else -1.0
            h = 0.0
            if driving == 0:
                corr_lambda += 1
            else:
                corr_mu += 1
            first = False

        # log.append
        if count < record:
            trace[count, 0] = err
            trace[count, 1] = theta
            trace[count, 2] = 1.0 if correction else 0.0
            trace[count, 3] = driving
        count += 1
        if err > worst or count == 1:
            worst = err
        sum_sq += err * err
        if abs(theta) > max_theta or count == 1:
            max_theta = abs(theta)
        last_step = step
        u_last = u

        if u >= u_end - u_end_tol:
            termination = PATH_END
            break
        if step >= max_steps:
            termination = MAX_STEPS
            break

        kappa, rate = e[5], e[6]
        if lookahead > 0.0:
            ahead = _at(P, _min(u_end, u + lookahead / spd))
            kappa = _max(abs(kappa), abs(ahead[5]))
            rate = _max(abs(rate), abs(ahead[6]))
        coarse = abs(kappa) <= st[S_CURVATURE] and (not use_rate or abs(rate) <= st[S_RATE])
        increment = sign * (big if coarse else small)
        h += increment
        d_new = base_d + h
        o_new = base_o + (r1 + 0.5 * r2 * h) * h
        if driving == 0:
            new_lam, new_mu = d_new, o_new
        else:
            new_lam, new_mu = o_new, d_new
        if not (math.isfinite(new_lam) and math.isfinite(new_mu)):
            out[R_STATUS] = UNHANDLED  # the reference raises SingularPoseError
            return
        if _branch(new_mu) != branch0:
            termination = WORKSPACE_BOUNDARY
            break
        lam, mu = new_lam, new_mu
        step += 1
        prev_x, prev_y = cx, cy
        cx, cy, p2, p3 = _pose(l1, l2, lam, mu)

        mx, my = cx - prev_x, cy - prev_y
        moved = hypot(mx, my)
        ahead_u = u + (mx * e[3] + my * e[4]) / spd
        hint = _min(_max(ahead_u, u_start), u_end)
        window = 0.25 * (moved + err) + 1.0
        u = _closest_near_direct(P, cx, cy, hint, window)
        if u != u:  # NaN: the sampled search (a call of its own keeps the loop lean)
            u = closest_near(P, cx, cy, hint, window, work)
        e, spd = _at_speed(P, u)
        err = hypot(cx - e[1], cy - e[2])
        if chord:
            vx, vy = cx - prev_x, cy - prev_y
        else:
            p0, p1 = -cy, cx
            slope = r1 + r2 * h
            if driving == 0:
                vx, vy = p0 + slope * p2, p1 + slope * p3
            else:
                vx, vy = p2 + slope * p0, p3 + slope * p1
            vx, vy = sign * vx, sign * vy
        norm = hypot(vx, vy)
        if norm == 0.0:  # the reference raises SingularPoseError: leave the run to it
            out[R_STATUS] = UNHANDLED
            return
        vx, vy = vx / norm, vy / norm
        theta = math.atan2(e[3] * vy - e[4] * vx, e[3] * vx + e[4] * vy)
        if not _margin_over(l1, l2, cx, cy, st[S_BOUNDARY], True) or not _margin_over(
            l1, l2, e[1], e[2], 0.0, False
        ):
            if count < record:
                trace[count, 0] = err
                trace[count, 1] = theta
                trace[count, 2] = 0.0
                trace[count, 3] = driving
            count += 1
            if err > worst:
                worst = err
            sum_sq += err * err
            if abs(theta) > max_theta:
                max_theta = abs(theta)
            last_step = step
            u_last = u
            termination = WORKSPACE_BOUNDARY
            break
        correction = err > limit_e or abs(theta) > limit_t

    out[R_STATUS] = OK
    out[R_STEPS] = last_step
    out[R_CORR_LAMBDA] = corr_lambda
    out[R_CORR_MU] = corr_mu
    out[R_SWITCHES] = switches
    out[R_WORST] = worst
    out[R_SUM_SQ] = sum_sq
    out[R_COUNT] = count
    out[R_MAX_THETA] = max_theta
    out[R_U_FIRST] = u_first
    out[R_U_LAST] = u_last
    out[R_TERMINATION] = termination
    out[R_TRAVERSED] = arc_length(P, u_last) - arc_length(P, u_first)


@_jit
def track_many(P, l1, l2, settings, out, trace):  # type: ignore[no-untyped-def]
    """:func:`track_one` for every row of ``settings``; a run that raises is marked
    ``UNHANDLED`` (for the reference engine to redo), and the others go on. Runs from the
    pose of the run before (as in most sweeps) share its start, global search included."""
    lam = mu = math.nan  # the first run makes its start
    work = scratch(P)
    for i in range(settings.shape[0]):
        try:
            if not (_same(settings[i, S_LAM0], lam) and _same(settings[i, S_MU0], mu)):
                lam, mu = settings[i, S_LAM0], settings[i, S_MU0]
                start = start_of(P, l1, l2, lam, mu, work)
            track_one(P, l1, l2, settings[i], out[i], trace, start, work)
        except Exception:
            lam = mu = math.nan  # the start may be what raised: made again for the next run
            out[i, R_STATUS] = UNHANDLED


@_inline
def _same(a: float, b: float) -> bool:
    """``a`` and ``b`` are the same float, sign of zero included (NaN is never the same)."""
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)
