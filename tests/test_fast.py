"""The fast engine against the reference: the same runs, step for step, on every path type."""

from __future__ import annotations

import dataclasses
import math
import random
import sys

import numpy as np
import pytest

from curvtrack import fast
from curvtrack.mechanisms import RRArm
from curvtrack.paths import CirclePath, LinePath, PolynomialPath, WaypointsPath
from curvtrack.paths.base import DesiredPath
from curvtrack.settings import TrackerSettings
from curvtrack.tracker import InitialPoseError, SingularPoseError, track

ARM = RRArm(l1=500.0, l2=500.0)
PAPER_X_START = 500.0 * (math.cos(math.radians(-10.0)) + math.cos(math.radians(10.0)))
PATHS: dict[str, DesiredPath] = {
    "polynomial": PolynomialPath((946.4, -1.0e-3, 1.0e-5, -1.0e-6), PAPER_X_START, -300.0),
    "circle_arc": CirclePath((300.0, 400.0), 250.0, -90.0, 220.0),
    "circle_loop": CirclePath((350.0, 350.0), 200.0, 0.0, 360.0),
    "circle_clockwise": CirclePath((-200.0, 500.0), 300.0, 0.0, -270.0),
    "line": LinePath((900.0, -200.0), (-300.0, 700.0)),
    "waypoints": WaypointsPath(
        [
            (900.0, 0.0),
            (700.0, 300.0),
            (500.0, 250.0),
            (300.0, 500.0),
            (100.0, 450.0),
            (-200.0, 600.0),
        ]
    ),
    "waypoints_loop": WaypointsPath(
        [(600.0, 0.0), (800.0, 300.0), (500.0, 600.0), (200.0, 300.0), (400.0, 100.0), (600.0, 0.0)]
    ),
}
RUNS_PER_PATH = 150  # 7 paths: 1050 random settings


def _random_settings(rng: random.Random) -> TrackerSettings:
    small = rng.uniform(0.1, 1.5)
    return TrackerSettings(
        position_error_limit=rng.uniform(1.0, 20.0),
        tangential_error_limit_deg=rng.uniform(1.0, 15.0),
        speed_ratio_limit=math.exp(rng.uniform(math.log(2.0), math.log(200.0))),
        increment_large_deg=small + rng.uniform(0.0, 3.0),
        increment_small_deg=small,
        curvature_limit=math.exp(rng.uniform(math.log(1e-4), math.log(1e-2))),
        curvature_rate_limit=math.exp(rng.uniform(math.log(1e-6), math.log(1e-2))),
        theta_gain=rng.uniform(0.1, 1.0),
        max_steps=rng.choice([30, 200, 5000]),
        initial_driving=rng.choice(["lambda", "mu"]),
        approach_tangent=rng.choice(["current", "desired"]),
        step_rule_measure=rng.choice(["geometric", "curvature_only"]),
        step_rule_lookahead=rng.choice([0.0, 0.0, rng.uniform(1.0, 100.0)]),
        tangent_estimate=rng.choice(["taylor", "chord"]),
        boundary_margin=rng.choice([0.1, 0.0, rng.uniform(0.0, 20.0)]),
    )


def _start(path: DesiredPath, rng: random.Random) -> tuple[float, float]:
    """A pose on the path's start (either elbow), sometimes nudged off it."""
    lam, mu = ARM.inverse(*path.start, rng.choice([1, -1]))
    return lam + rng.uniform(-0.01, 0.01) * rng.choice([0, 1]), mu


@pytest.mark.parametrize("name", list(PATHS))
def test_fast_engine_gives_the_reference_runs(name: str) -> None:
    path = PATHS[name]
    rng = random.Random(f"fast-{name}")
    compared = 0
    for _ in range(RUNS_PER_PATH):
        settings = _random_settings(rng)
        lam0, mu0 = _start(path, rng)
        summary, steps = fast.trace(ARM, path, settings, lam0, mu0)
        try:
            ref = track(ARM, path, settings, lam0, mu0)
        except InitialPoseError:
            assert summary is None  # left to the reference, which raises
            continue
        assert summary is not None, settings
        log = ref.log
        assert len(steps) == len(log.position_error)
        assert summary.steps == ref.summary.steps
        assert summary.termination == ref.summary.termination
        assert summary.switches == log.switches
        assert summary.corrections_lambda == log.corrections_lambda
        assert summary.corrections_mu == log.corrections_mu
        assert steps[:, 2].astype(bool).tolist() == log.correction
        assert steps[:, 3].astype(int).tolist() == [0 if d == "lambda" else 1 for d in log.driving]
        np.testing.assert_allclose(steps[:, 0], log.position_error, rtol=0, atol=1e-9)
        np.testing.assert_allclose(steps[:, 1], log.tangential_error, rtol=0, atol=1e-12)
        for key, value in dataclasses.asdict(ref.summary).items():
            if isinstance(value, float):
                assert getattr(summary, key) == pytest.approx(value, rel=0, abs=1e-9), key
        compared += 1
    assert compared >= 0.8 * RUNS_PER_PATH


@pytest.mark.parametrize("driving", ["lambda", "mu"])
def test_the_fast_engine_gives_the_reference_run_with_the_pole_at_infinity(driving: str) -> None:
    """The tangent normal to link 1 at the start (lambda = 0, the path along y)."""
    line = LinePath((500.0, 500.0), (500.0, 800.0))
    settings = TrackerSettings(initial_driving=driving)
    summary, steps = fast.trace(ARM, line, settings, 0.0, math.pi / 2)
    ref = track(ARM, line, settings, 0.0, math.pi / 2)
    assert summary is not None
    assert summary.termination == ref.summary.termination == "path_end"
    assert summary.steps == ref.summary.steps
    assert steps[:, 2].astype(bool).tolist() == ref.log.correction
    np.testing.assert_allclose(steps[:, 0], ref.log.position_error, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["circle_loop", "waypoints_loop"])
def test_the_fast_engine_starts_a_loop_from_just_before_its_seam_as_the_reference(
    name: str,
) -> None:
    path = PATHS[name]
    lam0, mu0 = ARM.inverse(*path.start, 1)
    for turn in (-0.004, 0.004):
        settings = TrackerSettings()
        summary, steps = fast.trace(ARM, path, settings, lam0, mu0 + turn)
        ref = track(ARM, path, settings, lam0, mu0 + turn)
        assert summary is not None
        assert summary.termination == ref.summary.termination == "path_end"
        assert summary.steps == ref.summary.steps > 100
        assert summary.coverage == pytest.approx(ref.summary.coverage, rel=0, abs=1e-9)
        np.testing.assert_allclose(steps[:, 0], ref.log.position_error, rtol=0, atol=1e-9)


def test_the_kernels_hypot_is_pythons() -> None:
    from curvtrack import _kernel

    rng = np.random.default_rng(3)
    scales = [1e-310, 1e-3, 1.0, 1e3, 1e300]
    xs = rng.normal(size=4000) * rng.choice(scales, 4000)
    ys = rng.normal(size=4000) * rng.choice([*scales, 0.0], 4000)
    for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
        assert _kernel.hypot(x, y) == math.hypot(x, y), (x, y)


def test_the_kernels_hypot_is_pythons_at_the_edges_of_its_fast_path() -> None:
    """The exponents where the kernel's scale changes hands (the smallest normal, the two
    largest), each with neighbours, zeros, subnormals, infinities and NaN beside them."""
    from curvtrack import _kernel

    edges = [2.0**-1022, 2.0**-1021, 2.0**1021, 2.0**1022, 2.0**1023, sys.float_info.max]
    values = [0.0, 5e-324, 1e-310, 1.0, math.inf, math.nan]
    for edge in edges:
        values += [edge, math.nextafter(edge, 0.0), math.nextafter(edge, math.inf), 1.5 * edge]
    values += [-v for v in values]
    for x in values:
        for y in values:
            got, want = _kernel.hypot(x, y), math.hypot(x, y)
            assert got == want or (math.isnan(got) and math.isnan(want)), (x, y, got, want)


def test_unsupported_mechanisms_and_paths_are_left_to_the_reference() -> None:
    class MyLine(LinePath):
        pass

    assert fast.supports(ARM, PATHS["line"])
    assert not fast.supports(ARM, MyLine((0.0, 500.0), (500.0, 500.0)))


def test_the_kernels_constants_are_the_paths() -> None:
    from curvtrack import _kernel
    from curvtrack.paths import base

    assert _kernel.NEWTON_ITERATIONS == base._NEWTON_ITERATIONS
    encoded = fast.encode_path(PATHS["polynomial"])
    assert encoded.fp[_kernel.F_CONVEX] == PATHS["polynomial"].convex_margin
    assert encoded.kb.tolist() == PATHS["polynomial"]._curvature_bounds()


def test_the_kernels_arc_length_is_the_paths() -> None:
    from curvtrack import _kernel

    rng = random.Random("arc-length")
    for name, path in PATHS.items():
        encoded = fast.kernel_path(path)
        span = path.u_end - path.u_start
        knots = path._table()[0]
        us = [path.u_start, path.u_end, path.u_start - 1.0, path.u_end + 1.0, *knots[::7]]
        us += [path.u_start + span * rng.random() for _ in range(500)]
        for u in us:
            assert _kernel.arc_length(encoded, u) == path.arc_length(u), (name, u)


def test_the_kernels_searches_are_the_paths_in_their_widest_windows() -> None:
    """The sampled searches at their largest (the global one; a window wider than the path,
    from points far off it where no convexity holds) fit in the kernel's scratch rows and
    find the reference's closest point, bit for bit."""
    from curvtrack import _kernel

    rng = random.Random("searches")
    for name, path in PATHS.items():
        encoded = fast.kernel_path(path)
        work = _kernel.scratch(encoded)
        span = path.u_end - path.u_start
        for _ in range(40):
            x, y = rng.uniform(-1500.0, 1500.0), rng.uniform(-1500.0, 1500.0)
            hint = path.u_start + span * rng.random()
            window = rng.choice([1e4, 1e5, 2.0 * path.length])
            assert _kernel.closest_global(encoded, x, y, work) == path.closest(x, y), name
            near = _kernel.closest_near(encoded, x, y, hint, window, work)
            assert near == path.closest(x, y, hint, window), (name, x, y, hint, window)


@pytest.mark.parametrize("name", list(PATHS))
def test_fast_summaries_are_build_summarys_to_the_last_bit(name: str) -> None:
    """The traversed length the loop integrates is the one ``build_summary`` would."""
    from curvtrack import _kernel as k
    from curvtrack.results import build_summary
    from curvtrack.tracker import reachable_length

    path = PATHS[name]
    rng = random.Random(f"bits-{name}")
    rows = [fast.settings_row(_random_settings(rng), *_start(path, rng)) for _ in range(100)]
    _, out, _ = fast._run(ARM, path, rows, 0)
    summaries = fast.fast_summaries(ARM, path, rows)
    checked = 0
    for row, r, summary in zip(rows, out.tolist(), summaries, strict=True):
        if summary is None:
            continue
        expected = build_summary(
            path=path,
            position_error_limit=row[k.S_LIMIT_E],
            reachable_length=reachable_length(path, ARM),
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
            termination=summary.termination,
        )
        assert summary.traversed_length == expected.traversed_length
        assert summary == expected
        checked += 1
    assert checked >= 50


@pytest.mark.parametrize("name", list(PATHS))
def test_the_columns_of_many_runs_are_each_runs_settings_and_reference_summary(
    name: str,
) -> None:
    """The array forms a sweep uses: ``settings_matrix`` holds each run's settings in the
    loop's units (degrees to radians, choices to flags), and ``summary_columns`` row by
    row is the reference engine's summary of the run, to the last bit."""
    from curvtrack import _kernel as k

    path = PATHS[name]
    rng = random.Random(f"columns-{name}")
    lam0, mu0 = _start(path, rng)
    settings = [_random_settings(rng) for _ in range(60)]
    tracker = {
        f.name: [
            str(getattr(s, f.name)) if f.name in ENUM_KEYS else getattr(s, f.name) for s in settings
        ]
        for f in dataclasses.fields(TrackerSettings)
    }
    matrix = fast.settings_matrix(tracker, lam0, mu0)
    for row, s in zip(matrix.tolist(), settings, strict=True):
        assert row[k.S_LIMIT_E] == s.position_error_limit
        assert row[k.S_LIMIT_T] == s.tangential_error_limit_deg * (math.pi / 180.0)
        assert row[k.S_BIG] == s.increment_large_deg * (math.pi / 180.0)
        assert row[k.S_MAX_STEPS] == s.max_steps
        assert row[k.S_MU_FIRST] == (1.0 if s.initial_driving == "mu" else 0.0)
        assert row[k.S_CHORD] == (1.0 if s.tangent_estimate == "chord" else 0.0)
        assert (row[k.S_LAM0], row[k.S_MU0]) == (lam0, mu0)
    out = fast.run_matrix(ARM, path, matrix)
    columns = fast.summary_columns(ARM, path, matrix, out)
    checked = 0
    for i, s in enumerate(settings):
        if out[i, k.R_STATUS] != k.OK:
            continue
        expected = track(ARM, path, s, lam0, mu0).summary.to_dict()
        assert {key: _plain(values[i]) for key, values in columns.items()} == expected
        checked += 1
    assert checked >= 30


ENUM_KEYS = ("initial_driving", "approach_tangent", "step_rule_measure", "tangent_estimate")


def _plain(value: object) -> object:
    return value.item() if isinstance(value, np.generic) else value


def test_the_fast_engine_refuses_what_it_does_not_model() -> None:
    """A subclass may compute its geometry otherwise: the compiled loop would run the
    parent's, so it says so rather than give another path's results."""

    class Wider(CirclePath):
        pass

    wider = Wider((0.0, 0.0), 600.0, 0.0, 90.0)
    row = fast.settings_row(TrackerSettings(), *ARM.inverse(*wider.start, 1))
    assert not fast.supports(ARM, wider)
    with pytest.raises(
        TypeError, match=r"^the fast engine runs an RRArm on .* but got \(RRArm, Wider\)"
    ):
        fast.fast_summaries(ARM, wider, [row])
    with pytest.raises(TypeError, match=r"but got \(RRArm, Wider\)"):
        fast.run_matrix(ARM, wider, np.array([row]))


def test_a_slow_load_of_the_compiled_loop_is_told(monkeypatch: pytest.MonkeyPatch) -> None:
    """A compilation (minutes after an install) says so, after the given wait."""
    import time

    real = fast.fast_summaries

    def slow(*args: object, **kwargs: object) -> object:
        time.sleep(0.4)  # as long as a compilation, for the notice's purpose
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(fast, "fast_summaries", slow)
    notices: list[str] = []
    fast.load_compiled(notices.append, after_s=0.05)
    assert notices == [fast.COMPILE_NOTICE]


def test_the_notice_of_a_load_is_cancelled_once_it_is_done(monkeypatch: pytest.MonkeyPatch) -> None:
    """Started before the load with the wait given, cancelled after it: a load from the
    cache says nothing (a clock-free test, with the timer recorded)."""
    events: list[tuple[object, ...]] = []

    class Timer:
        def __init__(self, interval: float, function: object, args: tuple[object, ...]) -> None:
            events.append(("made", interval, function, args))
            self.daemon = False

        def start(self) -> None:
            events.append(("start",))

        def cancel(self) -> None:
            events.append(("cancel",))

    def load(*args: object, **kwargs: object) -> None:
        events.append(("load",))

    monkeypatch.setattr(fast.threading, "Timer", Timer)
    monkeypatch.setattr(fast, "fast_summaries", load)
    notice = print
    fast.load_compiled(notice, after_s=2.5)
    assert events == [
        ("made", 2.5, notice, (fast.COMPILE_NOTICE,)),
        ("start",),
        ("load",),
        ("cancel",),
    ]
    events.clear()
    fast.load_compiled()  # no notice asked for: no timer
    assert events == [("load",)]


def _singular_cases() -> list[tuple[str, RRArm, DesiredPath, TrackerSettings, float, float]]:
    """Starts and runs at singular poses, found by fuzzing the two engines against each
    other over the settings' whole ranges (480,000 draws; every other run agreed)."""
    arm = RRArm(l1=500.0, l2=500.0)
    lam = 0.02
    cx, cy = arm.position(lam, 0.0)  # stretched, and a rounding inside the reach
    folded = RRArm(l1=300.0, l2=700.0)
    lam_f = -0.7122071554540356
    fx, fy = folded.position(lam_f, -math.pi)
    dwell = TrackerSettings(
        position_error_limit=0.0663796873672911,
        tangential_error_limit_deg=180.0,
        speed_ratio_limit=1.7e308,  # never switches the driving variable
        increment_large_deg=0.10537385683988025,
        increment_small_deg=0.10537385683988025,
        curvature_limit=8.213879493053753,
        curvature_rate_limit=4.6088458197773797e-10,
        theta_gain=0.999999,
        max_steps=300,
        initial_driving="mu",
        boundary_margin=0.0,
    )
    chord = TrackerSettings(
        position_error_limit=339497852.6768988,  # C at the base, far from the path
        tangential_error_limit_deg=2.552354786911411e-06,
        speed_ratio_limit=2.147515895461484e-12,
        increment_large_deg=0.0019547351505077464,
        increment_small_deg=0.0001,
        curvature_limit=0.9580933029728065,
        curvature_rate_limit=1.1448124347884706e-05,
        theta_gain=1e-12,
        max_steps=5,
        initial_driving="mu",
        tangent_estimate="chord",
        boundary_margin=0.0,
    )
    return [
        # C on the edge of the reach, margin 0: the fast engine ran it.
        ("edge", arm, LinePath((999.0, 0.0), (500.0, 300.0)), TrackerSettings(), 0.0, 0.0),
        # mu0 = 0 exactly: NaN ratios, NaN angles that passed the branch test; the
        # reference ran on to max_steps with a coverage of 1. Folded, mu0 = -pi (whose sine
        # is not 0): NaN ratios at the first correction point.
        (
            "stretched",
            arm,
            LinePath((cx, cy), (0.5 * cx, 0.5 * cy + 100.0)),
            TrackerSettings(max_steps=50),
            lam,
            0.0,
        ),
        (
            "folded",
            folded,
            LinePath((fx, fy), (fx, fy + 300.0)),
            TrackerSettings(max_steps=50, initial_driving="mu"),
            lam_f,
            -math.pi,
        ),
        # From a regular pose (88 mm inside the reach), mu driving through a dwell of
        # lambda (no switch): lambda grew to 1e20, then NaN (a ValueError deep in the
        # circle's search).
        (
            "dwell",
            arm,
            CirclePath((-11.961159816863361, -87.76377043856156), 0.09054377092622067, 0.0, -360.0),
            dwell,
            -0.22312597904443404,
            -2.9642355780291525,
        ),
        # Folded at the base: C does not move, and the chord divided by zero.
        (
            "still",
            arm,
            CirclePath(
                (44.26828044286007, -391.52166920821963),
                473.7662326891453,
                -298.93728470607283,
                289.00997844508686,
            ),
            chord,
            1.376994752300996,
            -math.pi,
        ),
    ]


@pytest.mark.parametrize(
    ("case", "error", "message"),
    [
        ("edge", InitialPoseError, r"on the edge of the arm's reach"),
        (
            "stretched",
            InitialPoseError,
            r"with the arm stretched or folded \(mu0 = 0 deg\), a singular pose$",
        ),
        (
            "folded",
            SingularPoseError,
            r"^the run reached a singular pose at step 0 \(lambda = -40\.8065 deg, mu = -180 "
            r"deg\): the speed ratios at the correction point are not finite$",
        ),
        (
            "dwell",
            SingularPoseError,
            r"^the run reached a singular pose at step 9 \(lambda = 7\.86165e\+21 deg, mu = "
            r"-170\.576 deg\): the speed ratios at the correction point are not finite$",
        ),
        (
            "still",
            SingularPoseError,
            r"^the run reached a singular pose at step 4 \(lambda = 78\.8882 deg, mu = -180 deg\): "
            r"C does not move, so its direction of motion, and the tangential error, are not "
            r"defined$",
        ),
    ],
)
def test_a_singular_pose_is_an_error_of_the_reference_and_left_to_it_by_the_fast_engine(
    case: str, error: type[Exception], message: str
) -> None:
    """Both engines end such a run alike: the reference with an error that says so, the
    fast engine by leaving the run to it (a sweep then records the reference's error)."""
    (found,) = [c for c in _singular_cases() if c[0] == case]
    _, arm, path, settings, lam0, mu0 = found
    with pytest.raises(error, match=message):
        track(arm, path, settings, lam0, mu0)
    summary, _ = fast.trace(arm, path, settings, lam0, mu0)
    assert summary is None
