"""The tutorial notebooks in docs/notebooks run from top to bottom, and each checks its results
against the figures the docs state (issue: from Python and Jupyter, must-show 2)."""

from pathlib import Path

import nbformat
import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "docs" / "notebooks").glob("*.ipynb"))


def test_there_are_the_four_tutorials_and_they_are_kept_without_outputs():
    assert [p.stem for p in NOTEBOOKS] == ["01-first-run", "02-pipelines", "03-sweeps-and-monte-carlo", "04-tuning"]
    for path in NOTEBOOKS:
        book = nbformat.read(path, as_version=4)
        nbformat.validate(book)
        code = [c for c in book.cells if c.cell_type == "code"]
        assert code and all(not c.outputs and c.execution_count is None for c in code), (
            f"{path.name}: clear its outputs"
        )
        assert any("assert" in c.source for c in code), f"{path.name} checks nothing against the docs"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_the_notebook_runs_and_its_results_match_the_docs(path, fmu_dir, tmp_path, monkeypatch):
    """Every cell executes in a fresh kernel (nbclient); a failing cell, an assertion against a figure
    of the docs among them, fails the test with the cell's error."""
    from nbclient import NotebookClient

    monkeypatch.setenv("BALLBOT_FMUS", str(fmu_dir))
    book = nbformat.read(path, as_version=4)
    NotebookClient(book, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    html = [o for c in book.cells for o in c.get("outputs", []) if "text/html" in o.get("data", {})]
    if "animate()" in "".join(c.source for c in book.cells):
        assert any("ballbot-anim" in o["data"]["text/html"] for o in html)  # the 3D page inline
