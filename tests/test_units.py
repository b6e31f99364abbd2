"""Units everywhere: every metric declares one, the report and sweep outputs show them, and no
figure has an axis without a label and a unit (issue: outside use, must-show 4)."""

import re

import pytest

from scenarios.format.metrics import METRICS, metric_unit
from scenarios.format.scenario import load_scenario, scenario_files

pytestmark = pytest.mark.slow  # the full tier only: see README (fast tier: pytest -m "not slow")

UNIT = re.compile(r"\[[^\]]+\]")


def _labels(monkeypatch):
    """Collect (figure title, axes label pairs) instead of writing PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    seen = []

    def savefig(fig, path, **kw):
        axes = [ax for ax in fig.axes if ax.has_data()]
        seen.append((str(path), [(ax.get_xlabel(), ax.get_ylabel(), ax is _bottom(fig, ax)) for ax in axes]))

    monkeypatch.setattr(Figure, "savefig", savefig)
    return seen


def _bottom(fig, ax):
    """The lowest axes of ``ax``'s column (the one that carries a shared x label)."""
    column = [a for a in fig.axes if abs(a.get_position().x0 - ax.get_position().x0) < 1e-6]
    return min(column, key=lambda a: a.get_position().y0)


def _check(seen):
    assert seen
    for path, axes in seen:
        assert axes, path
        for x, y, bottom in axes:
            assert UNIT.search(y), (path, "y", y)
            if bottom:
                assert UNIT.search(x) or x == "pipeline", (path, "x", x)  # a categorical axis names its categories


def test_every_metric_of_every_scenario_has_a_unit(fmu_dir):
    seen = set()
    for f in scenario_files():
        sc = load_scenario(f, fmu_dir)
        for name, spec in sc.metrics.items():
            unit = metric_unit(spec, sc.unit)
            assert unit and "{" not in unit, (f.stem, name)
            seen.add(spec["fn"])
    assert seen <= set(METRICS)
    sc = load_scenario(scenario_files()[0].parent / "combo-kalman-geometric.toml", fmu_dir)
    assert metric_unit(sc.metrics["effort"], sc.unit) == "(N.m)2.s"
    assert metric_unit(sc.metrics["max_tilt"], sc.unit) == "deg"
    assert metric_unit(sc.metrics["final_position"], sc.unit) == "m"
    assert metric_unit(sc.metrics["attitude_estimate_error_rms"], sc.unit) == "1"  # a matrix difference


def test_every_figure_of_every_scenario_labels_its_axes_with_units(fmu_dir, tmp_path, monkeypatch):
    """Each shipped scenario, run for a few steps, with all its figures (and the default figure
    of a scenario without any); the report lists every metric with its unit."""
    from scenarios.engine.master import run
    from scenarios.outputs.results import write_report, write_results

    seen = _labels(monkeypatch)
    for f in scenario_files():
        sc = load_scenario(f, fmu_dir)
        sc = load_scenario(f, fmu_dir, stop_time=sc.start + 0.02)
        result = run(sc)
        write_results(result, tmp_path, figures=True)
        sc.figures = []  # the default figure too, of the same run
        sc.name += "-default"
        write_results(result, tmp_path, figures=True)
    _check(seen)
    report = write_report(tmp_path).read_text()
    assert "max_tilt = " in report and re.search(r"max_tilt = [\d.e+-]+ deg", report)
    assert re.search(r"effort = [\d.e+-]+ \(N\.m\)2\.s", report)


def test_sweep_figures_and_summary_carry_units(tmp_path, monkeypatch, fmu_dir):
    from scenarios.studies.sweeping import SWEEP_DIR, load_sweep, write_sweep

    seen = _labels(monkeypatch)
    roa = load_sweep(SWEEP_DIR / "roa-attitude.toml", fmu_dir)
    rows = [
        {
            "pipeline": p,
            "run": k,
            "tilt": t,
            "direction": d,
            "status": "ok",
            "message": "",
            "success": t < 40,
            "min_b3z": 0.5,
            "final_b3z": 0.9,
        }
        for k, (p, t, d) in enumerate((p, t, d) for p in roa.pipelines for t in (10.0, 50.0) for d in (0.0, 90.0))
    ]
    summary, _ = write_sweep(roa, rows, 1.0, tmp_path, "test")
    mc = load_sweep(SWEEP_DIR / "mc-uncertainty.toml", fmu_dir)
    rows = [
        {
            "pipeline": p,
            "run": k,
            "status": "ok",
            "message": "",
            "success": True,
            "min_b3z": 0.9 + 0.01 * k,
            "max_tilt": 5.0 + k,
            "effort": 1.0 + k,
        }
        for k, p in enumerate(list(mc.pipelines) * 3)
    ]
    summary_mc, _ = write_sweep(mc, rows, 1.0, tmp_path, "test")
    _check(seen)
    assert summary["units"]["tilt"] == "deg" and summary_mc["units"]["effort"] == "(N.m)2.s"
    assert all(summary_mc["units"].get(m) for m in summary_mc["metrics"][next(iter(mc.pipelines))])
