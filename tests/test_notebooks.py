"""The notebooks run: every code cell, in order, from the notebooks folder."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks() -> None:
    assert NOTEBOOKS


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(notebook: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cells = json.loads(notebook.read_text(encoding="utf-8"))["cells"]
    code = [("".join(c["source"]), k) for k, c in enumerate(cells) if c["cell_type"] == "code"]
    assert code
    monkeypatch.chdir(notebook.parent)
    namespace: dict[str, object] = {"__name__": "__notebook__"}
    for source, k in code:
        # The notebook's own asserts are the checks; a cell that raises fails the test.
        exec(compile(source, f"{notebook.name}[cell {k}]", "exec"), namespace)
    assert os.getcwd() == str(notebook.parent)
