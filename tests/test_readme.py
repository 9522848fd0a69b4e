"""The README states what the code does: its commands are CI's, its table is the output."""

from __future__ import annotations

import re
from pathlib import Path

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
