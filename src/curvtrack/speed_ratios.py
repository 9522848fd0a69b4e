"""Speed ratios: the coefficients of the coordinating Taylor series (eqs. 9-14).

Two routes live here.

* :func:`rr_speed_ratios` follows the paper for the RR arm: the pole on the polar line
  gives ``n`` (eq. 13), Euler-Savary gives the inflection-circle component ``(PJ)_x`` and
  with it ``n'`` (eq. 14); ``m`` and ``m'`` follow by eqs. (11)-(12).
* :func:`speed_ratios_from_partials` is the joint-space route: it asks that the curve
  ``C(lam, mu(lam))`` have the desired tangent and curvature. It holds for every two-DOF
  system and is what a mechanism without its own invariants uses.

:func:`rr_speed_ratios` checks its arguments and calls ``_rr_speed_ratios``, which the
tracker calls at every correction point: plain floats, unchecked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from curvtrack._numbers import is_number, require_length, require_numbers

__all__ = ["SpeedRatios", "rr_speed_ratios", "speed_ratios_from_partials"]


@dataclass(frozen=True, kw_only=True, slots=True)
class SpeedRatios:
    """First- and second-order speed ratios at one pose.

    ``n = dmu/dlam`` and ``n_prime = d2mu/dlam2`` coordinate with lambda driving (eq. 9);
    ``m = dlam/dmu`` and ``m_prime = d2lam/dmu2`` with mu driving (eq. 10). ``y_p`` (the
    pole on the polar line) and ``pj_x`` (the inflection-circle diameter's x component) are
    in the paper's canonical frame, mm; they are NaN for routes that do not use them
    (``pj_x`` also where the pole is at infinity). A ratio is ``inf`` where its driving
    variable dwells.
    """

    n: float
    n_prime: float
    m: float
    m_prime: float
    y_p: float = math.nan
    pj_x: float = math.nan


def _ratio(num: float, den: float) -> float:
    """``num / den`` that is a signed infinity, not an error, at a dwell."""
    if den == 0.0:
        return math.copysign(math.inf, num) if num != 0.0 else math.nan
    return num / den


#: Beyond this distance (mm) the pole is treated as at infinity. Its cube would overflow
#: near 5.6e102; the limit of eqs. (13)-(14) differs from them by some l1 / y_p, far
#: below rounding.
_FAR_POLE = 1e50


def _translating(l1: float, x_c: float, t_x: float, curvature: float, y_p: float) -> SpeedRatios:
    """The ratios with the pole at infinity: the tangent is normal to the polar line, and
    link 2 translates for an instant (it turns with ``1 + n = -l1 / y_p = 0``).

    Eqs. (13) and (11) tend to ``n = m = -1``. In eq. (14), ``(PJ)_x / y_p^3`` tends to
    ``(kappa - 1 / l1) / x_c``, so ``n' = m' = l1 (1 - l1 kappa) / x_c``. C then moves
    with the elbow, along -X as lambda increases: ``kappa`` is signed against that.
    """
    kappa = curvature if t_x <= 0.0 else -curvature
    ratio = l1 * (1.0 - l1 * kappa) / x_c
    return SpeedRatios(n=-1.0, n_prime=ratio, m=-1.0, m_prime=ratio, y_p=y_p, pj_x=math.nan)


def _rr_speed_ratios(
    l1: float, l2: float, lam: float, mu: float, tx: float, ty: float, curvature: float
) -> SpeedRatios:
    """Speed ratios of the RR arm by the pole and the inflection circle (Section 4).

    ``(tx, ty)`` is the desired unit tangent in the global frame and ``curvature`` the
    signed curvature (1/mm, positive turning left) relative to that tangent.
    """
    c1, s1 = math.cos(lam), math.sin(lam)
    c12, s12 = math.cos(lam + mu), math.sin(lam + mu)
    # Canonical frame: origin at the elbow A, Y along the polar line A*->A, X = Y turned -90 deg.
    # C - A is link 2; rotate it and the tangent into that frame.
    vx, vy = l2 * c12, l2 * s12
    x_c = vx * s1 - vy * c1
    y_c = vx * c1 + vy * s1
    t_x = tx * s1 - ty * c1
    t_y = tx * c1 + ty * s1

    # The pole: the polar line (x = 0) meets the normal to the tangent through C.
    y_p = _ratio(x_c * t_x, t_y) + y_c
    if abs(y_p) > _FAR_POLE and x_c != 0.0:
        return _translating(l1, x_c, t_x, curvature, y_p)
    n = _ratio(-(l1 + y_p), y_p)  # eq. (13)
    m = _ratio(-y_p, l1 + y_p)  # eq. (11), written so that it stays finite where n is not

    # Euler-Savary: PC^2 = WC * CC0 fixes the component of the inflection-circle diameter
    # PJ along PC; the first-order motion fixes (PJ)_y = n l1 / (1 + n)^2.
    rx, ry = x_c, y_c - y_p
    r = math.hypot(rx, ry)
    if r == 0.0 or rx == 0.0 or not math.isfinite(y_p):
        # C at the pole or on the polar line: the arm is stretched or folded.
        return SpeedRatios(n=n, n_prime=math.nan, m=m, m_prime=math.nan, y_p=y_p, pj_x=math.nan)
    ux, uy = rx / r, ry / r
    pj_y = -y_p * (l1 + y_p) / l1
    # Curvature relative to the direction C moves when lambda increases: the body turns
    # about P with omega = 1 + n = -l1 / y_p, so C moves along sgn(omega) * (k x PC).
    sgn_omega = -1.0 if y_p > 0.0 else 1.0
    along = sgn_omega * (-uy * t_x + ux * t_y)
    kappa = curvature if along >= 0.0 else -curvature
    d_dot_u = r - kappa * r * r * sgn_omega
    pj_x = (d_dot_u - pj_y * uy) / ux
    # eq. (14), n' = (1 + n)^3 (PJ)_x / l1, and eq. (12), m' = -n'/n^3, both written in y_p
    # so that neither overflows at the other's dwell.
    n_prime = _ratio(-l1 * l1 * pj_x, y_p**3)
    m_prime = _ratio(-l1 * l1 * pj_x, (l1 + y_p) ** 3)
    return SpeedRatios(n=n, n_prime=n_prime, m=m, m_prime=m_prime, y_p=y_p, pj_x=pj_x)


def rr_speed_ratios(
    l1: float,
    l2: float,
    lam: float,
    mu: float,
    tangent: Sequence[float],
    curvature: float,
) -> SpeedRatios:
    """Speed ratios of an RR arm with links ``l1``, ``l2`` (mm) at pose ``(lam, mu)`` (rad),
    by the pole and the inflection circle (Section 4).

    ``tangent`` is the desired unit tangent at C in the global frame; ``curvature`` (1/mm)
    is signed relative to it, positive turning left. Arguments of the wrong kind are a
    ``TypeError`` and values out of range a ``ValueError``, each naming the argument.
    """
    require_numbers(l1=l1, l2=l2, lam=lam, mu=mu, curvature=curvature)
    require_length("l1", l1)
    require_length("l2", l2)
    for key, value in (("lam", lam), ("mu", mu), ("curvature", curvature)):
        if not math.isfinite(value):
            raise ValueError(f"`{key}` must be finite, but got {key}={value!r}.")
    try:
        parts: tuple[object, ...] = tuple(tangent)
    except TypeError:
        parts = ()
    if isinstance(tangent, str | bytes) or len(parts) != 2 or not all(map(is_number, parts)):
        raise TypeError(
            f"`tangent` must be a vector (tx, ty) of two numbers, but got tangent={tangent!r}."
        )
    tx, ty = float(parts[0]), float(parts[1])  # type: ignore[arg-type]
    norm = math.hypot(tx, ty)
    if not math.isclose(norm, 1.0, rel_tol=1e-6):
        raise ValueError(
            f"`tangent` must be a unit vector, but got tangent=({tx!r}, {ty!r}) (norm {norm!r})."
        )
    return _rr_speed_ratios(
        float(l1), float(l2), float(lam), float(mu), tx / norm, ty / norm, float(curvature)
    )


def speed_ratios_from_partials(
    partials: Sequence[float], tx: float, ty: float, curvature: float
) -> SpeedRatios:
    """Speed ratios from the partial derivatives of C (the joint-space route).

    ``partials`` holds ``C_lam, C_mu, C_lamlam, C_lammu, C_mumu`` as ten floats. The
    coordinated curve ``C(lam, mu(lam))`` must be tangent to ``(tx, ty)`` and have the
    given curvature relative to that tangent.
    """
    lx, ly, mx, my, llx, lly, lmx, lmy, mmx, mmy = partials
    n = _ratio(-(lx * ty - ly * tx), mx * ty - my * tx)
    m = _ratio(-(mx * ty - my * tx), lx * ty - ly * tx)
    # Each driving variable on its own: at a dwell of one (its ratio infinite) the other
    # still drives, with finite ratios.
    c_l, c_m, c_ll, c_lm, c_mm = (lx, ly), (mx, my), (llx, lly), (lmx, lmy), (mmx, mmy)
    t = (tx, ty)
    n_prime = _second_order(n, c_l, c_m, c_ll, c_lm, c_mm, t, curvature)
    m_prime = _second_order(m, c_m, c_l, c_mm, c_lm, c_ll, t, curvature)
    return SpeedRatios(n=n, n_prime=n_prime, m=m, m_prime=m_prime)


def _second_order(
    r: float,
    c_a: tuple[float, float],
    c_b: tuple[float, float],
    c_aa: tuple[float, float],
    c_ab: tuple[float, float],
    c_bb: tuple[float, float],
    t: tuple[float, float],
    curvature: float,
) -> float:
    """The second-order ratio r' of the other variable ``b`` when ``a`` drives with the
    first-order ratio ``r`` (NaN when ``r`` is not finite, at a dwell of ``a``): the curve
    ``C' = C_a + r C_b``, ``C'' = C_aa + 2r C_ab + r^2 C_bb + r' C_b`` has the given
    curvature along the tangent ``t``, ``C' x C'' = kappa |C'|^3``."""
    if not math.isfinite(r):
        return math.nan
    cx, cy = c_a[0] + r * c_b[0], c_a[1] + r * c_b[1]
    sx = c_aa[0] + 2 * r * c_ab[0] + r * r * c_bb[0]
    sy = c_aa[1] + 2 * r * c_ab[1] + r * r * c_bb[1]
    speed = math.hypot(cx, cy)
    kappa = curvature if cx * t[0] + cy * t[1] >= 0.0 else -curvature
    return _ratio(kappa * speed**3 - (cx * sy - cy * sx), cx * c_b[1] - cy * c_b[0])
