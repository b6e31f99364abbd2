"""Adaptive computed torque (issue 16, first half): the regressor against the plant library's
model, the projection onto physical parameters, the Lyapunov argument of docs/adaptive.md, the
gains' validation, and the scenarios' must-shows."""

import math
from pathlib import Path

import numpy as np
import pytest

from controller.adaptive import (
    AdaptationGains,
    AdaptiveComputedTorque,
    params_of,
    project,
    regressor,
    theta_of,
)
from controller.geometric import AttitudeGains, GeometricController
from plant import PARAMETER_SETS, BallbotModel, BallbotParams, BallbotPlant, InitialState
from plant.model import OMEGA_B_DOT
from plant.so3 import exp_so3, hat, s2_error_rate, so3_error_rate

NOMINAL, ALTERNATIVE = PARAMETER_SETS["table5-1-nominal"], PARAMETER_SETS["table5-1-alternative"]
SETS = [NOMINAL, ALTERNATIVE, PARAMETER_SETS["table7-1"]]
#: the initial state of uncertain-ct-so3 and uncertain-adaptive-* (section 5-5-2)
START = InitialState(theta0=(math.pi / 6, 2 * math.pi / 9, 11 * math.pi / 18), omega_b0=(0.2, 0.1, 0.05))


def _state(rng, upright=False):
    """A random attitude (upper half sphere if ``upright``) and random rates."""
    while True:
        R = exp_so3(rng.normal(size=3) * (0.6 if upright else 2.0))
        if not upright or R[2, 2] > 0.3:
            return R, rng.normal(size=3), rng.normal(size=3)


def _Y(p, R, ws, wb, a_s, a_b):
    return regressor(R, ws, wb, a_s, a_b, p.r_s, p.g)


@pytest.mark.parametrize("p", SETS, ids=["nominal", "alternative", "table7-1"])
def test_regressor_times_theta_is_the_models_equations_of_motion(p):
    """Three independent identities against BallbotModel (C core) for random states:
    Y(q, qd, qdd(tau)) theta = B tau with qdd from the model's forward dynamics; the part linear
    in the accelerations is the model's mass matrix; the part in the rates is its bias vector."""
    rng, m, theta = np.random.default_rng(3), BallbotModel(p), theta_of(p)
    z = np.zeros(3)
    for _ in range(20):
        R, ws, wb = _state(rng)
        tau = rng.normal(size=3) * 5
        a_s, a_b = m.accelerations(R, ws, wb, tau)
        assert np.allclose(_Y(p, R, ws, wb, a_s, a_b) @ theta, m.input_matrix(R) @ tau, atol=1e-10)
        qdd = rng.normal(size=6)
        M_q = _Y(p, R, ws, wb, qdd[:3], qdd[3:]) @ theta - _Y(p, R, ws, wb, z, z) @ theta
        assert np.allclose(M_q, m.mass_matrix(R) @ qdd, atol=1e-10)
        h = _Y(p, R, ws, wb, z, z) @ theta - _Y(p, R, z, z, z, z) @ theta
        assert np.allclose(h, m.bias(R, ws, wb), atol=1e-10)


def test_the_model_is_affine_in_theta():
    """Independent of the regressor: the model's terms for the mid-point of two parameter sets'
    theta are the mean of theirs (only true if theta is a linear parametrisation)."""
    rng, z = np.random.default_rng(4), np.zeros(3)
    mid = params_of(0.5 * (theta_of(NOMINAL) + theta_of(ALTERNATIVE)), NOMINAL)
    models = [BallbotModel(p) for p in (NOMINAL, ALTERNATIVE, mid)]
    for _ in range(10):
        R, ws, wb = _state(rng)
        qdd = rng.normal(size=6)
        terms = []
        for m in models:
            a_s, a_b = m.accelerations(R, ws, wb, z)  # M qdd0 + h + G = 0 at tau = 0
            terms.append(m.mass_matrix(R) @ (qdd - np.concatenate((a_s, a_b))))  # = M qdd + h + G
        assert np.allclose(terms[2], 0.5 * (terms[0] + terms[1]), atol=1e-9)


def test_params_of_inverts_theta_of():
    for p in SETS:
        q = params_of(theta_of(p), NOMINAL)
        for name in ("m_s", "m_b", "j_s", "l"):
            assert getattr(q, name) == pytest.approx(getattr(p, name), rel=1e-12)
        assert np.allclose(q.j_b, p.j_b, rtol=1e-12)


def test_regressor_columns_match_finite_differences_of_the_model_in_theta():
    """Column k of Y is d(model terms)/d theta_k: central differences of the model's terms over
    parameter sets built from theta +- delta e_k (terms as in test_the_model_is_affine_in_theta)."""
    rng, z = np.random.default_rng(5), np.zeros(3)
    R, ws, wb = _state(rng)
    qdd = rng.normal(size=6)
    theta = theta_of(ALTERNATIVE)

    def terms(th):
        m = BallbotModel(params_of(th, ALTERNATIVE))
        a_s, a_b = m.accelerations(R, ws, wb, z)
        return m.mass_matrix(R) @ (qdd - np.concatenate((a_s, a_b)))

    Y = _Y(ALTERNATIVE, R, ws, wb, qdd[:3], qdd[3:])
    for k in range(7):
        d = np.zeros(7)
        d[k] = 1e-4 * theta[k]
        col = (terms(theta + d) - terms(theta - d)) / (2 * d[k])
        assert np.allclose(col, Y[:, k], rtol=1e-6, atol=1e-7), k


# --- projection ------------------------------------------------------------------------------
def _bounds(spread=30.0):
    t0 = theta_of(NOMINAL)
    return t0 / spread, t0 * spread


def test_projection_keeps_the_estimates_physical_and_never_moves_away_from_the_truth():
    rng = np.random.default_rng(6)
    lo, hi = _bounds()
    gamma = np.array([1.0, 1.0, 50.0, 50.0, 10.0, 10.0, 10.0])
    truth = theta_of(ALTERNATIVE)
    for _ in range(300):
        theta = theta_of(NOMINAL) * np.exp(rng.normal(size=7) * 3.0) * rng.choice([1, -1], size=7, p=[0.8, 0.2])
        out = project(theta, gamma, lo, hi, 0.1, NOMINAL.r_s)
        p = params_of(out, NOMINAL).validate()  # positive masses and inertias, triangle inequality
        assert p.m_s >= 0.1 * (1 - 1e-9) and p.m_b > 0 and p.l > 0
        assert np.all(out >= lo * (1 - 1e-12)) and np.all(out <= hi * (1 + 1e-12))
        dist = lambda t: (t - truth) @ ((t - truth) / gamma)  # noqa: E731
        assert dist(out) <= dist(theta) * (1 + 1e-12)


def test_projection_leaves_a_valid_estimate_alone():
    lo, hi = _bounds()
    theta = theta_of(ALTERNATIVE)
    assert np.array_equal(project(theta, np.ones(7), lo, hi, 0.1, NOMINAL.r_s), theta)


def test_projection_onto_the_cone_lands_on_m_s_min():
    """A point with too much m_b for its (m_s + m_b) r_s^2 goes to the boundary m_s = m_s_min."""
    lo, hi = _bounds()
    theta = theta_of(NOMINAL).copy()
    theta[0] = 0.5 * NOMINAL.m_b * NOMINAL.r_s**2  # m_s would be -m_b / 2
    out = project(theta, np.ones(7), lo, hi, 0.1, NOMINAL.r_s)
    assert params_of(out, NOMINAL).m_s == pytest.approx(0.1, rel=1e-6)


# --- the Lyapunov argument (docs/adaptive.md) -----------------------------------------------
def _oracle_case(rng, manifold):
    """Controller with the nominal estimate on the alternative robot: the torque, the true
    accelerations, the estimated model's prediction and the oracle Phi (true inertia)."""
    ctrl = AdaptiveComputedTorque(AttitudeGains(law="computed-torque", manifold=manifold), warn=lambda m: None)
    true = BallbotModel(ALTERNATIVE)
    R, ws, wb = _state(rng, upright=True)
    tau = ctrl.inner.update(R, wb, ws)
    a_s, a_b = true.accelerations(R, ws, wb, tau)
    r_s, r_b = ctrl.inner.model.accelerations(R, ws, wb, tau)
    Y = _Y(NOMINAL, R, ws, wb, r_s, r_b)
    Phi = np.linalg.solve(true.mass_matrix(R), Y)[OMEGA_B_DOT]
    return ctrl, R, wb, a_b, r_b, Phi


@pytest.mark.parametrize("manifold", ["SO3", "S2"])
def test_the_acceleration_error_is_linear_in_the_parameter_error(manifold):
    """omega_b_dot - u = [M(theta)^-1 Y(q, qd, qdd_r)]_body (theta_hat - theta) exactly."""
    rng = np.random.default_rng(7)
    for _ in range(10):
        ctrl, R, wb, a_b, u, Phi = _oracle_case(rng, manifold)
        assert np.allclose(a_b - u, Phi @ (ctrl.theta - theta_of(ALTERNATIVE)), atol=1e-9)


@pytest.mark.parametrize("manifold", ["SO3", "S2"])
def test_lyapunov_function_decreases_in_the_oracle_case(manifold):
    r"""With the oracle Phi the law's V = k_p phi + e_w'e_w/2 + c e_w'e + theta~'Gamma^-1 theta~/2
    (e = R e_R or e_b3) has dV/dt <= -z'Wz, z = (|e|, |e_w|), W positive definite for
    c = 3 < 4.44 (k_p = 20, K_d = 10): the bound of docs/adaptive.md, at random states."""
    rng = np.random.default_rng(8)
    k_p, K_d, c = 20.0, 10.0, AdaptationGains().c_adapt
    W = np.array([[c * k_p, -c * K_d / 2], [-c * K_d / 2, K_d - c]])
    lam = np.linalg.eigvalsh(W).min()
    assert lam > 0
    for _ in range(20):
        ctrl, R, wb, a_b, u, Phi = _oracle_case(rng, manifold)
        y = ctrl.inner.outputs.split(ctrl.inner.y)
        e_att, e_w = y["e_att"], y["e_omega"]
        s = ctrl.signal(R, e_att, e_w)
        theta_dot = -ctrl.gamma * (Phi.T @ s)
        d = ctrl.theta - theta_of(ALTERNATIVE)
        if manifold == "SO3":
            e = R @ e_att
            e_dot = hat(wb) @ e + R @ so3_error_rate(R, np.eye(3), e_w)
        else:
            e = e_att
            e_dot = s2_error_rate(R[:, 2], np.array([0.0, 0.0, 1.0]), wb, np.zeros(3))
        V_dot = k_p * e @ e_w + e_w @ a_b + c * (e_dot @ e_w + e @ a_b) + d @ (theta_dot / ctrl.gamma)
        z = np.array([np.linalg.norm(e), np.linalg.norm(e_w)])
        assert V_dot <= -lam * z @ z + 1e-9, (V_dot, z)
        # frozen in the dead zone, s' Phi theta~ = s' r is left: the bound uses |s| <= (1 + c)|z|
        assert np.linalg.norm(s) <= (1 + c) * np.linalg.norm(z) + 1e-12
        # without the cross term (c = 0) the derivative is exactly -e_w' K_d e_w
        V0_dot = k_p * e @ e_w + e_w @ a_b - d @ (Phi.T @ e_w)
        assert V0_dot == pytest.approx(-K_d * e_w @ e_w, rel=1e-9, abs=1e-9)


def _first_two_samples(h):
    """The adaptive controller (nominal estimate) on the alternative robot at START for one
    sample of ``h``: its residual at the second sample, and the exact |omega_b_dot - u| at the first."""
    ctrl = AdaptiveComputedTorque(warn=lambda m: None)
    plant = BallbotPlant(ALTERNATIVE, initial=START, warn=lambda m: None)
    x0 = (plant.R_b.copy(), plant.omega_s.copy(), plant.omega_b.copy())
    tau = ctrl.update(x0[0], x0[2], x0[1], dt=h)
    assert ctrl.estimates[-1] == 0.0 and np.array_equal(ctrl.theta, theta_of(NOMINAL))  # frozen at the first
    true, estimated = BallbotModel(ALTERNATIVE), ctrl.inner.model
    exact = np.linalg.norm(true.accelerations(*x0, tau)[1] - estimated.accelerations(*x0, tau)[1])
    plant.advance(h, tau)
    ctrl.update(plant.R_b, plant.omega_b, plant.omega_s, dt=h)
    return ctrl.estimates[-1], exact


def test_the_residual_converges_to_the_acceleration_error():
    """The measured residual tends to |Phi theta~| = |omega_b_dot - u| (the error equation) as
    the sample shrinks, first order (it is the mean over the sample, the exact value at its start)."""
    (r1, exact), (r2, _) = _first_two_samples(1e-3), _first_two_samples(5e-4)
    assert exact > 1.0  # the nominal model is far from the alternative robot
    assert abs(r1 - exact) < 0.05 * exact
    assert abs(r2 - exact) < 0.6 * abs(r1 - exact)


@pytest.mark.parametrize("manifold", ["SO3", "S2"])
def test_on_the_nominal_robot_the_adaptive_law_is_computed_torque(manifold):
    """The correct model leaves a residual of O(h^2), far inside the dead zone: the estimate never
    moves and the torques are computed torque's, sample for sample, through the whole transient."""
    gains = AttitudeGains(law="computed-torque", manifold=manifold)
    ad, ct = AdaptiveComputedTorque(gains, warn=lambda m: None), GeometricController(gains, warn=lambda m: None)
    plant = BallbotPlant(NOMINAL, initial=START, warn=lambda m: None)
    worst = 0.0
    for _ in range(1500):
        args = (plant.R_b.copy(), plant.omega_b.copy(), plant.omega_s.copy())
        tau = ad.update(*args)
        assert np.allclose(tau, ct.update(*args), rtol=0, atol=1e-9)
        worst = max(worst, ad.estimates[-1])
        plant.advance(1e-3, tau)
    assert np.array_equal(ad.theta, theta_of(NOMINAL))
    assert 0.0 < worst < AdaptationGains().deadzone / 100


def test_a_correct_model_stays_in_the_dead_zone_with_varying_steps():
    """The residual divides by the step over which the torque was held, not the next one: steps
    of 1 and 2 ms alternating leave a correct model's estimate alone, as constant steps do."""
    ctrl = AdaptiveComputedTorque(warn=lambda m: None)
    plant = BallbotPlant(NOMINAL, initial=START, warn=lambda m: None)
    for k in range(600):
        h = 1e-3 if k % 2 else 2e-3
        tau = ctrl.update(plant.R_b, plant.omega_b, plant.omega_s, dt=h)
        assert ctrl.estimates[-1] < AdaptationGains().deadzone / 10, k
        plant.advance(h, tau)
    assert np.array_equal(ctrl.theta, theta_of(NOMINAL))


def test_without_a_dead_zone_the_estimate_moves_from_the_first_sample():
    """deadzone = 0 is the plain gradient law: the estimate moves wherever the adaptation signal
    is not zero, the first sample included."""
    ctrl = AdaptiveComputedTorque(adaptation=AdaptationGains(deadzone=0.0), warn=lambda m: None)
    plant = BallbotPlant(NOMINAL, initial=START, warn=lambda m: None)
    ctrl.update(plant.R_b, plant.omega_b, plant.omega_s)
    assert not np.array_equal(ctrl.theta, theta_of(NOMINAL))


def test_the_estimate_stays_put_without_error():
    """Upright at rest on the nominal robot: no error, no torque, no adaptation."""
    ctrl = AdaptiveComputedTorque(warn=lambda m: None)
    for _ in range(5):
        ctrl.update(np.eye(3), np.zeros(3), np.zeros(3))
    assert np.array_equal(ctrl.theta, theta_of(NOMINAL))


# --- validation ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "changes, name",
    [
        ({"Gamma": (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, -1.0)}, "Gamma"),
        ({"Gamma": (1.0, 1.0)}, "Gamma"),
        ({"Gamma": (1.0, 1.0, math.nan, 1.0, 1.0, 1.0, 1.0)}, "Gamma"),
        ({"theta_spread": 1.0}, "theta_spread"),
        ({"m_s_min": 0.0}, "m_s_min"),
        ({"c_adapt": -1.0}, "c_adapt"),
        ({"deadzone": -0.1}, "deadzone"),
        ({"deadzone": math.inf}, "deadzone"),
    ],
)
def test_bad_adaptation_gains_are_refused_by_name(changes, name):
    with pytest.raises(ValueError, match=f"'{name}'"):
        AdaptationGains(**changes).validate()


def test_only_computed_torque_adapts():
    with pytest.raises(ValueError, match="'law'"):
        AdaptiveComputedTorque(AttitudeGains(law="sliding-mode"))


def test_an_initial_estimate_outside_the_physical_set_is_refused():
    with pytest.raises(ValueError, match="m_b"):
        AdaptiveComputedTorque(model=BallbotParams(m_b=-1.0))


# --- the scenarios (issue 16 must-show 1) ---------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("manifold", ["so3", "s2"])
def test_adaptive_stays_up_where_computed_torque_falls(manifold, scenario_result):
    ct = scenario_result("uncertain-ct-so3")
    ad = scenario_result(f"uncertain-adaptive-{manifold}")
    assert ct.data["plant.b3[3]"].min() < 0
    assert ad.data["plant.b3[3]"].min() > 0.5
    late = ad.t >= 9.0
    assert ad.data["ctrl.V1"][late].max() < 1e-3
    for name in ("m_b_hat", "l_hat", "m_s_hat"):
        x = ad.data[f"ctrl.{name}"]
        assert np.all(np.isfinite(x)) and x.min() > 0


# --- mc-uncertainty (issue 16 must-show 2) ---------------------------------------------------
@pytest.mark.slow
def test_the_adaptive_pipeline_leaves_the_other_pipelines_draws_unchanged(tmp_path, fmu_dir):
    """The shipped sweep against the same spec without the adaptive pipeline: identical draws."""
    import re

    from scenarios.studies.sweeping import load_sweep

    shipped = Path(__file__).resolve().parents[1] / "scenarios" / "catalogue" / "sweeps" / "mc-uncertainty.toml"
    text = shipped.read_text()
    without = re.sub(r', adaptive-so3 = "uncertain-adaptive-so3"', "", text)
    assert without != text
    (tmp_path / "mc-uncertainty.toml").write_text(without)
    a, b = load_sweep(shipped, fmu_dir), load_sweep(tmp_path / "mc-uncertainty.toml", fmu_dir)
    assert "adaptive-so3" in a.pipelines and "adaptive-so3" not in b.pipelines
    assert a.samples == b.samples
