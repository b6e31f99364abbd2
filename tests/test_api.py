"""The Python API (scenarios.run, sweep and their results) agrees with the command line, and its
signals are the recorded physics with their units (issue: from Python and Jupyter, must-show 1)."""

import json
import subprocess

import numpy as np
import pytest
from conftest import cli_args

import scenarios
from scenarios.format.scenario import ScenarioError

STATION = "station-smc-s2"


@pytest.fixture(scope="module")
def short(fmu_dir):
    """station-smc-s2 for its first 1.5 s through the API."""
    return scenarios.run(STATION, stop=1.5, fmus=fmu_dir)


def test_signals_are_numpy_with_units_and_the_shapes_of_their_vectors_and_matrices(short):
    p, R_b, t = short.signals["plant.p"], short.signals["plant.R_b"], short.t
    assert (p.shape, p.unit, t.unit) == ((len(t), 2), "m", "s")
    assert R_b.shape == (len(t), 3, 3) and R_b.unit == "1"
    assert np.allclose(np.einsum("nji,njk->nik", R_b, R_b), np.eye(3), atol=1e-12)  # rotations: R^T R = I
    assert np.allclose(np.linalg.det(R_b), 1.0, atol=1e-12)
    assert np.array_equal(R_b[:, 1, 2], short.signals["plant.R_b[2,3]"])  # row 2, column 3
    assert np.array_equal(R_b[:, :, 2], short.signals["plant.b3"])  # b3 is R_b's third column
    assert short.signals["plant.omega_b"].unit == "rad/s" and short.signals["ctrl.tau"].unit == "N.m"
    assert p[:10].unit == "m"  # a slice is the same quantity
    with pytest.raises(ValueError, match="read-only"):
        p[0, 0] = 1.0  # the recorded run stays what ran
    assert type(p * 2) is np.ndarray and type(p.max()) is not type(p)  # a computation's unit is the caller's
    with pytest.raises(KeyError, match=r"'plant.pp' is not recorded; did you mean 'plant.p'"):
        short.signals["plant.pp"]


def test_metrics_expectations_and_status_come_with_the_result(short):
    assert short.status == "ok" and short.name == STATION
    assert short.metric_units["effort"] == "(N.m)2.s" and short.metric_units["max_tilt"] == "deg"
    assert short.metrics["max_tilt"] == pytest.approx(48.439, abs=1e-3)  # the 5-5-1 initial tilt
    assert short.expectations["final_error"]["evaluated"] and not short.expectations["final_error"]["passed"]
    assert not short.passed  # 1.5 s is too short to be back at the station
    assert repr(short) == f"<Result {STATION}: ok, {len(short.t)} rows, expectations FAILED>"


def test_to_pandas_is_the_recorded_table_indexed_by_time(short):
    df = short.to_pandas()
    assert list(df.columns) == list(short.signals)
    assert np.array_equal(df.index.to_numpy(), short.t) and df.index.name == "time"
    assert np.array_equal(df["plant.p[2]"].to_numpy(), short.signals["plant.p[2]"])
    assert df.attrs["units"]["plant.v[1]"] == "m/s" and df.attrs["units"]["time"] == "s"


def test_plot_draws_a_panel_per_signal_with_units_or_the_scenarios_own_figures(short):
    import matplotlib.pyplot as plt

    fig = short.plot("plant.p", "ctrl.tau")
    axes = fig.get_axes()
    assert [ax.get_ylabel() for ax in axes] == ["plant.p\n[m]", "ctrl.tau\n[N.m]"]
    assert np.array_equal(axes[0].get_lines()[1].get_ydata(), short.signals["plant.p[2]"])
    figures = short.plot()
    assert [f.texts[0].get_text() for f in figures] == [s["title"] for s in short.scenario.figures]
    with pytest.raises(KeyError, match="plant.nope"):
        short.plot("plant.nope")
    plt.close("all")


def test_bad_input_is_refused_before_anything_runs_naming_the_key(fmu_dir, tmp_path):
    with pytest.raises(
        ScenarioError, match=r"\[--set ctrl.kk\] FMU 'GeometricController' has no parameter 'kk'; did you mean 'k'"
    ):
        scenarios.run(STATION, set={"ctrl.kk": 1.0}, fmus=fmu_dir)
    with pytest.raises(ScenarioError, match=r"unknown scenario 'station-smc-s3'.*did you mean .*station-smc-s2\b"):
        scenarios.run("station-smc-s3", fmus=fmu_dir)
    with pytest.raises(ScenarioError, match=r"no FMUs in .*run 'ballbot build'"):
        scenarios.run(STATION, fmus=tmp_path)
    sc = scenarios.load(STATION, stop=0.1, fmus=fmu_dir)
    with pytest.raises(ScenarioError, match="set, stop and fmus apply when the scenario is loaded"):
        scenarios.run(sc, stop=0.2)


@pytest.mark.slow
def test_the_api_and_ballbot_run_write_identical_rows_and_metrics(fmu_dir, tmp_path):
    """Must-show 1: station-smc-s2 through scenarios.run and through `ballbot run` (a process of
    its own), with the same --set: identical CSV rows, metrics and expectations."""
    overrides = {"ctrl.k": 25.0}
    api_out, cli_out = tmp_path / "api", tmp_path / "cli"
    result = scenarios.run(STATION, set=overrides, fmus=fmu_dir)
    api_summary = result.save(api_out, figures=False)
    cmd = cli_args(fmu_dir, cli_out, "run", STATION, "--set", "ctrl.k=25.0", "--no-figures")
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (api_out / f"{STATION}.csv").read_bytes() == (cli_out / f"{STATION}.csv").read_bytes()
    cli_summary = json.loads((cli_out / f"{STATION}.json").read_text())
    for key in ("metrics", "metric_units", "expectations", "overrides", "status", "passed", "units"):
        assert api_summary[key] == cli_summary[key], key
    assert result.passed and cli_summary["passed"]
    _metrics_agree_with_the_csv(result.metrics, cli_out / f"{STATION}.csv")


def _metrics_agree_with_the_csv(metrics, csv_path):
    """The metrics against the columns of the other process's CSV, by other formulations: the
    least b3z is the least R_b[3,3] (b3 is R_b's third column, a signal of its own), the largest
    tilt the largest angle atan2(|b3_xy|, b3z), the final error |p| of the last row, and the
    settling time the first sample from which |p| stays within 1 cm, the one before outside."""
    import csv

    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    col = lambda name: np.array([float(r[name]) for r in rows])  # noqa: E731
    t, p = col("time"), np.hypot(col("plant.p[1]"), col("plant.p[2]"))
    assert metrics["min_b3z"] == pytest.approx(col("plant.R_b[3,3]").min(), rel=1e-12)
    tilt = np.degrees(np.arctan2(np.hypot(col("plant.b3[1]"), col("plant.b3[2]")), col("plant.b3[3]")))
    assert metrics["max_tilt"] == pytest.approx(tilt.max(), rel=1e-9)
    assert metrics["final_error"] == pytest.approx(p[-1], rel=1e-12)
    k = int(np.searchsorted(t, metrics["settling"]))
    assert t[k] == metrics["settling"] and np.all(p[k:] <= 0.01) and p[k - 1] > 0.01


@pytest.mark.slow
def test_a_sweep_from_python_is_the_table_ballbot_sweep_writes(fmu_dir, tmp_path):
    spec = tmp_path / "tilts.toml"
    spec.write_text(
        'pipelines = { smc-s2 = "attitude-smc-s2" }\nstop = 0.5\n[sample]\nkind = "grid"\n'
        '[[vary]]\nname = "tilt"\nvalues = [10.0, 40.0]\n[[vary]]\nname = "direction"\nvalues = [0.0, 90.0]\n'
    )
    table = scenarios.sweep(spec, workers=1, fmus=fmu_dir)
    assert [(r["tilt"], r["direction"]) for r in table.rows] == [(10.0, 0.0), (10.0, 90.0), (40.0, 0.0), (40.0, 90.0)]
    df = table.to_pandas()
    assert len(df) == 4 and df["success"].all() and df.attrs["units"]["tilt"] == "deg"
    assert table.summary["success_rate"] == {"smc-s2": 1.0}
    table.save(tmp_path / "api")
    done = subprocess.run(
        cli_args(fmu_dir, tmp_path / "cli", "sweep", str(spec), "--workers", "1"), capture_output=True
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "api" / "tilts.csv").read_bytes() == (tmp_path / "cli" / "sweeps" / "tilts.csv").read_bytes()
