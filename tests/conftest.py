"""Shared fixtures."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from curvtrack.mechanisms import RRArm
from curvtrack.paths import PolynomialPath

#: The paper's desired path (Section 4), travelled towards decreasing x from the initial
#: pose lambda0 = -10 deg, mu0 = 20 deg; x_end lies beyond the arm's reach.
PAPER_COEFFICIENTS = (946.4, -1.0e-3, 1.0e-5, -1.0e-6)
PAPER_X_START = 500.0 * (math.cos(math.radians(-10.0)) + math.cos(math.radians(10.0)))
PAPER_X_END = -300.0

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"


@pytest.fixture(scope="session", autouse=True)
def _compiled_loop() -> None:
    """The fast engine's loop loaded once, before any test: after an install it compiles
    (minutes), and the test that met it first would time that, and print its notice."""
    from curvtrack.fast import load_compiled

    load_compiled()


@pytest.fixture
def paper_arm() -> RRArm:
    return RRArm(l1=500.0, l2=500.0)


@pytest.fixture
def paper_path() -> PolynomialPath:
    return PolynomialPath(PAPER_COEFFICIENTS, PAPER_X_START, PAPER_X_END, name="paper")


@pytest.fixture(autouse=True)
def _close_figures() -> Iterator[None]:
    """Close every matplotlib figure a test opened, without importing matplotlib early."""
    yield
    import sys

    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")


@pytest.fixture
def write_study(tmp_path: Path) -> Callable[..., Path]:
    """Write a study file into ``tmp_path``; ``{configs}`` stands for the configs folder."""

    def write(body: str, name: str = "study.yaml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(body).format(configs=CONFIGS))
        return path

    return write
