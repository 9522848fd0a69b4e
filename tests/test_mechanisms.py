"""Kinematics of the RR arm."""

from __future__ import annotations

import math

import numpy as np
import pytest

from curvtrack.mechanisms import Mechanism, RRArm, UnreachableError

ARMS = [RRArm(l1=500.0, l2=500.0), RRArm(l1=600.0, l2=250.0), RRArm(l1=200.0, l2=450.0)]


def test_rr_satisfies_the_mechanism_protocol() -> None:
    assert isinstance(RRArm(l1=1.0, l2=1.0), Mechanism)


def test_paper_initial_pose() -> None:
    """The notes: l1 = l2 = 500, lambda0 = -10 deg, mu0 = 20 deg puts C at (984.81, 0)."""
    x, y = RRArm(l1=500.0, l2=500.0).position(math.radians(-10.0), math.radians(20.0))
    assert x == pytest.approx(984.8078, abs=1e-4)
    assert y == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("arm", ARMS)
@pytest.mark.parametrize("branch", [1, -1])
def test_inverse_then_forward_is_identity(arm: RRArm, branch: int) -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        r = rng.uniform(arm.r_min + 1e-3, arm.r_max - 1e-3)
        phi = rng.uniform(-math.pi, math.pi)
        x, y = r * math.cos(phi), r * math.sin(phi)
        lam, mu = arm.inverse(x, y, branch)
        assert arm.branch(lam, mu) == branch
        assert arm.position(lam, mu) == pytest.approx((x, y), abs=1e-9)


@pytest.mark.parametrize("arm", ARMS)
def test_forward_then_inverse_recovers_the_pose(arm: RRArm) -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        lam = rng.uniform(-math.pi, math.pi)
        mu = rng.choice([-1.0, 1.0]) * rng.uniform(0.01, math.pi - 0.01)
        got = arm.inverse(*arm.position(lam, mu), branch=1 if mu > 0 else -1)
        assert math.cos(got[0] - lam) == pytest.approx(1.0, abs=1e-12)
        assert got[1] == pytest.approx(mu, abs=1e-9)


@pytest.mark.parametrize("arm", ARMS)
def test_partials_match_finite_differences(arm: RRArm) -> None:
    rng = np.random.default_rng(3)
    h = 1e-5
    for _ in range(50):
        lam, mu = rng.uniform(-math.pi, math.pi, size=2)
        p = np.array(arm.partials(lam, mu)).reshape(5, 2)

        def c(a: float, b: float) -> np.ndarray:
            return np.array(arm.position(a, b))

        c_l = (c(lam + h, mu) - c(lam - h, mu)) / (2 * h)
        c_m = (c(lam, mu + h) - c(lam, mu - h)) / (2 * h)
        c_ll = (c(lam + h, mu) - 2 * c(lam, mu) + c(lam - h, mu)) / h**2
        c_mm = (c(lam, mu + h) - 2 * c(lam, mu) + c(lam, mu - h)) / h**2
        c_lm = (
            c(lam + h, mu + h) - c(lam + h, mu - h) - c(lam - h, mu + h) + c(lam - h, mu - h)
        ) / (4 * h * h)
        # Central differences: O(h^2) truncation; second differences lose digits to rounding.
        scale = arm.r_max
        np.testing.assert_allclose(p[0], c_l, atol=1e-6 * scale)
        np.testing.assert_allclose(p[1], c_m, atol=1e-6 * scale)
        np.testing.assert_allclose(p[2], c_ll, atol=1e-3 * scale)
        np.testing.assert_allclose(p[3], c_lm, atol=1e-3 * scale)
        np.testing.assert_allclose(p[4], c_mm, atol=1e-3 * scale)


def test_reach_margin_and_unreachable_points() -> None:
    arm = RRArm(l1=600.0, l2=250.0)
    assert arm.reach_margin(700.0, 0.0) == pytest.approx(150.0)
    assert arm.reach_margin(0.0, 400.0) == pytest.approx(50.0)  # inner radius 350
    assert arm.reach_margin(900.0, 0.0) == pytest.approx(-50.0)
    with pytest.raises(UnreachableError, match=r"outside the reachable annulus \[350, 850\] mm"):
        arm.inverse(900.0, 0.0, 1)
    with pytest.raises(UnreachableError, match="outside the reachable annulus"):
        arm.inverse(100.0, 0.0, 1)


def test_skeleton_has_the_link_lengths() -> None:
    arm = RRArm(l1=600.0, l2=250.0)
    base, elbow, c = arm.skeleton(0.4, -1.2)
    assert base == (0.0, 0.0)
    assert math.dist(base, elbow) == pytest.approx(600.0)
    assert math.dist(elbow, c) == pytest.approx(250.0)
    assert c == arm.position(0.4, -1.2)


@pytest.mark.parametrize(
    ("l1", "l2", "key"), [(0.0, 1.0, "l1"), (1.0, -2.0, "l2"), (math.nan, 1.0, "l1")]
)
def test_link_lengths_must_be_positive(l1: float, l2: float, key: str) -> None:
    with pytest.raises(ValueError, match=rf"`{key} > 0` must hold"):
        RRArm(l1=l1, l2=l2)


@pytest.mark.parametrize(
    ("l1", "l2", "key"), [(1e155, 1e155, "l1"), (500.0, 1e-300, "l2"), (1e9 * 1.0001, 1.0, "l1")]
)
def test_link_lengths_out_of_scale_are_refused(l1: float, l2: float, key: str) -> None:
    """Links of 1e155 mm overflowed the inverse kinematics' squares, links of 1e-300 mm
    divided by zero there: both tracebacks from the CLI."""
    with pytest.raises(ValueError, match=rf"^`0\.001 <= {key} <= 1e9` must hold \(mm\), but got"):
        RRArm(l1=l1, l2=l2)


def test_link_lengths_at_the_ends_of_the_scale_run() -> None:
    """A micrometre and a thousand kilometres: the inverse kinematics of a point at the
    middle of the reach gives it back."""
    for scale in (1e-3, 1e9):
        arm = RRArm(l1=scale, l2=scale)
        lam, mu = arm.inverse(scale, scale, 1)
        assert arm.position(lam, mu) == pytest.approx((scale, scale), rel=1e-12)


def test_branch_argument_is_checked() -> None:
    with pytest.raises(ValueError, match=r"`branch` must be \+1 or -1, but got branch=0"):
        RRArm(l1=1.0, l2=1.0).inverse(1.0, 0.5, 0)


@pytest.mark.parametrize("value", ["500", None, True])
def test_a_link_length_must_be_a_number(value: object) -> None:
    with pytest.raises(TypeError, match=rf"^`l1` must be a number \(mm\), but got l1={value!r}\.$"):
        RRArm(l1=value, l2=500.0)  # type: ignore[arg-type]


def test_the_joint_space_mixin_gives_an_arm_the_same_run() -> None:
    """The mixin's speed ratios (the joint-space route, from the partials) in place of the
    RR arm's own (the pole and the inflection circle): the paper's run, step for step. Its
    stub of ``partials``, mixed in first, hid the arm's and raised NotImplementedError."""
    from curvtrack.config import build_run, load_track_config, packaged_config
    from curvtrack.mechanisms import JointSpaceSpeedRatios
    from curvtrack.tracker import track

    class JointSpaceArm(JointSpaceSpeedRatios, RRArm):
        pass

    setup = build_run(load_track_config(packaged_config("paper_table1")))
    arm = JointSpaceArm(l1=500.0, l2=500.0)
    own = track(setup.mechanism, setup.path, setup.settings, setup.lam0, setup.mu0)
    mixed = track(arm, setup.path, setup.settings, setup.lam0, setup.mu0)
    assert mixed.summary.steps == own.summary.steps == 114
    assert mixed.summary.corrections == own.summary.corrections == 8
    assert mixed.log.driving == own.log.driving
    # Two derivations of the same ratios agree to rounding, and so do the runs.
    assert mixed.summary.max_position_error == pytest.approx(
        own.summary.max_position_error, rel=1e-9
    )


def test_the_branch_is_the_sign_of_sin_mu() -> None:
    arm = RRArm(l1=600.0, l2=250.0)
    assert [arm.branch(0.3, mu) for mu in (0.0, 1e-12, -1e-12, math.pi / 2, -2.0)] == [
        0,
        1,
        -1,
        1,
        -1,
    ]


def test_inverse_takes_the_whole_annulus_and_nothing_past_it() -> None:
    """The arm of 600 and 250 mm reaches 350 to 850 mm from the base: at 340 and 860 mm
    cos mu is -1.023 and 1.057 (by hand), no pose; at 350 mm the arm is folded (mu = pi),
    and a stretched pose whose cos mu rounds past 1 goes back to mu = 0."""
    arm = RRArm(l1=600.0, l2=250.0)
    for r in (340.0, 860.0):
        with pytest.raises(UnreachableError, match="outside the reachable annulus"):
            arm.inverse(r, 0.0, 1)
    lam, mu = arm.inverse(350.0, 0.0, 1)
    assert mu == pytest.approx(math.pi, abs=1e-6)
    assert arm.position(lam, mu) == pytest.approx((350.0, 0.0), abs=1e-6)
    lam, mu = arm.inverse(*arm.position(2.98094908703590, 0.0), 1)
    assert (lam, mu) == pytest.approx((2.98094908703590, 0.0), abs=1e-7)
