"""The tracking algorithm: the paper's example, invariants of the loop, termination."""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from curvtrack.mechanisms import RRArm
from curvtrack.paths import CirclePath, DesiredPath, LinePath, PolynomialPath, WaypointsPath
from curvtrack.results import TrackResult
from curvtrack.settings import Driving, TrackerSettings
from curvtrack.tracker import InitialPoseError, Termination, track

LAM0, MU0 = math.radians(-10.0), math.radians(20.0)


@pytest.fixture
def paper_run(paper_arm: RRArm, paper_path: PolynomialPath) -> TrackResult:
    return track(paper_arm, paper_path, TrackerSettings(), LAM0, MU0)


def test_table1_reproduction(paper_run: TrackResult) -> None:
    """Section 4: 115 increments, 8 speed-ratio calculations (2 mu, 6 lambda), 12.3 mm."""
    s = paper_run.summary
    assert s.steps == pytest.approx(115, rel=0.10)
    assert s.max_position_error == pytest.approx(12.3, rel=0.10)
    assert s.termination == "workspace_boundary"
    assert (s.corrections, s.corrections_mu, s.corrections_lambda) == (8, 2, 6)
    # mu drives first, then lambda to the end: one switch (the choice at the start is none).
    assert s.switches == 1
    assert s.coverage == pytest.approx(1.0, abs=0.01)
    # "a 1.7 m long desired path"
    assert s.traversed_length == pytest.approx(1700.0, rel=0.05)


def test_mu_drives_at_the_start_and_lambda_where_fig7a_shows_mu_dwell(
    paper_run: TrackResult,
) -> None:
    """Fig. 7a: lambda near a dwell at the start; between increments 50 and 70, where the
    paper shows a dwell of mu, mu moves slower than lambda and its curve against the
    increment count is flat (lambda takes its small increments there; see the README)."""
    log = paper_run.log
    assert log.driving[0] is Driving.MU
    assert all(log.driving[k] is Driving.LAMBDA for k in range(50, 71))
    lam = np.degrees(log.lam)
    mu = np.degrees(log.mu)
    # There mu moves slower than lambda, and at under half its mean rate a step.
    dmu, dlam = np.abs(np.diff(mu)), np.abs(np.diff(lam))
    assert np.all(dmu[50:70] < 0.7 * dlam[50:70])
    assert np.mean(dmu[50:70]) < 0.5 * np.mean(dmu)
    # At the start lambda moves far slower than mu.
    assert np.all(dlam[:10] < 0.5 * dmu[:10])


def test_mu_flattens_from_increment_50_to_76_by_the_small_increment_not_a_dwell(
    paper_run: TrackResult,
) -> None:
    """The README's account of Fig. 7a's span: over increments 50-76 mu moves 0.28-0.33 deg
    an increment, against 0.35-1.15 deg over 22-48, but lambda takes 0.5 deg there, not
    1.5: per degree of lambda mu moves 0.55-0.66 deg, no dwell, and its speed ratio n is
    near zero only at the correction at increment 87."""
    log = paper_run.log
    dlam = np.abs(np.diff(np.degrees(log.lam)))  # [k - 1]: increment k
    dmu = np.abs(np.diff(np.degrees(log.mu)))
    span, before = slice(49, 76), slice(21, 48)  # increments 50-76 and 22-48
    assert np.allclose(dlam[span], 0.5)
    assert np.allclose(dlam[before], 1.5)
    assert (dmu[span].min(), dmu[span].max()) == pytest.approx((0.28, 0.33), abs=0.005)
    assert (dmu[before].min(), dmu[before].max()) == pytest.approx((0.35, 1.15), abs=0.005)
    ratio = dmu / dlam
    assert (ratio[span].min(), ratio[span].max()) == pytest.approx((0.55, 0.66), abs=0.005)
    assert (ratio[before].min(), ratio[before].max()) == pytest.approx((0.23, 0.77), abs=0.005)
    n_at = {k: log.n[k] for k in range(len(log.step)) if log.correction[k]}
    assert n_at[87] == pytest.approx(0.056, abs=0.0005)
    assert all(abs(n) > 0.2 for k, n in n_at.items() if k < 87)


def test_corrections_happen_exactly_when_an_error_limit_is_exceeded(paper_run: TrackResult) -> None:
    log = paper_run.log
    st = paper_run.settings
    limit_t = math.radians(st.tangential_error_limit_deg)
    exceeded = [
        e > st.position_error_limit or abs(t) > limit_t
        for e, t in zip(log.position_error, log.tangential_error, strict=True)
    ]
    assert log.correction[0]  # the initial speed-ratio calculation
    # The last row is the end of the run, where no correction is made.
    assert log.correction[1:-1] == exceeded[1:-1]
    assert sum(log.correction) == paper_run.summary.corrections


def test_joints_follow_the_taylor_series_between_corrections(paper_run: TrackResult) -> None:
    """eq. (9)/(10) with the cumulative increment about the last correction point."""
    log = paper_run.log
    assert log.increment[0] == 0.0  # the initial pose: no step taken yet
    base = 0
    for k in range(1, len(log.step)):
        if log.correction[k - 1]:
            base = k - 1
        driving = log.driving[base]
        d, o = (log.lam, log.mu) if driving is Driving.LAMBDA else (log.mu, log.lam)
        r1, r2 = (
            (log.n[base], log.n_prime[base])
            if driving is Driving.LAMBDA
            else (
                log.m[base],
                log.m_prime[base],
            )
        )
        h = d[k] - d[base]
        assert math.isclose(h, sum(log.increment[base + 1 : k + 1]), abs_tol=1e-12)
        assert o[k] == pytest.approx(o[base] + r1 * h + 0.5 * r2 * h * h, abs=1e-12)


def test_step_size_follows_the_curvature_at_e(
    paper_run: TrackResult, paper_path: PolynomialPath
) -> None:
    log = paper_run.log
    st = paper_run.settings
    kappa = [paper_path.at(u).curvature for u in log.u]
    for k in range(1, len(log.step)):
        small = abs(kappa[k - 1]) > st.curvature_limit
        expected = st.increment_small_deg if small else st.increment_large_deg
        assert math.degrees(abs(log.increment[k])) == pytest.approx(expected)
    # The paper's path does exceed the limit somewhere, so both sizes occur.
    sizes = {round(math.degrees(abs(v)), 6) for v in log.increment[1:]}
    assert sizes == {0.5, 1.5}


@pytest.mark.parametrize("measure", ["geometric", "curvature_only"])
def test_step_size_follows_the_curvature_rate_at_e_when_the_rule_is_geometric(
    paper_arm: RRArm, paper_path: PolynomialPath, measure: str
) -> None:
    """A curvature limit no point reaches, and a rate limit within the path's rates (7e-8
    to 6e-6 mm^-2): the geometric rule takes small steps exactly where |dkappa/ds| at E is
    over the limit; the curvature-only rule never does."""
    st = TrackerSettings(curvature_limit=1.0, curvature_rate_limit=3e-6, step_rule_measure=measure)
    log = track(paper_arm, paper_path, st, LAM0, MU0).log
    rate = [paper_path.at(u).curvature_rate for u in log.u]
    for k in range(1, len(log.step)):
        small = measure == "geometric" and abs(rate[k - 1]) > st.curvature_rate_limit
        expected = st.increment_small_deg if small else st.increment_large_deg
        assert math.degrees(abs(log.increment[k])) == pytest.approx(expected)
    sizes = {round(math.degrees(abs(v)), 6) for v in log.increment[1:]}
    assert sizes == ({0.5, 1.5} if measure == "geometric" else {1.5})


def test_lower_curvature_limits_cost_steps(paper_arm: RRArm, paper_path: PolynomialPath) -> None:
    """Section 4: limits of 0.0009 make the run take more steps (the paper: 188 against 115)."""
    base = track(paper_arm, paper_path, TrackerSettings(), LAM0, MU0).summary
    low = TrackerSettings(curvature_limit=0.0009, curvature_rate_limit=0.0009)
    finer = track(paper_arm, paper_path, low, LAM0, MU0).summary
    assert finer.steps > base.steps * 1.3
    assert finer.termination == "workspace_boundary"


def test_a_lower_position_limit_lowers_the_max_error(
    paper_arm: RRArm, paper_path: PolynomialPath
) -> None:
    s = track(paper_arm, paper_path, TrackerSettings(position_error_limit=3.0), LAM0, MU0).summary
    assert s.max_position_error < 5.0
    assert s.corrections > 8


def test_step_cap(paper_arm: RRArm, paper_path: PolynomialPath) -> None:
    s = track(paper_arm, paper_path, TrackerSettings(max_steps=10), LAM0, MU0).summary
    assert s.termination == Termination.MAX_STEPS
    assert s.steps == 10
    assert 0.0 < s.coverage < 0.2


def test_path_end_inside_the_workspace(paper_arm: RRArm) -> None:
    """A straight line wholly inside the reach ends at its end, fully covered."""
    line = PolynomialPath([300.0, 0.5], 600.0, -200.0, name="line")
    lam, mu = paper_arm.inverse(*line.start, branch=1)
    r = track(paper_arm, line, TrackerSettings(), lam, mu)
    s = r.summary
    assert s.termination == "path_end"
    assert s.coverage == pytest.approx(1.0)
    assert s.traversed_length == pytest.approx(line.length)
    # Away from the correction point the Taylor series leaves even a straight line (its
    # third-order terms), so the error is bounded by the limit plus an overshoot.
    assert s.max_position_error < 1.5 * r.settings.position_error_limit


_E_PATHS: dict[str, DesiredPath] = {
    "paper": PolynomialPath((946.4, -1.0e-3, 1.0e-5, -1.0e-6), 984.807753012208, -300.0),
    "circle_loop": CirclePath((350.0, 350.0), 200.0, 0.0, 360.0),
    # A hairpin: the two legs 100 mm apart, joined by a turn of about 50 mm radius.
    "hairpin": WaypointsPath(
        [(0, 400), (300, 400), (400, 420), (420, 450), (400, 480), (300, 500), (0, 500)]
    ),
    "waypoints_loop": WaypointsPath(
        [(600.0, 0.0), (800.0, 300.0), (500.0, 600.0), (200.0, 300.0), (400.0, 100.0), (600.0, 0.0)]
    ),
}


@pytest.mark.parametrize("name", list(_E_PATHS))
def test_e_is_the_nearest_point_of_the_whole_path(name: str) -> None:
    """The paper's E minimises the distance to C over the path; the tracker searches near
    the last E only. Against brute force (20,001 samples of the path), on random settings:
    the logged error is the whole path's least distance at every row, but where a closed
    loop's E is held at its seam: at the start while C has yet to reach it, and in the
    last row, where C has passed it."""
    path = _E_PATHS[name]
    arm = RRArm(l1=500.0, l2=500.0)
    grid = np.linspace(path.u_start, path.u_end, 20_001)
    samples = np.array([path.point(float(u)) for u in grid])
    spacing = float(np.max(np.hypot(*np.diff(samples, axis=0).T)))
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(6):
        settings = TrackerSettings(
            position_error_limit=float(rng.uniform(1.0, 20.0)),
            tangential_error_limit_deg=float(rng.uniform(1.0, 15.0)),
            increment_large_deg=float(rng.uniform(1.0, 3.0)),
            increment_small_deg=float(rng.uniform(0.2, 1.0)),
            theta_gain=float(rng.uniform(0.2, 0.9)),
        )
        lam0, mu0 = arm.inverse(*path.start, 1)
        log = track(arm, path, settings, lam0, mu0 + float(rng.uniform(-0.01, 0.01))).log
        rows = len(log.position_error) - (1 if path.closed else 0)
        c = np.column_stack([log.x[:rows], log.y[:rows]])
        nearest = np.min(np.hypot(*(samples[None, :, :] - c[:, None, :]).transpose(2, 0, 1)), 1)
        err = np.asarray(log.position_error[:rows])
        held = np.asarray(log.u[:rows]) == path.u_start
        err, nearest = err[~held], nearest[~held]
        # No sample is nearer than E; sampling overestimates the least distance by at
        # most half the samples' spacing.
        assert np.all(err <= nearest + 1e-9)
        assert np.all(err >= nearest - 0.5 * spacing)
        checked += rows
    assert checked > 200


@pytest.mark.parametrize("name", ["circle_loop", "waypoints_loop"])
@pytest.mark.parametrize("turn", [-0.004, 0.004])
def test_a_loop_started_near_its_seam_is_run_once_round(name: str, turn: float) -> None:
    """C a little before the seam (its closest point at the loop's end) or after it: the
    run goes once round the loop either way, as from the start point itself."""
    path = _E_PATHS[name]
    arm = RRArm(l1=500.0, l2=500.0)
    lam0, mu0 = arm.inverse(*path.start, 1)
    at_start = track(arm, path, TrackerSettings(), lam0, mu0).summary
    nearby = track(arm, path, TrackerSettings(), lam0, mu0 + turn)
    c = (nearby.log.x[0], nearby.log.y[0])
    assert 0.0 < math.dist(c, path.start) <= TrackerSettings().position_error_limit
    assert nearby.termination is Termination.PATH_END
    assert nearby.summary.coverage == pytest.approx(1.0, abs=1e-3)
    # A loop's worth of increments (before, one step ended it as the path's end).
    assert nearby.summary.steps >= 0.9 * at_start.steps


@pytest.mark.parametrize("driving", ["lambda", "mu"])
def test_a_start_where_link_2_translates_is_tracked(driving: str) -> None:
    """At lambda = 0 with the path's tangent along y, the tangent is normal to link 1:
    the pole is at infinity. The run is the one from a pose 1e-9 rad away, whose pole is
    finite (it ended at once, at a "workspace boundary", while those ratios were NaN)."""
    arm = RRArm(l1=500.0, l2=500.0)
    line = LinePath((500.0, 500.0), (500.0, 800.0))
    settings = TrackerSettings(initial_driving=driving)
    at_infinity = track(arm, line, settings, 0.0, math.pi / 2)
    nearby = track(arm, line, settings, 1e-9, math.pi / 2)
    assert at_infinity.termination is Termination.PATH_END
    assert math.isfinite(at_infinity.log.n_prime[0])
    for key in ("steps", "corrections_lambda", "corrections_mu", "switches"):
        assert getattr(at_infinity.summary, key) == getattr(nearby.summary, key), key
    assert at_infinity.summary.coverage == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(
        at_infinity.log.position_error, nearby.log.position_error, rtol=0, atol=1e-6
    )


def test_initial_pose_far_from_the_path_is_refused(
    paper_arm: RRArm, paper_path: PolynomialPath
) -> None:
    with pytest.raises(InitialPoseError, match=r"more than position_error_limit=10"):
        track(paper_arm, paper_path, TrackerSettings(), LAM0 + 0.1, MU0)


def test_result_table_matches_the_log(paper_run: TrackResult, paper_path: DesiredPath) -> None:
    df = paper_run.to_pandas()
    assert len(df) == paper_run.summary.steps + 1
    assert df["step"].tolist() == list(range(len(df)))
    np.testing.assert_allclose(df["lambda_deg"], np.degrees(paper_run.log.lam))
    assert int(df["correction"].sum()) == paper_run.summary.corrections
    assert set(df["driving"]) == {"lambda", "mu"}
    # s is the arc length of E, increasing along a run that never turns back.
    assert np.all(np.diff(df["s"]) > 0)
    assert df["s"].iloc[-1] == pytest.approx(paper_run.summary.traversed_length, abs=1e-6)


@pytest.mark.parametrize(
    "settings",
    [
        TrackerSettings(),
        TrackerSettings(position_error_limit=3.0, increment_large_deg=2.5, theta_gain=0.9),
        TrackerSettings(speed_ratio_limit=2.0, initial_driving="lambda", max_steps=40),
    ],
)
def test_steps_csv_is_the_pandas_table_to_the_byte(
    settings: TrackerSettings,
    paper_arm: RRArm,
    paper_path: PolynomialPath,
    tmp_path: Path,
) -> None:
    """``write_steps_csv`` writes what ``to_pandas().to_csv(index=False)`` does, without
    pandas; NaN, both infinities, a negative zero and a value in exponent form included."""
    result = track(paper_arm, paper_path, settings, LAM0, MU0)
    log = result.log
    log.n[1], log.n_prime[2], log.m[3], log.m_prime[4] = math.nan, math.inf, -math.inf, -0.0
    log.x[5] = 1e16  # written in exponent form by both
    file = tmp_path / "steps.csv"
    result.write_steps_csv(file)
    assert file.read_bytes() == result.to_pandas().to_csv(index=False).encode()


def test_summary_figures_are_the_logs(paper_run: TrackResult) -> None:
    """Every figure of the summary recounted from the per-step log, by other code than
    the summary's (which both engines share)."""
    s, log = paper_run.summary, paper_run.log
    errors = np.array(log.position_error)
    assert s.max_position_error == errors.max()
    assert s.rms_position_error == pytest.approx(math.sqrt(np.mean(errors**2)))
    assert s.overshoot_pct == pytest.approx(100 * (errors.max() - 10.0) / 10.0)
    # Reported in degrees (the log holds radians).
    assert s.max_tangential_error_deg == pytest.approx(
        np.degrees(np.max(np.abs(log.tangential_error))), rel=1e-15
    )
    assert s.steps == log.step[-1] == len(log.step) - 1
    made = [d for c, d in zip(log.correction, log.driving, strict=True) if c]
    assert (s.corrections, s.corrections_lambda, s.corrections_mu) == (
        len(made),
        made.count(Driving.LAMBDA),
        made.count(Driving.MU),
    )
    assert s.switches == sum(a is not b for a, b in itertools.pairwise(log.driving))
    assert s.termination == paper_run.termination.value
    assert s.coverage == pytest.approx(s.traversed_length / s.reachable_length, rel=1e-15)


@pytest.mark.parametrize(
    ("change", "error", "message"),
    [
        (
            {"position_error_limit": 0.0},
            ValueError,
            r"^`position_error_limit > 0` must hold, but got position_error_limit=0\.0\.$",
        ),
        (
            {"tangential_error_limit_deg": -1.0},
            ValueError,
            r"^`tangential_error_limit_deg > 0` must hold, but got "
            r"tangential_error_limit_deg=-1\.0\.$",
        ),
        (
            {"curvature_limit": math.nan},
            ValueError,
            r"^`curvature_limit > 0` must hold, but got curvature_limit=nan\.$",
        ),
        (
            {"max_steps": 0},
            ValueError,
            r"^`1 <= max_steps <= 1000000000` must hold, but got max_steps=0\.$",
        ),
        # A count past 64 bits ran in the reference and as 0 steps, "ok", in a sweep.
        (
            {"max_steps": 2**63 - 1},
            ValueError,
            r"^`1 <= max_steps <= 1000000000` must hold, but got max_steps=9223372036854775807\.$",
        ),
        (
            {"increment_small_deg": 2.0},
            ValueError,
            r"^`increment_small_deg <= increment_large_deg` must hold, but got "
            r"\(increment_small_deg=2\.0, increment_large_deg=1\.5\)\.$",
        ),
        (
            {"boundary_margin": -1.0},
            ValueError,
            r"^`boundary_margin >= 0` must hold, but got boundary_margin=-1\.0\.$",
        ),
        (
            {"approach_tangent": "sideways"},
            ValueError,
            r"^`approach_tangent` must be one of current, desired, but got "
            r"approach_tangent='sideways'\.$",
        ),
        (
            {"max_steps": True},
            TypeError,
            r"^`max_steps` must be a whole number, but got max_steps=True\.$",
        ),
        (
            {"theta_gain": "0.5"},
            TypeError,
            r"^`theta_gain` must be a number, but got theta_gain='0\.5'\.$",
        ),
        # A gain of 1e308 overflowed the corrected tangent's angle (a traceback in the
        # reference, an "ok" run in the fast engine).
        (
            {"theta_gain": 1e308},
            ValueError,
            r"^`theta_gain <= 1` must hold \(a fraction of the tangential error\), but got "
            r"theta_gain=1e\+308\.$",
        ),
        (
            {"step_rule_lookahead": None},
            TypeError,
            r"^`step_rule_lookahead` must be a number, but got step_rule_lookahead=None\.$",
        ),
    ],
)
def test_settings_are_validated(change: dict, error: type[Exception], message: str) -> None:
    with pytest.raises(error, match=message) as info:
        replace(TrackerSettings(), **change)
    assert type(info.value) is error


def test_numpy_scalars_are_numbers_to_the_settings() -> None:
    import numpy as np

    settings = TrackerSettings(position_error_limit=np.float32(3.0), max_steps=np.int64(10))
    assert settings.position_error_limit == 3.0
    assert settings.max_steps == 10
    assert type(settings.max_steps) is int


@pytest.mark.parametrize(
    ("lam0", "mu0", "error", "message"),
    [
        (
            math.nan,
            MU0,
            ValueError,
            r"^`lam0` and `mu0` must be finite \(rad\), but got \(lam0=nan",
        ),
        (LAM0, math.inf, ValueError, r"`lam0` and `mu0` must be finite .*mu0=inf\)\.$"),
        # The arm stretched out straight: C on the edge of its reach, a singular pose.
        (
            0.0,
            0.0,
            InitialPoseError,
            r"C at \(1000\.000, 0\.000\) mm, on the edge of the arm's reach",
        ),
    ],
)
def test_a_start_that_cannot_be_tracked_from_is_refused(
    paper_arm: RRArm, lam0: float, mu0: float, error: type, message: str
) -> None:
    from curvtrack.paths import LinePath

    line = LinePath((1000.0, 0.0), (0.0, 500.0))
    with pytest.raises(error, match=message):
        track(paper_arm, line, TrackerSettings(), lam0, mu0)


def test_track_names_an_argument_of_the_wrong_kind(
    paper_arm: RRArm, paper_path: PolynomialPath
) -> None:
    with pytest.raises(TypeError, match=r"^`settings` must be a TrackerSettings, but got \{"):
        track(paper_arm, paper_path, {"theta_gain": 0.5}, LAM0, MU0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^`path` must be a DesiredPath, but got 'paper'"):
        track(paper_arm, "paper", TrackerSettings(), LAM0, MU0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^`lam0` must be a number, but got lam0='0\.1'\.$"):
        track(paper_arm, paper_path, TrackerSettings(), "0.1", MU0)  # type: ignore[arg-type]

    @dataclasses.dataclass
    class Unhashable:  # a plain dataclass sets __hash__ to None
        arm: RRArm

        def __getattr__(self, name: str) -> object:
            return getattr(self.arm, name)

    # It failed after the run, keying the path's memo with the mechanism.
    with pytest.raises(TypeError, match=r"^`mechanism` must be hashable \(a frozen dataclass"):
        track(Unhashable(paper_arm), paper_path, TrackerSettings(), LAM0, MU0)  # type: ignore[arg-type]


def test_every_open_choice_runs(paper_arm: RRArm, paper_path: PolynomialPath) -> None:
    """Each alternative of an open choice changes the run, and each still tracks the path."""
    base = track(paper_arm, paper_path, TrackerSettings(), LAM0, MU0).summary
    for change in (
        {"approach_tangent": "desired"},
        {"tangent_estimate": "chord"},
        {
            "step_rule_measure": "curvature_only",
            "curvature_limit": 1e-4,
            "curvature_rate_limit": 1e-9,
        },
        {"step_rule_lookahead": 100.0},
        {"initial_driving": "mu"},
    ):
        run = track(paper_arm, paper_path, TrackerSettings(**change), LAM0, MU0)
        s = run.summary
        assert s.coverage > 0.99, change
        if change == {"initial_driving": "mu"}:
            # At the paper's start |n'| is over the limit: lambda, the default, hands over
            # to mu at once (a selection, not a switch), so the two runs are one.
            assert run.log.driving[0] is Driving.MU
            assert s.to_dict() == base.to_dict()
        else:
            assert s.to_dict() != base.to_dict(), change


def test_top_level_names_are_the_modules_own() -> None:
    import curvtrack

    assert curvtrack.track is track
    assert curvtrack.TrackerSettings is TrackerSettings
    assert curvtrack.RRArm is RRArm
    with pytest.raises(AttributeError, match="no attribute 'trak'"):
        _ = curvtrack.trak  # type: ignore[attr-defined]


def test_a_path_whose_start_is_out_of_reach_has_no_coverage() -> None:
    """A reachable length of 0 (the path leaves the reach at its start, while C starts
    within the position limit of it): the coverage is 0 by both builders of the summary,
    not a division by zero."""
    from curvtrack.results import build_summary, build_summary_columns

    line = LinePath((0.0, 0.0), (10.0, 0.0))
    # One run's figures, given to each builder as it takes them (numbers, or columns).
    figures = {
        "position_error_limit": 1.0,
        "steps": 0,
        "corrections_lambda": 1,
        "corrections_mu": 0,
        "switches": 0,
        "max_position_error": 0.5,
        "sum_sq_position_error": 0.25,
        "logged": 1,
        "max_abs_tangential_error": 0.0,
    }
    one = build_summary(
        path=line,
        reachable_length=0.0,
        u_first=0.0,
        u_last=0.0,
        termination="workspace_boundary",
        **figures,
    )
    assert (one.coverage, one.reachable_length, one.traversed_length) == (0.0, 0.0, 0.0)
    many = build_summary_columns(
        path_length=line.length,
        reachable_length=0.0,
        termination=["workspace_boundary"],
        traversed_length=np.array([0.0]),
        **{key: np.array([float(value)]) for key, value in figures.items()},
    )
    assert many["coverage"].tolist() == [0.0]


def test_a_runs_repr_is_what_it_did_not_its_every_step(paper_run: TrackResult) -> None:
    """A result typed at the prompt printed every logged list: some 37,000 characters."""
    s = paper_run.summary
    text = repr(paper_run)
    assert len(text) < 300
    assert text.startswith(f"TrackResult(steps={s.steps}, corrections={s.corrections}, ")
    assert f"termination={s.termination!r}, path={paper_run.path.name!r}" in text
    assert repr(paper_run.log) == (
        f"StepLog({s.steps + 1} rows, corrections_lambda=6, corrections_mu=2, switches=1)"
    )
