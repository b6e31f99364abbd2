"""Numbers in the docs come from runs: every generated table equals a fresh run's, and a stale
one is named and rewritten (issue: outside use, must-show 6)."""

import shutil
from dataclasses import replace

import pytest

from scenarios.outputs import doctables
from scenarios.outputs.doctables import TABLES, current, render, update

pytestmark = pytest.mark.slow  # the full tier only: see README (fast tier: pytest -m "not slow")


@pytest.mark.parametrize("name", list(TABLES))
def test_the_doc_table_equals_a_fresh_run(name, fmu_dir, table_runner):
    assert current(name) is not None, f"docs/{TABLES[name].doc} lost the markers of table '{name}'"
    assert current(name) == render(name, fmu_dir, table_runner), f"docs/{TABLES[name].doc}: run 'ballbot docs'"


def test_a_stale_table_is_named_and_rewritten(fmu_dir, tmp_path, monkeypatch, table_runner):
    docs = tmp_path / "docs"
    shutil.copytree(doctables.DOCS, docs)
    monkeypatch.setattr(doctables, "DOCS", docs)
    doc = docs / TABLES["linear-results"].doc
    fresh = current("linear-results")
    doc.write_text(doc.read_text().replace(fresh, fresh.replace("| 5.", "| 6.", 1)))
    assert update(fmu_dir, check=True, names=["linear-results"], runner=table_runner) == ["linear-results"]
    assert current("linear-results") != fresh  # --check writes nothing
    assert update(fmu_dir, names=["linear-results"], runner=table_runner) == ["linear-results"]
    assert current("linear-results") == fresh


def test_a_run_that_ended_with_an_error_is_refused_not_written_as_nan(fmu_dir, monkeypatch, table_runner):
    """A table of numeric columns from a run that failed (a failure of the EKF's FMU, faked on the
    session's run) raises, naming the table, the row and the failure, instead of rendering NaN."""

    def failing(fmu_dir, scenario, overrides):
        result = table_runner(fmu_dir, scenario, overrides)
        return replace(result, status="error", message="EkfObserver: fmi2Instantiate failed")

    with pytest.raises(
        RuntimeError, match=r"table 'ekf', row 'noisy \(seed 7\)': the run ended with error: EkfObserver"
    ):
        render("ekf", fmu_dir, failing)
