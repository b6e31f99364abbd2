"""Geometric observers (chapter 6): attitude reconstruction, convergence, the printed (6-50), bad input."""

import math

import numpy as np
import pytest
from conftest import random_rotation

from controller.geometric import AttitudeGains, GeometricController
from observer.attitude import measured_attitude, triad
from observer.geometric import STATE as OBSERVER_STATE
from observer.geometric import GeometricObserver, ObserverGains
from plant import BallbotPlant, InitialState, SensorParams
from plant.sensors import sensor_readings
from plant.so3 import rotation_angle
from plant.system import STATE_SIGNALS
from scenarios.engine.fmu import FMICallException, FmuInstance

TH63 = tuple(math.radians(a) for a in (-40.0, 60.0, -110.0))


def test_attitude_reconstruction_is_exact_for_noiseless_sensors():
    """R_y = M(0) M(t)^T (errata to (6-16)) returns R_b exactly, calibrated at R_b = I."""
    rng = np.random.default_rng(30)
    m = np.array(SensorParams().mag_field) / np.linalg.norm(SensorParams().mag_field)
    z = np.zeros(12)
    read = lambda R: sensor_readings(R, np.zeros(3), np.zeros(3), m, np.zeros(12), np.zeros(4), 0.0, z)
    _, acc0, mag0, _ = read(np.eye(3))
    M0, ok = triad(acc0, mag0)
    assert ok
    for _ in range(100):
        R = random_rotation(rng)
        _, acc, mag, _ = read(R)
        R_y, ok = measured_attitude(M0, acc, mag)
        assert ok and np.max(np.abs(R_y - R)) < 1e-13


def _errors(obs, plant):
    s = obs.state_outputs()
    return np.array(
        [
            rotation_angle(obs.R_hat.T @ plant.R_b),
            np.linalg.norm(STATE_SIGNALS.split(s)["omega_b"] - plant.omega_b),
            np.linalg.norm(STATE_SIGNALS.split(s)["omega_s"] - plant.omega_s),
            np.linalg.norm(OBSERVER_STATE.split(obs.x)["phi"] - plant.phi),
        ]
    )


def _ballbot_run(form, T=10.0, start_at_truth=False):
    init = InitialState(theta0=TH63, omega_b0=(0.2, 0.1, 0.05), omega_s0=(-0.2, 0.1, -0.02))
    plant = BallbotPlant(initial=init, warn=lambda m: None)
    ctrl = GeometricController(AttitudeGains(law="sliding-mode", manifold="S2"), warn=lambda m: None)
    obs = GeometricObserver(ObserverGains(form=form, theta_hat0=TH63 if start_at_truth else (0.0, 0.0, 0.0)))
    if start_at_truth:
        obs.x[:] = plant.x
    tau, errs = np.zeros(3), []
    for _ in range(int(round(T / 1e-3))):
        y = plant.y
        obs.update(y[31:34], y[34:37], y[37:40], y[40:43], tau, h=1e-3)
        errs.append(_errors(obs, plant))
        tau = ctrl.update(plant.R_b, plant.omega_b, plant.omega_s)
        plant.advance(1e-3, tau)
    return np.array(errs)


def test_the_observer_as_printed_in_6_50_does_not_converge_the_derived_one_does():
    printed = _ballbot_run("printed")
    derived = _ballbot_run("derived")
    assert np.all(printed[-1000:].max(axis=0)[:3] > 1e-2)  # attitude, body and sphere rates
    assert np.all(derived[3000:].max(axis=0) < 1e-4)
    assert np.all(derived[-1] < 1e-10)


def test_a_correct_model_makes_the_true_state_a_fixed_point():
    """Started at the true state, the sampled observer reproduces it (prediction = the plant's
    own integrator and model, correction terms zero), with torques acting."""
    errs = _ballbot_run("derived", T=2.0, start_at_truth=True)
    assert np.max(errs) < 1e-11


def test_pendulum_observer_scenario_converges_with_non_increasing_V(scenario_result):
    res = scenario_result("observer-pendulum")
    A = np.column_stack([res.data[f"obs.R_b[{i},{j}]"] for i in (1, 2, 3) for j in (1, 2, 3)]).reshape(-1, 3, 3)
    B = np.column_stack([res.data[f"pend.R_b[{i},{j}]"] for i in (1, 2, 3) for j in (1, 2, 3)]).reshape(-1, 3, 3)
    angle = np.array([rotation_angle(b.T @ a) for a, b in zip(A, B, strict=False)])
    w_err = np.linalg.norm(
        np.column_stack([res.data[f"obs.omega_b[{i}]"] - res.data[f"pend.omega_b[{i}]"] for i in (1, 2, 3)]), axis=1
    )
    late = res.t >= 3.0
    assert angle[late].max() < 1e-6 and w_err[late].max() < 1e-6
    assert angle[0] > 1.0  # it started far away (R_hat = I)
    V = res.data["obs.V"]
    assert np.max(np.diff(V)) <= 1e-12 * V[0]  # Figure 6-2: V never increases


def test_station_keeping_on_the_observer(scenario_result):
    clean, noisy, truth = (scenario_result(n) for n in ("station-observer", "station-observer-noisy", "station-smc-s2"))
    final = lambda r: np.array([r.data["plant.p[1]"][-1], r.data["plant.p[2]"][-1]])
    assert np.linalg.norm(final(clean) - final(truth)) < 0.01
    assert noisy.data["plant.b3[3]"].min() > 0.5
    late = noisy.t > 5.0
    assert np.sqrt(np.mean(noisy.data["plant.p[1]"][late] ** 2 + noisy.data["plant.p[2]"][late] ** 2)) < 0.05


def test_dead_reckoned_position_drifts(scenario_result):
    res = scenario_result("position-drift")
    e = np.hypot(res.data["geo.p[1]"] - res.data["plant.p[1]"], res.data["geo.p[2]"] - res.data["plant.p[2]"])
    late = res.t > 10.0
    slope = np.polyfit(res.t[late], e[late], 1)[0]
    assert slope > 3e-4  # > 0.3 mm/s, steadily
    assert np.hypot(res.data["plant.p[1]"][-1], res.data["plant.p[2]"][-1]) < 1e-3  # the robot itself stays


def test_parallel_or_zero_readings_keep_the_last_attitude_with_a_flag():
    warnings = []
    obs = GeometricObserver(warn=warnings.append)
    R = random_rotation(np.random.default_rng(31))
    acc, mag = R.T @ [0, 0, 1], R.T @ (np.array([0.39, 0, -0.92]) / np.linalg.norm([0.39, 0, -0.92]))
    obs.update(np.zeros(3), acc, mag, np.zeros(3))
    good = obs.R_y.copy()
    for bad_mag in (2.0 * acc, np.zeros(3)):
        obs.update(np.zeros(3), acc, bad_mag, np.zeros(3))
        assert obs.fallback and np.array_equal(obs.R_y, good)
        assert np.all(np.isfinite(obs.state_outputs())) and np.all(np.isfinite(obs.diag))
    assert len(warnings) == 1 and "parallel" in warnings[0]
    obs.update(np.zeros(3), acc, mag, np.zeros(3))
    assert not obs.fallback


@pytest.mark.parametrize(
    "field, value",
    [("L1", (10.0, 0.0, 10.0)), ("alpha_obs", -1.0), ("L4", (20.0, 20.0, -1.0)), ("kind", "ekf"), ("form", "typo")],
)
def test_bad_observer_parameters_are_named(field, value):
    with pytest.raises(ValueError, match=f"'{field}'"):
        GeometricObserver(ObserverGains(**{field: value}))


def test_observer_fmu_flags_a_fallback_and_rejects_bad_gains(fmu_dir):
    f = FmuInstance(fmu_dir / "GeometricObserver.fmu", "geo")
    f.initialize()
    f.set({"acc[3]": 1.0, "mag[1]": 0.39, "mag[3]": -0.92})
    f.slave.doStep(0.0, 1e-3)
    assert f.get(["attitude_fallback"]) == [False]
    f.set({"mag[1]": 0.0, "mag[3]": 1.0})  # parallel to acc
    f.slave.doStep(1e-3, 1e-3)
    assert f.get(["attitude_fallback"]) == [True]
    assert any("parallel" in m for s, m in f.log if s == "WARNING")
    assert np.all(np.isfinite(f.get([f"R_b[{i},{j}]" for i in (1, 2, 3) for j in (1, 2, 3)])))
    f.free()
    g = FmuInstance(fmu_dir / "GeometricObserver.fmu", "bad")
    with pytest.raises(FMICallException) as err:
        g.initialize(parameters={"L3[2]": 0.0})
    assert err.value.status == 3 and "'L3'" in g.last_error()
    g.free()


def test_bad_step_and_non_finite_torque_are_errors():
    with pytest.raises(ValueError, match="'h_int'"):
        GeometricObserver(h_int=0.0)
    obs = GeometricObserver()
    obs.update(np.zeros(3), [0, 0, 1.0], [0.39, 0, -0.92], np.zeros(3))
    with pytest.raises(ValueError, match="torque input is not finite"):
        obs.update(np.zeros(3), [0, 0, 1.0], [0.39, 0, -0.92], np.zeros(3), tau=[np.nan, 0, 0])
