"""The linear pipeline (chapter 7): linearisation, ZOH, dlqr, Kalman, Euler angles, scenarios."""

import math

import numpy as np
import pytest
import scipy.signal
from conftest import ref_params
from reference_models import planar_upright_eigenvalues

from controller.linear import LqrController, LqrDesign, LqrWeights, dlqr
from observer.kalman import KalmanDesign, KalmanObserver, dare_residual, kalman_gain
from plant import PARAMETER_SETS, BallbotModel
from plant.linear import OBSERVER_LINEAR_STATE, linear_models, zoh
from plant.so3 import euler_from_rotation, rot_from_theta, vee
from scenarios.engine.fmu import FMICallException, FmuInstance

NOMINAL = PARAMETER_SETS["table5-1-nominal"]


def _nonlinear_xc_dot(model, x, u):
    """x_c = [v, omega_b, p, theta] -> its derivative through the full nonlinear model."""
    rs = model.params.r_s
    v, wb, th = x[0:2], x[2:5], x[7:10]
    ws = np.array([-v[1] / rs, v[0] / rs, 0.0])  # (7-10), (7-11), omega_s,z = 0
    R = rot_from_theta(th)
    ws_dot, wb_dot = model.accelerations(R, ws, wb, u)
    # theta_dot from omega_b = E(theta) theta_dot (the thesis' relation), solved numerically
    E = np.empty((3, 3))
    h = 1e-7
    for j in range(3):
        d = np.zeros(3)
        d[j] = h
        E[:, j] = vee((rot_from_theta(th + d) - rot_from_theta(th - d)) / (2 * h) @ R.T)
    th_dot = np.linalg.solve(E, wb)
    return np.concatenate(([rs * ws_dot[1], -rs * ws_dot[0]], wb_dot, v, th_dot))


def test_linearisation_matches_finite_differences_of_the_nonlinear_model():
    model = BallbotModel(NOMINAL)
    A_c, B_c, A_o, B_o, C_o = linear_models(NOMINAL)
    eps = 1e-6
    A_fd = np.column_stack(
        [
            (_nonlinear_xc_dot(model, eps * e, np.zeros(3)) - _nonlinear_xc_dot(model, -eps * e, np.zeros(3)))
            / (2 * eps)
            for e in np.eye(10)
        ]
    )
    B_fd = np.column_stack(
        [
            (_nonlinear_xc_dot(model, np.zeros(10), eps * e) - _nonlinear_xc_dot(model, np.zeros(10), -eps * e))
            / (2 * eps)
            for e in np.eye(3)
        ]
    )
    np.testing.assert_allclose(A_c, A_fd, atol=1e-6)
    np.testing.assert_allclose(B_c, B_fd, atol=1e-6)
    unstable = np.sort(np.linalg.eigvals(A_c).real)[-2:]
    expected = np.sort([float(np.ravel(planar_upright_eigenvalues(ref_params(NOMINAL), a))[0]) for a in ("x", "y")])
    np.testing.assert_allclose(unstable, expected, rtol=1e-9)


def test_observer_model_encoders_and_outputs():
    """phi_dot = C (omega_s - omega_b) at upright (errata), y = [gyro, theta, phi]."""
    A_c, B_c, A_o, B_o, C_o = linear_models(NOMINAL)
    model = BallbotModel(NOMINAL)
    C = (NOMINAL.r_s / NOMINAL.r_w) * model.W.T
    x = np.zeros(12)
    x[0:2], x[2], x[3:6] = [0.3, -0.2], 0.7, [0.1, 0.2, -0.3]
    ws = np.array([0.2 / NOMINAL.r_s, 0.3 / NOMINAL.r_s, 0.7])
    np.testing.assert_allclose((A_o @ x)[9:12], C @ (ws - x[3:6]), atol=1e-12)
    np.testing.assert_allclose(A_o[0:2, 6:9], A_c[0:2, 7:10])
    np.testing.assert_allclose(A_o[3:6, 6:9], A_c[2:5, 7:10])
    assert np.linalg.matrix_rank(C_o) == 9


def test_zoh_matches_scipy_cont2discrete():
    A_c, B_c, *_ = linear_models(NOMINAL)
    Ad, Bd = zoh(A_c, B_c, 0.005)
    Ad2, Bd2, *_ = scipy.signal.cont2discrete((A_c, B_c, np.eye(10), np.zeros((10, 3))), 0.005, method="zoh")
    np.testing.assert_allclose(Ad, Ad2, atol=1e-13)
    np.testing.assert_allclose(Bd, Bd2, atol=1e-13)


def test_discrete_designs_are_stable_and_solve_their_riccati_equations():
    d, k = LqrDesign(NOMINAL, 0.005), KalmanDesign(NOMINAL, 0.005)
    assert np.max(np.abs(np.linalg.eigvals(d.Ad_c - d.Bd_c @ d.K))) < 1.0
    assert np.max(np.abs(np.linalg.eigvals(k.Ad_o - k.L @ k.C_o))) < 1.0
    assert dare_residual(k.Ad_o, k.C_o, k.Qw, k.Rv, k.P) < 1e-9  # (7-27)
    S = k.C_o @ k.P @ k.C_o.T + k.Rv
    np.testing.assert_allclose(k.L, k.Ad_o @ k.P @ k.C_o.T @ np.linalg.inv(S), atol=1e-10)  # (7-28)
    Q, R = LqrWeights().matrices()
    P = d.P_lqr
    K = np.linalg.solve(R + d.Bd_c.T @ P @ d.Bd_c, d.Bd_c.T @ P @ d.Ad_c)
    res = d.Ad_c.T @ P @ d.Ad_c - P - d.Ad_c.T @ P @ d.Bd_c @ K + Q
    assert np.max(np.abs(res)) / np.max(np.abs(P)) < 1e-9 and np.allclose(K, d.K)


@pytest.mark.parametrize(
    "name, Q, R",
    [("Q", -np.eye(10), np.eye(3)), ("R", np.eye(10), np.zeros((3, 3))), ("Q", np.triu(np.ones((10, 10))), np.eye(3))],
)  # not symmetric
def test_bad_lqr_weights_are_named(name, Q, R):
    A_c, B_c, *_ = linear_models(NOMINAL)
    Ad, Bd = zoh(A_c, B_c, 0.005)
    with pytest.raises(ValueError, match=f"'{name}'"):
        dlqr(Ad, Bd, Q, R)


def test_non_stabilisable_design_is_rejected():
    A_c, B_c, *_ = linear_models(NOMINAL)
    Ad, Bd = zoh(A_c, B_c, 0.005)
    with pytest.raises(ValueError, match="stabilis"):
        dlqr(Ad, np.zeros_like(Bd), np.eye(10), np.eye(3))  # no input: the unstable modes stay
    with pytest.raises(ValueError, match="'R_kalman'"):
        kalman_gain(np.eye(12), np.eye(9, 12), np.eye(12), -np.eye(9))
    with pytest.raises(ValueError, match="'theta_max'"):
        LqrDesign(NOMINAL, 0.005, LqrWeights(theta_max=0.0))


def test_euler_angles_with_atan2_in_every_quadrant():
    rng = np.random.default_rng(40)
    for _ in range(200):
        th = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 1.5), rng.uniform(-math.pi, math.pi)])
        np.testing.assert_allclose(euler_from_rotation(rot_from_theta(th)), th, atol=1e-12)
    th = np.array([0.2, 0.3, 2.8])  # theta3 in the second quadrant: arcsin(R21/cos) fails
    assert abs(math.asin(rot_from_theta(th)[1, 0] / math.cos(0.3)) - 2.8) > 1.0
    assert euler_from_rotation(rot_from_theta(th))[2] == pytest.approx(2.8)


def test_linear_pipeline_keeps_the_nonlinear_plant_upright_with_noise(scenario_result):
    for name in ("linear-balance", "linear-station", "linear-push"):
        res = scenario_result(name)
        assert res.status == "ok" and res.data["plant.b3[3]"].min() > math.cos(math.radians(10)), name
    st = scenario_result("linear-station")
    e = np.hypot(st.data["obs.p[1]"] - st.data["plant.p[1]"], st.data["obs.p[2]"] - st.data["plant.p[2]"])
    assert e[-1] == pytest.approx(math.hypot(0.3, 0.2), abs=0.05)  # the unobservable start offset stays


@pytest.mark.parametrize(
    "name",
    [
        "station-smc-s2",
        "station-observer",
        "linear-station",
        "combo-perfect-lqr",
        "combo-geometric-lqr",
        "combo-kalman-geometric",
    ],
)
def test_every_observer_controller_pipeline_runs(scenario_result, name):
    """perfect / geometric / Kalman observer x geometric / LQR controller, by scenario file only."""
    res = scenario_result(name)
    assert res.status == "ok" and res.data["plant.b3[3]"].min() > 0.5


def test_lqr_fmu_checks_its_period(fmu_dir):
    f = FmuInstance(fmu_dir / "LqrController.fmu", "lqr")
    f.initialize(parameters={"period": 0.005})
    with pytest.raises(FMICallException) as err:
        f.slave.doStep(0.0, 0.001)
    assert err.value.status == 3 and "designed for a period of 0.005 s" in f.last_error()
    f.free()
    g = FmuInstance(fmu_dir / "KalmanObserver.fmu", "kf")
    with pytest.raises(FMICallException):
        g.initialize(parameters={"gyro_std": -1.0})
    assert "'gyro_std'" in g.last_error()
    g.free()


def test_non_finite_inputs_of_the_linear_pipeline_are_errors():
    with pytest.raises(ValueError, match="'omega_b'"):
        LqrController(LqrDesign(NOMINAL, 0.005)).update(np.eye(3), [np.nan, 0, 0], np.zeros(3), [0, 0], [0, 0])
    kf = KalmanObserver(KalmanDesign(NOMINAL, 0.005))
    with pytest.raises(ValueError, match="'gyro'"):
        kf.update([np.nan, 0, 0], [0, 0, 1], [0.39, 0, -0.92], [0, 0, 0], [0, 0, 0], 0.005)
    with pytest.raises(ValueError, match="'tau'"):
        kf.update([0, 0, 0], [0, 0, 1], [0.39, 0, -0.92], [0, 0, 0], [np.inf, 0, 0], 0.005)
    assert np.all(np.isfinite(kf.state_outputs()))


def test_kalman_heading_does_not_jump_at_pi():
    """A heading crossing +-pi (atan2 jumps by 2 pi) must not make the estimate jump."""
    kf = KalmanObserver(KalmanDesign(NOMINAL, 0.005))
    m0 = np.array([0.39, 0, -0.92]) / np.linalg.norm([0.39, 0, -0.92])
    headings = np.concatenate((np.full(3000, 3.0), np.linspace(3.0, 3.4, 400), np.full(2000, 3.4)))
    estimates = []
    for psi in headings:
        R = rot_from_theta(np.array([0.0, 0.0, psi]))
        kf.update([0, 0, 0], R.T @ [0, 0, 1], R.T @ m0, [0, 0, 0], [0, 0, 0], 0.005)
        estimates.append(OBSERVER_LINEAR_STATE.split(kf.x)["theta"][2])
    assert np.max(np.abs(np.diff(estimates))) < 0.05  # no 2 pi jump
    assert abs(math.remainder(estimates[-1] - 3.4, 2 * math.pi)) < 0.02
