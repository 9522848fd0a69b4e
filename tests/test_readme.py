"""The README states what the code does: its commands are CI's, its table is the output."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from curvtrack.reproduce import reproduce, reproduction_markdown

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")


def _first_code_block() -> list[str]:
    match = re.search(r"```(?:bash)?\n(.*?)```", README, re.DOTALL)
    assert match is not None
    return [line for line in match.group(1).splitlines() if line.strip()]


def test_first_code_block_is_two_commands_and_ci_runs_the_second() -> None:
    commands = _first_code_block()
    assert len(commands) == 2
    assert "curvtrack reproduce" in commands[0]
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert commands[1] in ci


def test_reproduction_table_in_readme_is_what_the_main_job_prints() -> None:
    table = reproduction_markdown(reproduce(plot=False))
    rows = [line for line in table.splitlines() if line.startswith("|")]
    assert len(rows) == 8
    for row in rows:
        assert row in README, row


def test_figures_in_readme_are_written_by_the_main_job() -> None:
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README)
    assert figures
    main_job_out = _first_code_block()[0].split("--out")[1].split()[0]
    for figure in figures:
        assert figure.startswith(main_job_out + "/"), figure
        assert (REPO / figure).is_file(), figure


def test_the_speed_ratios_the_readme_quotes_are_those_at_the_paper_pose() -> None:
    """The README's example: its tangent and curvature are the paper's path at its start,
    and the ratios its comment quotes are what the call returns (to the digits shown)."""
    import math

    import curvtrack
    from curvtrack.config import build_run, load_track_config, packaged_config

    found = re.search(
        r"points ([\d.]+) deg from x, its curvature ([\d.e-]+) /mm\.\n.*\n"
        r"(curvtrack\.rr_speed_ratios\(.*\))\n"
        r"# n = (\S+), n' = (\S+) \(.*\), m = (\S+), m' = (\S+)\n",
        README,
    )
    assert found is not None
    angle, kappa, call, *quoted = found.groups()
    setup = build_run(load_track_config(packaged_config("paper_table1")))
    start = setup.path.at(setup.path.u_start)
    assert math.degrees(math.atan2(start.ty, start.tx)) == pytest.approx(float(angle), abs=0.005)
    assert start.curvature == pytest.approx(float(kappa), rel=0.005)
    assert f", {kappa})" in call
    t = (math.cos(math.radians(float(angle))), math.sin(math.radians(float(angle))))
    lam, mu = math.radians(-10), math.radians(20)
    got = curvtrack.rr_speed_ratios(500.0, 500.0, lam, mu, t, float(kappa))
    for text, value in zip(quoted, (got.n, got.n_prime, got.m, got.m_prime), strict=True):
        decimals = len(text.split(".")[1])
        assert f"{value:.{decimals}f}" == text


def test_the_readme_config_and_study_blocks_are_accepted_as_written(tmp_path: Path) -> None:
    """Every key the README's config and study examples show is one the validators take:
    its config is the packaged Table 1 config's, key for key, and its study the grid its
    comments describe (396 settings, "best" the fewest steps)."""
    import yaml

    from curvtrack.config import load_track_config
    from curvtrack.sweep.study import study_from_dict

    blocks = [yaml.safe_load(b) for b in re.findall(r"```yaml\n(.*?)```", README, re.DOTALL)]
    config = next(b for b in blocks if "mechanism" in b)
    file = tmp_path / "readme.yaml"
    file.write_text(yaml.safe_dump(config), encoding="utf-8")
    assert load_track_config(file) == load_track_config(REPO / "configs" / "paper_table1.yaml")
    data = next(b for b in blocks if "design" in b)
    study = study_from_dict(data, source=REPO / "studies" / "example.yaml")
    assert len(study.points()) == 3 * 6 * 11 * 2
    assert (study.metric, study.direction) == ("steps", "minimize")
