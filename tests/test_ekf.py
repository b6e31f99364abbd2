"""The error-state EKF (observer/ekf.py, thesis 8-1): the C kernel against a NumPy EKF, the
prediction's Jacobian against an independent finite difference, the error map, convergence without
noise, the comparison with the geometric observer and the Kalman filter, bad input."""

import ctypes
import math
from dataclasses import fields, replace

import numpy as np
import pytest
import scipy.linalg
import tomllib
from scipy.stats import chi2

from controller.geometric import AttitudeGains, GeometricController, PlannerParams
from observer._core import lib
from observer.ekf import NEES_DOF, EkfNoise, EkfStart, ErrorStateEkf
from observer.geometric import STATE
from plant import BallbotParams, BallbotPlant
from plant.disturbance import DisturbanceSchedule
from plant.model import BallbotModel
from plant.params import InitialState, SensorParams
from plant.sensors import sensor_readings
from plant.so3 import exp_so3, hat, rot_from_theta, vee
from plant.system import STATE_SIGNALS
from scenarios.format.metrics import chi2_band_fraction
from scenarios.format.scenario import SCENARIO_DIR
from scenarios.outputs.doctables import NOISE_FREE
from scenarios.outputs.results import evaluate

FRICTION = {"D_c1": (0.1,) * 3, "D_c2": (0.1,) * 3, "D_v1": (0.2,) * 3, "D_v2": (1.0, 1.0, 2.0), "coulomb_width": 0.01}
V_MAG = np.array([0.39, 0.0, -0.92]) / np.linalg.norm([0.39, 0.0, -0.92])


def _retract(x, d):
    """x (+) d written again in NumPy: R_b <- exp(theta~) R_b, the rest added."""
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


def _measurement(x):
    """h(x) = (R^T omega_b, R^T e3, R^T v_m, phi): the sensor models (6-3), (6-5), (6-6), noise-free."""
    s = STATE.split(x)
    R = s["R_b"]
    return np.r_[R.T @ s["omega_b"], R.T @ [0.0, 0.0, 1.0], R.T @ V_MAG, s["phi"]]


def _state(rng, rate_scale=1.0):
    return STATE.pack(
        R_s=np.eye(3),
        R_b=rot_from_theta(rng.uniform(-0.6, 0.6, 3)),
        omega_b=rate_scale * rng.normal(size=3),
        omega_s=rate_scale * rng.normal(size=3),
        phi=rng.normal(size=3),
    )


def _correct(ekf, y, enc_prev, h):
    """One call of the C correction on the reading y (12,); returns status, NIS and its dof."""
    nis, dof = ctypes.c_double(), ctypes.c_int()
    parts = [np.ascontiguousarray(y[i : i + 3]) for i in (0, 3, 6, 9)] + [np.ascontiguousarray(enc_prev, float)]
    pointers = (ekf.x.ctypes.data, ekf.P.ctypes.data, *(p.ctypes.data for p in parts))
    status = lib.bb_ekf_correct(ekf.model.ref, ctypes.byref(ekf._c), *pointers, h, ctypes.byref(nis), ctypes.byref(dof))
    return status, nis.value, dof.value


@pytest.mark.parametrize("quantum", [0.0, 2 * math.pi / 2048])
def test_the_correction_equals_a_numpy_ekf_step_with_a_numerical_jacobian(quantum):
    """Innovation, gain, Joseph form and reset: the C kernel equals the textbook EKF step on h
    differentiated numerically along the retraction. Rounded encoders (quantum q > 0): a wheel
    whose count went up one reads the boundary it crossed, beta = enc - q/2 = phi - |phi_dot(x)| h/2
    with variance (phi_dot h)^2/12 + enc_std^2 (phi_dot = C R_b^T (omega_s - omega_b), so the row
    depends on attitude and rates); one whose count went down two reads beta = enc + q/2 =
    phi + q/2 with q^2/12 + enc_std^2; one whose count stayed gives no row."""
    rng = np.random.default_rng(40)
    ekf = ErrorStateEkf(EkfNoise(enc_quantum=quantum, enc_std=1e-4))
    n, h, q = ekf.noise, 1e-3, quantum
    C = BallbotModel(BallbotParams()).encoder_map

    def wheel_rates(x):
        s = STATE.split(x)
        return C @ s["R_b"].T @ (s["omega_s"] - s["omega_b"])

    def h_rows(x):  # the rows used: all twelve, or the two encoders whose count changed
        y = _measurement(x)
        if not q:
            return y
        return np.r_[y[:9], y[9] - 0.5 * abs(wheel_rates(x)[0]) * h, y[10] + 0.5 * q]

    for _ in range(5):
        x0 = _state(rng, rate_scale=0.3 if q else 1.0)
        m = 12 if not q else 11
        H = np.zeros((m, 12))
        for j in range(12):
            d = np.zeros(12)
            d[j] = 1e-6
            H[:, j] = (h_rows(_retract(x0, d)) - h_rows(_retract(x0, -d))) / 2e-6
        P0 = np.diag(rng.uniform(0.01, 0.1, 12) ** 2)
        var = np.repeat([n.gyro_std**2, n.acc_std**2, n.mag_std**2, n.enc_std**2], 3)
        y = _measurement(_retract(x0, 0.01 * rng.normal(size=12))) + rng.normal(size=12) * np.sqrt(var)
        y[3:6] /= np.linalg.norm(y[3:6])
        y[6:9] /= np.linalg.norm(y[6:9])
        z, enc_prev = y[:m].copy(), y[9:].copy()
        if q:
            d0 = abs(wheel_rates(x0)[0]) * h
            assert d0 < q  # the rate-dependent case
            y[9:] = q * np.round(y[9:] / q)
            enc_prev = y[9:] + np.array([-1, 2, 0]) * q  # up one count, down two, unchanged
            z[9:11] = y[9:11] + np.array([-0.5, 0.5]) * q  # the boundaries crossed
            var[9:11] += np.array([d0, q]) ** 2 / 12
        Rv = np.diag(var[:m])
        S = H @ P0 @ H.T + Rv
        K = P0 @ H.T @ np.linalg.inv(S)
        nu = z - h_rows(x0)
        delta = K @ nu
        A = np.eye(12) - K @ H
        J = np.eye(12)
        J[:3, :3] += 0.5 * hat(delta[:3])
        P_ref = J @ (A @ P0 @ A.T + K @ Rv @ K.T) @ J.T
        ekf.x, ekf.P = x0.copy(), P0.copy()
        status, nis, dof = _correct(ekf, y, enc_prev, h)
        assert status == 0 and dof == m - 2
        assert np.max(np.abs(ekf.x - _retract(x0, delta))) < 1e-10
        assert np.max(np.abs(ekf.P - P_ref)) < 1e-9 * np.max(np.abs(P0))  # the error of the numerical H
        assert nis == pytest.approx(nu @ np.linalg.solve(S, nu), rel=1e-9)


def test_a_count_change_locates_the_wheel_without_bias_and_with_the_variance_it_is_given():
    """The encoder row of a count change, checked against the plant's own rounding: a wheel turning
    at |phi_dot| from a random phase is read at every sample (the plant's sensor model); at a count
    change the boundary reading enc - s (q - d)/2 has mean error 0 and variance d^2/12."""
    rng = np.random.default_rng(44)
    q, h = 2 * math.pi / 2048, 1e-3
    for rate in (0.3, 1.5, -2.0, 7.0):  # rad/s: d = |rate| h below q, and above (7 rad/s: d = q)
        d = min(q, abs(rate) * h)
        t = np.arange(1000) * h
        errors = []
        for phase in rng.uniform(0, 100 * q, 20):
            phi = phase + rate * t
            enc = np.array(
                [
                    sensor_readings(
                        np.eye(3), np.zeros(3), [p, 0, 0], V_MAG, np.zeros(12), np.zeros(4), q, np.zeros(12)
                    )[3][0]
                    for p in phi
                ]
            )
            k = np.flatnonzero(np.diff(enc)) + 1
            s = np.sign(enc[k] - enc[k - 1])
            errors.extend(enc[k] - 0.5 * s * (q - d) - phi[k])
        errors = np.array(errors)
        assert len(errors) > 1000
        assert abs(errors.mean()) < 4 * d / math.sqrt(12 * len(errors))
        assert errors.var() == pytest.approx(d**2 / 12, rel=0.1)


def test_the_prediction_propagates_the_covariance_with_the_jacobians_of_the_model_step():
    """P- = F P F^T + G Sd G^T + h/2 (F Qc F^T + Qc), F and G = d f / d tau_dist of the library's
    own step (BallbotModel.advance) differentiated independently (NumPy retraction, SciPy
    logarithm)."""
    rng = np.random.default_rng(41)
    q, h, dist = 0.3, 1e-3, 0.7
    noise = EkfNoise(q_omega_b=q, q_omega_s=2 * q, dist_std=dist)
    ekf = ErrorStateEkf(noise, model=replace(BallbotParams(), **FRICTION), use_friction=True)
    tau = np.array([0.3, -0.2, 0.1])

    def f(x, tau_dist=(0.0, 0.0, 0.0)):
        y = x.copy()
        ekf.model.advance(y, tau, np.asarray(tau_dist, float), h, 1e-3, 10)
        return y

    x0 = _state(rng)
    F, G = np.zeros((12, 12)), np.zeros((12, 3))
    for j in range(12):
        d = np.zeros(12)
        d[j] = 1e-5
        F[:, j] = _difference(f(_retract(x0, d)), f(_retract(x0, -d))) / 2e-5
    for j in range(3):
        G[:, j] = _difference(f(x0, np.eye(3)[j] * 1e-2), f(x0, -np.eye(3)[j] * 1e-2)) / 2e-2
    assert np.max(np.abs(F - np.eye(12))) > 1e-3 and np.max(np.abs(G[3:9])) > 1e-4  # not trivial
    Qc = np.diag(np.r_[np.zeros(3), np.full(3, q), np.full(3, 2 * q), np.zeros(3)])
    P0 = np.diag(rng.uniform(0.01, 0.1, 12) ** 2)
    ekf.x, ekf.P, ekf.started = x0.copy(), P0.copy(), True
    ekf._predict(tau, np.zeros(3), h)
    P_ref = F @ P0 @ F.T + dist**2 * G @ G.T + 0.5 * h * (F @ Qc @ F.T + Qc)
    assert np.max(np.abs(ekf.P - P_ref)) < 1e-8 * np.max(np.abs(P0))
    assert np.array_equal(ekf.x, f(x0))  # the mean is the model's step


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
    realisation, and the filter consistent over the run: the NEES (9 dof) inside its 95 % band at
    about 95 % of the samples, its mean near 9, the NIS's mean near its degrees of freedom."""
    res = scenario_result("station-ekf-noisy")
    m = evaluate(res)[0]
    for what in ("attitude", "rate"):
        ekf = m[f"ekf_{what}_error_rms_after_3s"]
        assert ekf < m[f"geo_{what}_error_rms_after_3s"] and ekf < m[f"kf_{what}_error_rms_after_3s"]
    assert m["ekf_sphere_rate_error_rms_after_3s"] < m["geo_sphere_rate_error_rms_after_3s"]
    assert m["nees_in_band"] > 0.9
    nees = res.data["ekf.nees"][res.t >= 0.5]
    lo, hi = chi2.ppf([0.025, 0.975], NEES_DOF)
    assert np.mean(nees > hi) < 0.04 and np.mean(nees < lo) < 0.04  # 0.025 each: over- and underconfident
    assert 7.0 < m["nees_mean"] < 11.0
    assert m["nis_mean"] == pytest.approx(m["nis_dof_mean"], rel=0.1)


def test_the_band_fraction_of_chi_square_samples_is_their_coverage():
    """chi2_band_fraction: 0.95 of chi-square(9) draws are inside the band; doubled, far fewer."""
    x = np.random.default_rng(45).chisquare(9, 20000)
    t = np.arange(x.size) * 1e-3
    frac = lambda v: chi2_band_fraction({"n": v}, t, ["n"], 9, after=1.0)
    assert frac(x) == pytest.approx(0.95, abs=0.01) and frac(2 * x) < 0.7


def test_bad_input_is_refused_by_name_and_a_zero_reading_leaves_its_rows_out():
    with pytest.raises(ValueError, match="'gyro_std'"):
        EkfNoise(gyro_std=0.0).validate()
    with pytest.raises(ValueError, match="'q_omega_s'"):
        EkfNoise(q_omega_s=math.inf).validate()
    for name in ("dist_std", "enc_quantum"):
        with pytest.raises(ValueError, match=f"'{name}' must be >= 0"):
            EkfNoise(**{name: -1.0}).validate()
    with pytest.raises(ValueError, match="'dist_std' = 1e[+]200: the variance"):
        EkfNoise(dist_std=1e200).validate()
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
    with pytest.raises(ValueError, match="'enc' .* is not a whole number of counts of enc_quantum"):
        ekf.update(np.zeros(3), acc, mag, [0.001, 0.0, 0.0])  # continuous readings, rounded encoders assumed
    with pytest.raises(ValueError, match="'enc_quantum' = 1e-320: the variance"):
        EkfNoise(enc_quantum=1e-320).validate()  # enc / q would overflow


def test_the_first_sample_initialises_from_the_measurement_and_the_nees_is_the_weighted_error():
    """init_from_measurement: R_hat = TRIAD attitude, omega_hat_b = R_hat gyro, phi_hat = enc, no
    correction on that sample; nees = e^T P9^-1 e for a known error and covariance."""
    rng = np.random.default_rng(43)
    R = rot_from_theta([0.3, -0.2, 1.0])
    wb, phi = rng.normal(size=3), rng.normal(size=3)
    ekf = ErrorStateEkf(EkfNoise(enc_quantum=0.0), EkfStart(init_from_measurement=True))
    ekf.update(R.T @ wb, R.T @ [0.0, 0.0, 1.0], R.T @ V_MAG, phi)
    s = STATE.split(ekf.x)
    assert np.max(np.abs(s["R_b"] - R)) < 1e-12 and np.allclose(s["omega_b"], wb) and np.array_equal(s["phi"], phi)
    assert np.array_equal(ekf.P, ekf.start.covariance()) and ekf.nis == 0.0
    w, dwb, dws = np.array([1e-3, -2e-3, 5e-4]), np.array([0.01, 0.0, -0.02]), np.array([0.0, 0.03, 0.0])
    ekf.P = np.diag(rng.uniform(1e-6, 1e-3, 12))
    truth = (exp_so3(w) @ s["R_b"], s["omega_b"] + dwb, s["omega_s"] + dws)
    e = np.r_[w, dwb, dws]
    assert ekf.nees(*truth) == pytest.approx(np.sum(e**2 / np.diag(ekf.P)[:9]), rel=1e-9)


def test_the_encoders_give_rows_at_the_first_sample_and_at_count_changes_only():
    """The bookkeeping of the last counts through update(): the first sample reads each encoder's
    cell (3 + 2 + 2 + 3 degrees of freedom), a repeated count gives no row (7), a changed one a
    row each (8, 9), also after a reset."""
    q = 2 * math.pi / 2048
    ekf = ErrorStateEkf()
    acc, mag = np.array([0.0, 0.0, 1.0]), V_MAG
    for _ in range(2):
        dofs = []
        for counts in ([5, 0, -3], [5, 0, -3], [6, 0, -3], [6, 2, -4], [6, 2, -4]):
            ekf.update(np.zeros(3), acc, mag, q * np.array(counts, float))
            dofs.append(ekf.nis_dof)
        assert dofs == [10, 7, 8, 9, 7]
        ekf.reset()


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


def _closed_loop_nees(seed, stop, noise=None):
    """station-ekf-noisy in the libraries (no FMUs), its parameters read from the scenario file: the
    EKF (its noise model, or ``noise``) drives the sliding mode on the plant pushed by the random
    body torque; sensor noise and torque drawn from ``seed``. The NEES and e_i^2/P_ii per sample."""
    comps = tomllib.loads((SCENARIO_DIR / "station-ekf-noisy.toml").read_text())["components"]
    par = {
        name: {k: tuple(v) if isinstance(v, list) else v for k, v in c.get("parameters", {}).items()}
        for name, c in comps.items()
    }

    def pick(cls, d, **extra):
        return cls(**{**{f.name: d[f.name] for f in fields(cls) if f.name in d}, **extra}).validate()

    model = pick(BallbotParams, par["ekf"])
    plant = BallbotPlant(
        pick(BallbotParams, par["plant"]), pick(SensorParams, par["plant"], seed=seed), pick(InitialState, par["plant"])
    )
    push = pick(DisturbanceSchedule, par["push"], seed=seed)
    ekf = ErrorStateEkf(
        noise or pick(EkfNoise, par["ekf"]), pick(EkfStart, par["ekf"]), model, par["ekf"]["use_friction"]
    )
    ctrl = GeometricController(
        pick(AttitudeGains, par["ctrl"]), pick(PlannerParams, par["ctrl"]), pick(BallbotParams, par["ctrl"])
    )
    h, tau, out = 1e-3, np.zeros(3), []
    for k in range(round(stop / h)):
        y = plant.output_layout.split(plant.y)
        ekf.update(y["gyro"], y["acc"], y["mag"], y["enc"], tau, np.zeros(3), h)
        s = plant.state()
        e = ekf.error(s["R_b"], s["omega_b"], s["omega_s"])
        out.append(np.r_[ekf.nees(s["R_b"], s["omega_b"], s["omega_s"]), e**2 / np.diag(ekf.P)[:NEES_DOF]])
        est = STATE_SIGNALS.split(ekf.state_outputs())
        tau = ctrl.update(est["R_b"], est["omega_b"], est["omega_s"], est["p"], est["v"], dt=h).copy()
        plant.advance(h, tau, push.value(k * h))
    return np.array(out)


@pytest.mark.slow
@pytest.mark.parametrize(
    "encoders, consistent",
    [("read at count changes", True), ("white noise of one quantum", False)],
)
def test_over_monte_carlo_runs_the_nees_is_chi_square_on_a_plant_with_the_assumed_process_noise(encoders, consistent):
    """The consistency test of Bar-Shalom et al. (Estimation with Applications to Tracking and
    Navigation, 5.4.2) over M runs of station-ekf-noisy with their own sensor noise and body-torque
    draws, after 0.5 s: the ensemble-averaged NEES lies in the 95 % band of chi-square(9 M)/M at
    more than 90 % of the samples, each sample in chi-square(9)'s at more than 90 %, and every
    error component is on average as large as its variance says (e_i^2/P_ii within [0.5, 2]).
    The encoders read as white noise of one quantum (a reading at every sample) fail it: at rest
    the tilt grows overconfident."""
    M, stop = 6, 10.0
    noise = None if consistent else EkfNoise(enc_quantum=0.0, enc_std=2 * math.pi / 2048)
    runs = np.array([_closed_loop_nees(seed, stop, noise) for seed in range(1, M + 1)])[:, 500:]
    lo, hi = chi2.ppf([0.025, 0.975], NEES_DOF * M) / M
    avg = runs[:, :, 0].mean(axis=0)
    lo1, hi1 = chi2.ppf([0.025, 0.975], NEES_DOF)
    ratios = runs[:, :, 1:].mean(axis=(0, 1))
    passes = (
        np.mean((avg >= lo) & (avg <= hi)) > 0.9
        and np.mean((runs[:, :, 0] >= lo1) & (runs[:, :, 0] <= hi1)) > 0.9  # each sample against chi-square(9)
        and np.all((ratios > 0.5) & (ratios < 2.0))
    )
    assert passes == consistent, (np.mean((avg >= lo) & (avg <= hi)), ratios)
