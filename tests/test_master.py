"""The co-simulation master: analytic coupling, ZOH semantics, multirate, errors, result files."""

import csv
import json

import numpy as np
import pytest
from conftest import write_scenario

from plant import BallbotParams, BallbotPlant, InitialState
from scenarios.engine.master import run
from scenarios.format.scenario import load_scenario
from scenarios.outputs.results import write_results

HANGING_AT_REST = "parameters = { theta0 = [3.141592653589793, 0.0, 0.0] }"


def test_push_on_a_hanging_body_matches_the_analytic_spin(tmp_path, fmu_dir):
    """Plant + disturbance FMU: a z-torque pulse on the hanging body gives omega_z = tau t / j_bz.

    Hanging straight down and at rest, the vertical axis is a principal axis and decouples from
    the ball (M12 e3 = 0, no bias terms), so omega_b,z(t) = A clip(t - t0, 0, T) / j_bz exactly.
    The pulse starts on the grid: any hidden delay or advance of one step would show.
    """
    path = write_scenario(
        tmp_path,
        f"""
connections = [["push.tau_dist", "plant.tau_dist"]]
step = 0.001
stop = 0.5
record = ["plant.omega_b", "plant.b3"]
[components.push]
fmu = "DisturbanceSchedule"
parameters = {{ shape = "pulse", start = 0.1, duration = 0.2, amplitude = [0.0, 0.0, 0.5] }}
[components.plant]
fmu = "BallbotPlant"
{HANGING_AT_REST}
inputs = {{ tau = [0.0, 0.0, 0.0] }}
""",
    )
    res = run(load_scenario(path, fmu_dir))
    assert res.status == "ok", res.message
    jz = BallbotParams().j_b[2]
    analytic = 0.5 * np.clip(res.t - 0.1, 0.0, 0.2) / jz
    np.testing.assert_allclose(res.data["plant.omega_b[3]"], analytic, rtol=0, atol=1e-12)
    assert np.max(np.abs(res.data["plant.omega_b[1]"])) < 1e-14
    np.testing.assert_allclose(res.data["plant.b3[3]"], -1.0, atol=1e-14)


def gain_loop(tmp_path, fmu_dir, period, algorithm="gauss-seidel", k=(-0.8, -0.5, -0.3)):
    path = tmp_path / f"loop-{period}-{algorithm}.toml"
    path.write_text(f"""
step = 0.001
stop = 0.3
algorithm = "{algorithm}"
record = ["plant.omega_s", "plant.omega_b", "plant.b3", "gain.y"]
connections = [["plant.omega_s", "gain.u"], ["gain.y", "plant.tau"]]
[components.gain]
fmu = "SampledGain"
period = {period}
parameters = {{ k = [{k[0]}, {k[1]}, {k[2]}] }}
[components.plant]
fmu = "BallbotPlant"
parameters = {{ theta0 = [0.1, -0.05, 0.3], omega_s0 = [1.0, -0.5, 0.2] }}
inputs = {{ tau_dist = [0.0, 0.0, 0.0] }}
""")
    return run(load_scenario(path, fmu_dir))


def python_zoh_loop(m, delay=False, k=(-0.8, -0.5, -0.3), n=300, h=1e-3):
    """The same loop directly in Python: tau_k = K omega_s(t_k), held for m steps."""
    plant = BallbotPlant(initial=InitialState(theta0=(0.1, -0.05, 0.3), omega_s0=(1.0, -0.5, 0.2)))
    K = np.array(k)
    tau = np.zeros(3)
    prev = np.zeros(3)  # Jacobi: the gain's output at t0 (computed from its start input 0)
    out = [plant.omega_b.copy()]
    for i in range(n):
        if i % m == 0:
            if delay:
                tau, prev = prev, K * plant.omega_s
            else:
                tau = K * plant.omega_s
        plant.advance(h, tau)
        out.append(plant.omega_b.copy())
    return np.array(out)


@pytest.mark.parametrize("m", [1, 5])
def test_sampled_controller_reproduces_zoh_loop_sample_for_sample(tmp_path, test_fmu_dir, m):
    res = gain_loop(tmp_path, test_fmu_dir, period=m * 0.001)
    assert res.status == "ok", res.message
    wb = np.column_stack([res.data[f"plant.omega_b[{i}]"] for i in (1, 2, 3)])
    ref = python_zoh_loop(m)
    assert len(wb) == 300 and np.max(np.abs(wb - ref[:300])) < 1e-13  # rows t_0 .. t_299
    # the loop is closed: the row at t_k shows the torque computed from omega_s(t_k), held m steps
    y, ws = res.data["gain.y[1]"], res.data["plant.omega_s[1]"]
    np.testing.assert_allclose(y[::m], -0.8 * ws[::m], rtol=0, atol=1e-15)
    assert np.all(y[:m] == y[0]) and y[m] != y[0]


def test_jacobi_adds_exactly_one_step_of_delay(tmp_path, test_fmu_dir):
    res = gain_loop(tmp_path, test_fmu_dir, period=0.001, algorithm="jacobi")
    wb = np.column_stack([res.data[f"plant.omega_b[{i}]"] for i in (1, 2, 3)])
    delayed = python_zoh_loop(1, delay=True)[:300]
    assert np.max(np.abs(wb - delayed)) < 1e-13
    assert np.max(np.abs(wb - python_zoh_loop(1)[:300])) > 1e-6


def test_fmu_error_ends_run_with_named_component_time_and_partial_results(tmp_path, test_fmu_dir):
    """A gain of 1e308 makes the torque overflow: the gain FMU refuses the step whose output is
    not finite (fmi2Error naming it), and the run ends there with its partial results."""
    path = tmp_path / "bad.toml"
    path.write_text("""
step = 0.001
stop = 0.2
record = ["plant.omega_s", "gain.y"]
connections = [["plant.omega_s", "gain.u"], ["gain.y", "plant.tau"]]
[components.gain]
fmu = "SampledGain"
parameters = { k = [1e308, 1e308, 1e308] }
[components.plant]
fmu = "BallbotPlant"
parameters = { omega_s0 = [10.0, 10.0, 10.0] }
inputs = { tau_dist = [0.0, 0.0, 0.0] }
""")
    res = run(load_scenario(path, test_fmu_dir))
    assert res.status == "error"
    assert "component 'gain' returned ERROR in step at t = 0 s: output 'y[1]' is inf after the step" in res.message
    assert len(res.t) >= 1 and np.all(np.isfinite(res.data["plant.omega_s[1]"]))
    summary = write_results(res, tmp_path / "out", figures=False)
    assert summary["status"] == "error" and not summary["passed"]
    assert (tmp_path / "out" / "bad.csv").read_text().startswith("time,plant.omega_s[1]")


def test_initialisation_error_is_reported(tmp_path, fmu_dir):
    """The FMU's own refusal reaches the result (validation catches m_b < 0 before any run, so
    the value is put in after it, as an FMU from elsewhere would refuse a value)."""
    path = write_scenario(
        tmp_path,
        """
step = 0.001
stop = 0.01
[components.plant]
fmu = "BallbotPlant"
inputs = { tau = [0.0, 0.0, 0.0], tau_dist = [0.0, 0.0, 0.0] }
""",
    )
    sc = load_scenario(path, fmu_dir)
    sc.components["plant"].parameters["m_b"] = -3.0
    res = run(sc)
    assert res.status == "error"
    assert "component 'plant' returned ERROR in initialisation at t = 0 s: parameter 'm_b' must be > 0" in res.message


def test_result_files_have_units_metrics_and_figures(tmp_path, fmu_dir):
    from scenarios.format.scenario import SCENARIO_DIR

    sc = load_scenario(SCENARIO_DIR / "fall-open-loop.toml", fmu_dir)
    res = run(sc)
    write_results(res, tmp_path)
    with open(tmp_path / "fall-open-loop.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][0] == "time" and "plant.b3[3]" in rows[0]
    assert len(rows) - 1 == len(res.t) and float(rows[-1][0]) == pytest.approx(
        0.342
    )  # the row where fallen became true
    data = json.loads((tmp_path / "fall-open-loop.json").read_text())
    assert data["units"]["plant.omega_b[1]"] == "rad/s" and data["units"]["time"] == "s"
    assert data["passed"] and data["metrics"]["t_horizontal"] == pytest.approx(0.342)
    assert (tmp_path / "fall-open-loop.png").stat().st_size > 10000
    assert any("below horizontal" in w for w in data["warnings"])


def test_grid_is_not_accumulated(tmp_path, fmu_dir):
    """t_k = t0 + k h: the rows are exactly 1.0 + k 1e-4 up to the last step's start, 2.0 - 1e-4."""
    path = write_scenario(
        tmp_path,
        """
step = 0.0001
start = 1.0
stop = 2.0
record = ["plant.energy"]
[components.plant]
fmu = "BallbotPlant"
inputs = { tau = [0.0, 0.0, 0.0], tau_dist = [0.0, 0.0, 0.0] }
""",
    )
    res = run(load_scenario(path, fmu_dir))
    assert res.t[-1] == 1.0 + 9999 * 0.0001 and res.t[5000] == 1.0 + 5000 * 0.0001 and len(res.t) == 10000


def test_every_figure_gets_its_own_file(tmp_path, fmu_dir):
    from scenarios.format.scenario import SCENARIO_DIR

    res = run(load_scenario(SCENARIO_DIR / "swing-hanging.toml", fmu_dir))
    res.scenario.figures = [
        {"title": "a", "signals": ["plant.b3", "plant.omega_b"], "overlay": True},
        {"title": "b", "signals": ["plant.energy"]},
        {"title": "c", "xy": ["plant.p[1]", "plant.p[2]"]},
    ]
    summary = write_results(res, tmp_path)
    assert summary["figures"] == ["swing-hanging.png", "swing-hanging-2.png", "swing-hanging-3.png"]
    assert all((tmp_path / f).stat().st_size > 5000 for f in summary["figures"])
