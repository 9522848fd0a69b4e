"""Speed ratios: the pole route of the paper against independent derivations."""

from __future__ import annotations

import math

import numpy as np
import pytest

import curvtrack
from curvtrack.mechanisms import RRArm
from curvtrack.speed_ratios import speed_ratios_from_partials


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _joint_space_ratios(
    l1: float, l2: float, lam: float, mu: float, t: np.ndarray, kappa: float
) -> tuple[float, float]:
    """n and n' by the notes' joint-space formula, with partials written out by hand."""
    a = lam + mu
    c_l = np.array([-l1 * math.sin(lam) - l2 * math.sin(a), l1 * math.cos(lam) + l2 * math.cos(a)])
    c_m = np.array([-l2 * math.sin(a), l2 * math.cos(a)])
    c_ll = np.array(
        [-l1 * math.cos(lam) - l2 * math.cos(a), -l1 * math.sin(lam) - l2 * math.sin(a)]
    )
    c_lm = np.array([-l2 * math.cos(a), -l2 * math.sin(a)])
    c_mm = c_lm
    n = -_cross(c_l, t) / _cross(c_m, t)
    c1 = c_l + n * c_m
    kappa_m = kappa if float(c1 @ t) > 0 else -kappa
    second = c_ll + 2 * n * c_lm + n * n * c_mm
    n_prime = (kappa_m * float(np.linalg.norm(c1)) ** 3 - _cross(c1, second)) / _cross(c1, c_m)
    return n, n_prime


def _random_cases(
    count: int, seed: int
) -> list[tuple[float, float, float, float, np.ndarray, float]]:
    """Random arms, poses, tangents and curvatures away from the singular poses."""
    rng = np.random.default_rng(seed)
    cases = []
    while len(cases) < count:
        l1, l2 = rng.uniform(100.0, 800.0, size=2)
        lam = rng.uniform(-math.pi, math.pi)
        mu = rng.choice([-1.0, 1.0]) * rng.uniform(0.15, math.pi - 0.15)
        angle = rng.uniform(-math.pi, math.pi)
        t = np.array([math.cos(angle), math.sin(angle)])
        kappa = rng.uniform(-0.01, 0.01)
        # Skip tangents almost along the polar line (pole at infinity) and dwells.
        n, _ = _joint_space_ratios(l1, l2, lam, mu, t, kappa)
        e_y = np.array([math.cos(lam), math.sin(lam)])
        if abs(float(t @ e_y)) < 0.05 or not 1e-3 < abs(n) < 1e3:
            continue
        cases.append((l1, l2, lam, mu, t, kappa))
    return cases


@pytest.mark.parametrize("case", _random_cases(400, seed=7))
def test_pole_route_matches_joint_space_formula(case: tuple) -> None:
    l1, l2, lam, mu, t, kappa = case
    got = curvtrack.rr_speed_ratios(l1, l2, lam, mu, t, kappa)
    n, n_prime = _joint_space_ratios(l1, l2, lam, mu, t, kappa)
    assert got.n == pytest.approx(n, rel=1e-9)
    assert got.n_prime == pytest.approx(n_prime, rel=1e-9, abs=1e-12)
    # eqs. (11)-(12)
    assert got.m == pytest.approx(1.0 / n, rel=1e-9)
    assert got.m_prime == pytest.approx(-n_prime / n**3, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("case", _random_cases(100, seed=11))
def test_package_joint_space_route_agrees(case: tuple) -> None:
    l1, l2, lam, mu, t, kappa = case
    arm = RRArm(l1=l1, l2=l2)
    pole = arm.speed_ratios(lam, mu, t[0], t[1], kappa)
    joint = speed_ratios_from_partials(arm.partials(lam, mu), t[0], t[1], kappa)
    for key in ("n", "n_prime", "m", "m_prime"):
        assert getattr(joint, key) == pytest.approx(getattr(pole, key), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("case", _random_cases(100, seed=3))
def test_pole_is_where_the_normal_meets_the_polar_line(case: tuple) -> None:
    """y_p by plane geometry in the global frame: intersect two lines."""
    l1, l2, lam, mu, t, kappa = case
    elbow = l1 * np.array([math.cos(lam), math.sin(lam)])
    c = elbow + l2 * np.array([math.cos(lam + mu), math.sin(lam + mu)])
    polar = elbow / l1
    normal = np.array([-t[1], t[0]])
    # elbow + y * polar = c + s * normal
    y, _ = np.linalg.solve(np.column_stack([polar, -normal]), c - elbow)
    got = curvtrack.rr_speed_ratios(l1, l2, lam, mu, t, kappa)
    assert got.y_p == pytest.approx(y, rel=1e-9, abs=1e-9)
    assert got.n == pytest.approx(-(l1 + y) / y, rel=1e-9)  # eq. (13)
    # eq. (14) relates n' and (PJ)_x.
    assert got.n_prime == pytest.approx((1 + got.n) ** 3 * got.pj_x / l1, rel=1e-9, abs=1e-12)


def test_paper_initial_pose_by_hand() -> None:
    """Section 4 start: tangent of the cubic at x = 984.81, travelled towards -x.

    By hand: y'(984.81) = -2.890843, so t = (-1, 2.890843)/3.05891. In the canonical frame
    C = (-171.010, 469.846) and t = (-0.873924, -0.486054), so
    y_p = 469.846 - 171.010 * 0.873924 / 0.486054 = 162.37 mm and n = -662.37/162.37 = -4.079.
    y''(984.81) = -0.0058889; travelled towards -x the path turns left, so its curvature is
    0.0058889 / 3.05891^3 = 2.0574e-4 /mm.
    """
    x = 500.0 * 2 * math.cos(math.radians(10.0))
    slope = -3e-6 * x * x + 2e-5 * x - 1e-3
    t = np.array([-1.0, -slope]) / math.hypot(1.0, slope)
    curvature = -(-6e-6 * x + 2e-5) / (1.0 + slope * slope) ** 1.5
    assert curvature == pytest.approx(2.0574e-4, rel=1e-4)
    got = curvtrack.rr_speed_ratios(
        500.0, 500.0, math.radians(-10.0), math.radians(20.0), t, curvature
    )
    assert got.y_p == pytest.approx(162.37, abs=0.01)
    assert got.n == pytest.approx(-4.079, abs=1e-3)
    # lambda is near a dwell: the second-order ratio with lambda driving is over the
    # paper's limit of 25, the one with mu driving far below it.
    assert abs(got.n_prime) > 25.0 > abs(got.m_prime)


def test_the_package_attribute_is_the_module_of_the_speed_ratios() -> None:
    """``curvtrack.speed_ratios`` is the module the README names for the concept (the
    package once bound its function to that name, so ``import curvtrack.speed_ratios as
    m`` gave the function), and the package's ``rr_speed_ratios`` is the module's."""
    import importlib
    import types

    import curvtrack.speed_ratios as module

    assert isinstance(module, types.ModuleType)
    assert module is importlib.import_module("curvtrack.speed_ratios")
    assert curvtrack.speed_ratios is module
    assert curvtrack.rr_speed_ratios is module.rr_speed_ratios


def test_tangent_must_be_unit() -> None:
    with pytest.raises(
        ValueError,
        match=r"^`tangent` must be a unit vector, but got tangent=\(1\.0, 1\.0\) \(norm 1\.414",
    ):
        curvtrack.rr_speed_ratios(500.0, 500.0, 0.1, 0.5, (1.0, 1.0), 0.0)


@pytest.mark.parametrize(
    ("change", "error", "message"),
    [
        # l1 = 0 divided by zero; a negative one, text and True gave numbers.
        ({"l1": 0.0}, ValueError, r"^`l1 > 0` must hold, but got l1=0\.0\.$"),
        ({"l2": -5.0}, ValueError, r"^`l2 > 0` must hold, but got l2=-5\.0\.$"),
        ({"l1": "500"}, TypeError, r"^`l1` must be a number, but got l1='500'\.$"),
        ({"l2": True}, TypeError, r"^`l2` must be a number, but got l2=True\.$"),
        ({"l1": 1e200}, ValueError, r"^`0\.001 <= l1 <= 1e9` must hold \(mm\)"),
        ({"lam": math.nan}, ValueError, r"^`lam` must be finite, but got lam=nan\.$"),
        ({"curvature": math.inf}, ValueError, r"^`curvature` must be finite"),
        # A text was read as (1, 0), three components cut to two, one an IndexError.
        ({"tangent": "10"}, TypeError, r"^`tangent` must be a vector \(tx, ty\) of two numbers"),
        ({"tangent": (1.0, 0.0, 0.0)}, TypeError, r"^`tangent` must be a vector"),
        ({"tangent": (1.0,)}, TypeError, r"^`tangent` must be a vector"),
    ],
)
def test_speed_ratios_names_a_bad_argument(change: dict, error: type, message: str) -> None:
    args = {"l1": 500.0, "l2": 500.0, "lam": 0.1, "mu": 0.5, "tangent": (1.0, 0.0)}
    args["curvature"] = 0.0
    args |= change
    with pytest.raises(error, match=message):
        curvtrack.rr_speed_ratios(**args)


def test_dwell_gives_infinite_ratio_not_an_error() -> None:
    """Tangent through the pole at the elbow: lambda dwells, n is infinite, m is zero."""
    arm = RRArm(l1=500.0, l2=300.0)
    lam, mu = 0.3, 1.1
    # At a lambda dwell C moves on the circle about the elbow: tangent = k x (C - A).
    a = lam + mu
    t = (-math.sin(a), math.cos(a))
    got = arm.speed_ratios(lam, mu, t[0], t[1], 1.0 / 300.0)
    assert got.m == pytest.approx(0.0, abs=1e-12)
    assert abs(got.n) > 1e12
    # Following the circle about the elbow needs no lambda motion at second order either.
    assert got.m_prime == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("case", _random_cases(60, seed=19))
@pytest.mark.parametrize("sense", [1.0, -1.0])
def test_the_pole_at_infinity_gives_the_joint_space_ratios(case: tuple, sense: float) -> None:
    """A tangent normal to the polar line puts the pole at infinity (link 2 translates):
    eqs. (13)-(14) are limits there, finite ones, and the joint-space formula, which has
    no pole, gives them directly."""
    l1, l2, lam, mu, _, kappa = case
    # Exactly normal: its component along (cos lam, sin lam) is s c - c s, zero.
    t = sense * np.array([math.sin(lam), -math.cos(lam)])
    got = curvtrack.rr_speed_ratios(l1, l2, lam, mu, t, kappa)
    assert math.isinf(got.y_p)
    n, n_prime = _joint_space_ratios(l1, l2, lam, mu, t, kappa)
    assert got.n == pytest.approx(n, rel=1e-9)
    assert got.n_prime == pytest.approx(n_prime, rel=1e-9, abs=1e-12)
    assert got.m == pytest.approx(1.0 / n, rel=1e-9)
    assert got.m_prime == pytest.approx(-n_prime / n**3, rel=1e-9, abs=1e-12)
    # The limit is continuous: a tangent 1e-10 rad off it gives a distant, finite pole.
    turn = 1e-10
    near = np.array(
        [
            t[0] * math.cos(turn) - t[1] * math.sin(turn),
            t[0] * math.sin(turn) + t[1] * math.cos(turn),
        ]
    )
    off = curvtrack.rr_speed_ratios(l1, l2, lam, mu, near, kappa)
    assert math.isfinite(off.y_p)
    assert off.n_prime == pytest.approx(got.n_prime, rel=1e-6, abs=1e-9)


def _departure(
    arm: RRArm, lam: float, mu: float, t: np.ndarray, kappa: float, h: float, second: bool
) -> float:
    """Distance of C after a lambda increment h from the osculating circle of the desired path."""
    r = arm.speed_ratios(lam, mu, t[0], t[1], kappa)
    n_prime = r.n_prime if second else 0.0
    c0 = np.array(arm.position(lam, mu))
    centre = c0 + np.array([-t[1], t[0]]) / kappa
    direction = float(
        np.sign(np.dot(arm.partials(lam, mu)[0:2], t) + r.n * np.dot(arm.partials(lam, mu)[2:4], t))
    )
    h = direction * h
    c = np.array(arm.position(lam + h, mu + r.n * h + 0.5 * n_prime * h * h))
    return abs(float(np.linalg.norm(c - centre)) - 1.0 / abs(kappa))


@pytest.mark.parametrize("case", _random_cases(20, seed=5))
def test_second_order_contact(case: tuple) -> None:
    """The coordinated point departs from the desired path as O(h^3); first order as O(h^2)."""
    l1, l2, lam, mu, t, kappa = case
    arm = RRArm(l1=l1, l2=l2)
    hs = np.geomspace(1e-4, 1e-3, 6)
    second = [_departure(arm, lam, mu, t, kappa, h, second=True) for h in hs]
    first = [_departure(arm, lam, mu, t, kappa, h, second=False) for h in hs]
    slope2 = np.polyfit(np.log(hs), np.log(second), 1)[0]
    slope1 = np.polyfit(np.log(hs), np.log(first), 1)[0]
    assert slope2 == pytest.approx(3.0, abs=0.15)
    assert slope1 == pytest.approx(2.0, abs=0.15)


def test_second_order_contact_on_the_paper_path(paper_arm: RRArm, paper_path) -> None:
    """The same on the real desired path, measured by its true closest point."""
    # Start exactly on the path (the paper's pose is 0.0015 mm off it).
    lam, mu = paper_arm.inverse(*paper_path.start, branch=1)
    e = paper_path.at(paper_path.u_start)
    r = paper_arm.speed_ratios(lam, mu, e.tx, e.ty, e.curvature)
    hs = np.geomspace(1e-3, 1e-2, 6)
    errors = []
    for h in hs:
        # mu drives here (lambda near a dwell); C advances for a positive mu increment.
        c = paper_arm.position(lam + r.m * h + 0.5 * r.m_prime * h * h, mu + h)
        p = paper_path.at(paper_path.closest(*c))
        errors.append(math.hypot(c[0] - p.x, c[1] - p.y))
    slope = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert slope == pytest.approx(3.0, abs=0.15)


@pytest.mark.parametrize("lam", [0.4, -0.7, 2.5])
@pytest.mark.parametrize("dwell", ["lambda", "mu"])
def test_at_a_dwell_the_other_driving_variable_has_the_same_ratios_by_either_route(
    lam: float, dwell: str
) -> None:
    """A dwell of lambda (C moving along C_mu, a tangent at right angles to A C) or of mu
    (along C_lam, at right angles to O C): the other variable still drives. Its second-
    order ratio by the joint-space route was NaN whenever either first-order ratio was
    infinite; the pole route gives it (to rounding: the dwell's ratio, 1e16 or inf, is
    the same pose's rounding either way)."""
    arm = RRArm(l1=500.0, l2=400.0)
    mu = 1.1
    cx, cy = arm.position(lam, mu)
    ax, ay = arm.elbow(lam)
    rx, ry = (cx - ax, cy - ay) if dwell == "lambda" else (cx, cy)
    norm = math.hypot(rx, ry)
    tx, ty = -ry / norm, rx / norm
    joint = speed_ratios_from_partials(arm.partials(lam, mu), tx, ty, 0.002)
    pole = curvtrack.rr_speed_ratios(500.0, 400.0, lam, mu, (tx, ty), 0.002)
    if dwell == "lambda":  # mu drives: lambda stays, m = 0
        assert joint.m == pytest.approx(0.0, abs=1e-12)
        assert math.isfinite(joint.m_prime)
        assert joint.m_prime == pytest.approx(pole.m_prime, rel=1e-9)
    else:  # lambda drives: mu stays, n = 0
        assert joint.n == pytest.approx(0.0, abs=1e-12)
        assert math.isfinite(joint.n_prime)
        assert joint.n_prime == pytest.approx(pole.n_prime, rel=1e-9)


def test_a_stretched_arm_moving_across_its_line_has_no_second_order_ratios() -> None:
    """mu = 0 and C moving at right angles to the arm: C is on the polar line and the pole
    is the elbow's far end, y_p = l2, so n = -(l1 + y_p) / y_p = -2.25 and m = 1 / n (by
    hand, for 100 and 80 mm); no increment of either joint bends C's path, so n' and m'
    are not defined."""
    from curvtrack.speed_ratios import _rr_speed_ratios

    got = _rr_speed_ratios(100.0, 80.0, 0.3, 0.0, math.cos(0.3), math.sin(0.3), 0.01)
    assert got.n == pytest.approx(-2.25, rel=1e-12)
    assert got.m == pytest.approx(-1.0 / 2.25, rel=1e-12)
    assert math.isnan(got.n_prime)
    assert math.isnan(got.m_prime)


@pytest.mark.parametrize(
    ("lam", "mu", "t"), [(0.0, 1.0, (1.0, 0.0)), (0.5, 1.0, (1.0, 0.0)), (0.5, 1.0, (0.0, 1.0))]
)
def test_tangents_along_the_axes_agree_with_the_joint_space_route(
    lam: float, mu: float, t: tuple[float, float]
) -> None:
    """A component of the tangent exactly 0, in the global frame or link 1's (lambda = 0)."""
    arm = RRArm(l1=100.0, l2=80.0)
    pole = curvtrack.rr_speed_ratios(100.0, 80.0, lam, mu, t, 0.01)
    joint = speed_ratios_from_partials(arm.partials(lam, mu), *t, 0.01)
    for name in ("n", "n_prime", "m", "m_prime"):
        assert getattr(pole, name) == pytest.approx(getattr(joint, name), rel=1e-9), name
