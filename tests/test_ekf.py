"""The error-state EKF (observer/ekf.py, thesis 8-1): the C kernel against a NumPy EKF, the
prediction's Jacobian against an independent finite difference, the error map, convergence without
noise, the comparison with the geometric observer and the Kalman filter, bad input."""

import ctypes
import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from observer._core import lib
from observer.ekf import NEES_DOF, EkfNoise, EkfStart, ErrorStateEkf
from observer.geometric import STATE
from plant import BallbotParams
from plant.so3 import exp_so3, hat, rot_from_theta, vee
from scenarios.doctables import NOISE_FREE
from scenarios.results import evaluate

FRICTION = {"D_c1": (0.1,) * 3, "D_c2": (0.1,) * 3, "D_v1": (0.2,) * 3, "D_v2": (1.0, 1.0, 2.0), "coulomb_width": 0.01}
V_MAG = np.array([0.39, 0.0, -0.92]) / np.linalg.norm([0.39, 0.0, -0.92])


def _retract(x, d):
    """x (+) d written again in NumPy: R_b <- exp(theta~) R_b, the rest added (the plant's 12
    error coordinates; d[12:15], the encoder offsets, are added to b by the callers)."""
    y = x.copy()
    s = STATE.split(y)
    s["R_b"][:] = exp_so3(d[:3]) @ s["R_b"]
    s["omega_b"][:] += d[3:6]
    s["omega_s"][:] += d[6:9]
    s["phi"][:] += d[9:12]
    return y


def _difference(a, b):
    """a (-) b with SciPy's matrix logarithm for the attitude."""
    A, B = STATE.split(a), STATE.split(b)
    w = vee(np.real(scipy.linalg.logm(A["R_b"] @ B["R_b"].T)))
    return np.r_[w, A["omega_b"] - B["omega_b"], A["omega_s"] - B["omega_s"], A["phi"] - B["phi"]]


def _measurement(x, b):
    """h(x) = (R^T omega_b, R^T e3, R^T v_m, phi + b): the sensor models (6-3), (6-5), (6-6), the
    encoders with their rounding offsets b, noise-free."""
    s = STATE.split(x)
    R = s["R_b"]
    return np.r_[R.T @ s["omega_b"], R.T @ [0.0, 0.0, 1.0], R.T @ V_MAG, s["phi"] + b]


def _state(rng):
    return STATE.pack(
        R_s=np.eye(3),
        R_b=rot_from_theta(rng.uniform(-0.6, 0.6, 3)),
        omega_b=rng.normal(size=3),
        omega_s=rng.normal(size=3),
        phi=rng.normal(size=3),
    )


def test_the_correction_equals_a_numpy_ekf_step_with_a_numerical_jacobian():
    """Innovation, gain, Joseph form, reset and injection: the C kernel equals the textbook EKF
    step on h differentiated numerically along the retraction (encoder offsets included)."""
    rng = np.random.default_rng(40)
    ekf = ErrorStateEkf(EkfNoise(enc_quantum=2 * math.pi / 2048, enc_std=1e-4))
    n = ekf.noise
    Rv = np.diag(np.repeat([n.gyro_std**2, n.acc_std**2, n.mag_std**2, n.enc_std**2], 3))
    h = lambda x, b, d: _measurement(_retract(x, d), b + d[12:])
    for _ in range(5):
        x0, b0 = _state(rng), 1e-3 * rng.normal(size=3)
        H = np.zeros((12, 15))
        for j in range(15):
            d = np.zeros(15)
            d[j] = 1e-6
            H[:, j] = (h(x0, b0, d) - h(x0, b0, -d)) / 2e-6
        P0 = np.diag(rng.uniform(0.01, 0.1, 15) ** 2)
        y = h(x0, b0, 0.01 * rng.normal(size=15)) + rng.normal(size=12) * np.sqrt(np.diag(Rv))
        y[3:6] /= np.linalg.norm(y[3:6])
        y[6:9] /= np.linalg.norm(y[6:9])
        S = H @ P0 @ H.T + Rv
        K = P0 @ H.T @ np.linalg.inv(S)
        nu = y - _measurement(x0, b0)
        delta = K @ nu
        A = np.eye(15) - K @ H
        G = np.eye(15)
        G[:3, :3] += 0.5 * hat(delta[:3])
        P_ref = G @ (A @ P0 @ A.T + K @ Rv @ K.T) @ G.T
        ekf.x, ekf.b, ekf.P, ekf.started = x0.copy(), b0.copy(), P0.copy(), True
        nis = ctypes.c_double()
        parts = [np.ascontiguousarray(y[i : i + 3]) for i in (0, 3, 6, 9)]
        pointers = (ekf.x.ctypes.data, ekf.b.ctypes.data, ekf.P.ctypes.data, *(p.ctypes.data for p in parts))
        status = lib.bb_ekf_correct(ctypes.byref(ekf._c), *pointers, ctypes.byref(nis))
        assert status == 0
        assert np.max(np.abs(ekf.x - _retract(x0, delta))) < 1e-10
        assert np.max(np.abs(ekf.b - (b0 + delta[12:]))) < 1e-12
        assert np.max(np.abs(ekf.P - P_ref)) < 1e-9 * np.max(np.abs(P0))  # the error of the numerical H
        assert nis.value == pytest.approx(nu @ np.linalg.solve(S, nu), rel=1e-9)


def test_the_prediction_propagates_the_covariance_with_the_jacobian_of_the_model_step():
    """P- = F P F^T + h/2 (F Qc F^T + Qc) + Q_b, F of the library's own step (BallbotModel.advance)
    differentiated independently (NumPy retraction, SciPy logarithm), and on the encoder offsets
    a = exp(-h |phi_dot| / quantum), Q_b = (1 - a^2) quantum^2 / 12."""
    rng = np.random.default_rng(41)
    q, h, quantum = 0.3, 1e-3, 2 * math.pi / 2048
    noise = EkfNoise(q_omega_b=q, q_omega_s=2 * q, enc_quantum=quantum)
    ekf = ErrorStateEkf(noise, model=replace(BallbotParams(), **FRICTION), use_friction=True)
    tau = np.array([0.3, -0.2, 0.1])

    def f(x):
        y = x.copy()
        ekf.model.advance(y, tau, np.zeros(3), h, 1e-3, 10)
        return y

    x0, b0 = _state(rng), 1e-3 * rng.normal(size=3)
    F = np.zeros((15, 15))
    for j in range(12):
        d = np.zeros(15)
        d[j] = 1e-5
        F[:12, j] = _difference(f(_retract(x0, d)), f(_retract(x0, -d))) / 2e-5
    a = np.exp(-np.abs(STATE.split(f(x0))["phi"] - STATE.split(x0)["phi"]) / quantum)
    F[12:, 12:] = np.diag(a)
    assert np.max(np.abs(F[:12, :12] - np.eye(12))) > 1e-3 and np.all(a < 0.9)  # not a trivial F
    Qc = np.diag(np.r_[np.zeros(3), np.full(3, q), np.full(3, 2 * q), np.zeros(6)])
    Qb = np.diag(np.r_[np.zeros(12), (1 - a**2) * quantum**2 / 12])
    P0 = np.diag(rng.uniform(0.01, 0.1, 15) ** 2)
    ekf.x, ekf.b, ekf.P, ekf.started = x0.copy(), b0.copy(), P0.copy(), True
    ekf._predict(tau, np.zeros(3), h)
    P_ref = F @ P0 @ F.T + 0.5 * h * (F @ Qc @ F.T + Qc) + Qb
    assert np.max(np.abs(ekf.P - P_ref)) < 1e-8 * np.max(np.abs(P0))
    assert np.array_equal(ekf.x, f(x0))  # the mean is the model's step
    assert np.allclose(ekf.b, a * b0, rtol=1e-14, atol=0)


@pytest.mark.parametrize("angle", [1e-9, 0.3, 2.0, 3.1, math.pi - 1e-7])
def test_the_attitude_error_is_the_rotation_vector_up_to_pi(angle):
    """error() inverts the retraction: log(exp(w~) R R^T) = w, also near a half turn."""
    rng = np.random.default_rng(42)
    ekf = ErrorStateEkf()
    ekf.x = _state(rng)
    axis = rng.normal(size=3)
    w = angle * axis / np.linalg.norm(axis)
    wb, ws = rng.normal(size=3), rng.normal(size=3)
    R_b = exp_so3(w) @ STATE.split(ekf.x)["R_b"]
    s = STATE.split(ekf.x)
    e = ekf.error(R_b, s["omega_b"] + wb, s["omega_s"] + ws)
    assert e.shape == (NEES_DOF,)
    assert np.max(np.abs(e - np.r_[w, wb, ws])) < (1e-7 if angle > 3.0 else 1e-12)


def test_noise_free_the_ekf_converges_to_the_truth_as_the_geometric_observer(scenario_result):
    """Must-show 4: without sensor noise, from omega_s_hat = 0 while the ball spins at 0.37 rad/s,
    every estimate error is below 1e-6 after 8 s (as the geometric observer's)."""
    m = evaluate(scenario_result("station-ekf-noisy", NOISE_FREE))[0]
    for name in ("ekf_attitude", "ekf_rate", "ekf_sphere_rate", "geo_attitude", "geo_rate"):
        assert m[f"{name}_error_max_after_8s"] < 1e-6
    res = scenario_result("station-ekf-noisy", NOISE_FREE)
    err0 = np.linalg.norm([res.data[f"ekf.omega_s[{i}]"][0] - res.data[f"plant.omega_s[{i}]"][0] for i in (1, 2, 3)])
    assert err0 > 0.3  # it started away from the truth


def test_on_the_same_noisy_readings_the_ekf_beats_the_geometric_observer_and_the_kalman_filter(scenario_result):
    """Must-show 3: attitude and rate RMS after 3 s below both others' on the same noise
    realisation; the run's mean NEES is near 9 while fewer samples than 95 % are inside the
    per-sample band (docs/observer.md "Consistency")."""
    m = evaluate(scenario_result("station-ekf-noisy"))[0]
    for what in ("attitude", "rate"):
        ekf = m[f"ekf_{what}_error_rms_after_3s"]
        assert ekf < m[f"geo_{what}_error_rms_after_3s"] and ekf < m[f"kf_{what}_error_rms_after_3s"]
    assert m["ekf_sphere_rate_error_rms_after_3s"] < m["geo_sphere_rate_error_rms_after_3s"]
    assert 7.0 < m["nees_mean"] < 11.0  # 9 for a consistent filter
    assert m["nees_in_band"] > 0.5  # 0.95 for a consistent filter; the spread is documented
    assert 6.5 < m["nis_mean"] < 8.0  # 7.25 for the default noise model (docs)


def test_bad_input_is_refused_by_name_and_a_zero_reading_leaves_its_rows_out():
    with pytest.raises(ValueError, match="'gyro_std'"):
        EkfNoise(gyro_std=0.0).validate()
    with pytest.raises(ValueError, match="'q_omega_s'"):
        EkfNoise(q_omega_s=math.inf).validate()
    with pytest.raises(ValueError, match="'std_phi0'"):
        ErrorStateEkf(start=EkfStart(std_phi0=-1.0))
    ekf = ErrorStateEkf(warn=(warnings := []).append)
    acc, mag = np.array([0.0, 0.0, 1.0]), V_MAG
    with pytest.raises(ValueError, match="'gyro'"):
        ekf.update([math.nan, 0, 0], acc, mag, np.zeros(3))
    with pytest.raises(ValueError, match="'enc'"):
        ekf.update(np.zeros(3), acc, mag, np.zeros(2))
    with_mag = ErrorStateEkf()
    for f in (ekf, with_mag):
        f.update(np.zeros(3), acc, mag, np.zeros(3))
    with_mag.update(np.zeros(3), acc, mag, np.zeros(3))
    ekf.update(np.zeros(3), acc, np.zeros(3), np.zeros(3))
    assert ekf.fallback and not with_mag.fallback and len(warnings) == 1 and "zero" in warnings[0]
    # the heading (theta_z) is seen by the magnetometer only: without it, it stays more uncertain
    assert ekf.P[2, 2] > 1.2 * with_mag.P[2, 2] and np.all(np.isfinite(ekf.state_outputs()))
    ekf.update(np.zeros(3), acc, mag, np.zeros(3))
    assert not ekf.fallback
    for bad in (2 * np.eye(3), np.full((3, 3), math.nan)):
        with pytest.raises(ValueError, match="not a rotation"):
            ekf.nees(bad, np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="'theta_hat0'"):
        EkfStart(theta_hat0=(0.0, 0.0)).validate()
    with pytest.raises(ValueError, match="'tau' of the EKF must be 3 finite"):
        ekf.update(np.zeros(3), acc, mag, np.zeros(3), tau=[math.inf, 0, 0])


def test_the_first_sample_initialises_from_the_measurement_and_the_nees_is_the_weighted_error():
    """init_from_measurement: R_hat = TRIAD attitude, omega_hat_b = R_hat gyro, phi_hat = enc, no
    correction on that sample; nees = e^T P9^-1 e for a known error and covariance."""
    rng = np.random.default_rng(43)
    R = rot_from_theta([0.3, -0.2, 1.0])
    wb, phi = rng.normal(size=3), rng.normal(size=3)
    ekf = ErrorStateEkf(start=EkfStart(init_from_measurement=True))
    ekf.update(R.T @ wb, R.T @ [0.0, 0.0, 1.0], R.T @ V_MAG, phi)
    s = STATE.split(ekf.x)
    assert np.max(np.abs(s["R_b"] - R)) < 1e-12 and np.allclose(s["omega_b"], wb) and np.array_equal(s["phi"], phi)
    assert np.array_equal(ekf.P, ekf.start.covariance(0.0)) and ekf.nis == 0.0
    w, dwb, dws = np.array([1e-3, -2e-3, 5e-4]), np.array([0.01, 0.0, -0.02]), np.array([0.0, 0.03, 0.0])
    ekf.P = np.diag(rng.uniform(1e-6, 1e-3, 15))
    truth = (exp_so3(w) @ s["R_b"], s["omega_b"] + dwb, s["omega_s"] + dws)
    e = np.r_[w, dwb, dws]
    assert ekf.nees(*truth) == pytest.approx(np.sum(e**2 / np.diag(ekf.P)[:9]), rel=1e-9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"h": 0.0}, "step size"),
        ({"h": math.nan}, "step size"),
        ({"tau": [0.1, 0.2]}, "'tau'"),
        ({"tau_dist": 0.0}, "'tau_dist'"),
    ],
)
def test_a_bad_step_or_torque_is_refused_before_the_prediction(kwargs, match):
    ekf = ErrorStateEkf()
    args = (np.zeros(3), np.array([0.0, 0.0, 1.0]), V_MAG, np.zeros(3))
    ekf.update(*args)
    x, P = ekf.x.copy(), ekf.P.copy()
    with pytest.raises(ValueError, match=match):
        ekf.update(*args, **kwargs)
    assert np.array_equal(ekf.x, x) and np.array_equal(ekf.P, P)
