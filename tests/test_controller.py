"""Geometric control library: error functions, the laws' closed-loop identities, planner, domain."""

import math

import numpy as np
import pytest
from conftest import random_rotation

from controller.geometric import AttitudeGains, GeometricController, PlannerParams
from controller.switching import sat, sgn
from plant import PARAMETER_SETS, BallbotModel, static_tilt_acceleration
from plant.so3 import exp_so3, hat, s2_error_rate, s2_errors, so3_error_rate, so3_errors

NOMINAL = PARAMETER_SETS["table5-1-nominal"]


def out(ctrl, name):
    """One named output block of a controller's diagnostics array (a view)."""
    return ctrl.outputs.split(ctrl.y)[name]


def test_so3_error_function_and_its_rate_by_finite_differences():
    rng = np.random.default_rng(10)
    for _ in range(20):
        R, Rd = random_rotation(rng), random_rotation(rng)
        w = rng.standard_normal(3)
        phi, e_R = so3_errors(R, Rd)
        Re = Rd.T @ R
        assert phi == pytest.approx(0.5 * np.trace(np.eye(3) - Re))  # (3-35)
        np.testing.assert_allclose(hat(e_R), 0.5 * (Re - Re.T), atol=1e-15)  # (3-36)
        h = 1e-6  # R(t) = exp(t w~) R, Rd fixed
        d = (so3_errors(exp_so3(h * w) @ R, Rd)[1] - so3_errors(exp_so3(-h * w) @ R, Rd)[1]) / (2 * h)
        np.testing.assert_allclose(so3_error_rate(R, Rd, w), d, atol=1e-8)
        dphi = (so3_errors(exp_so3(h * w) @ R, Rd)[0] - so3_errors(exp_so3(-h * w) @ R, Rd)[0]) / (2 * h)
        assert dphi == pytest.approx(e_R @ (R.T @ w), abs=1e-8)  # V1' = e_R . e_w^b


def test_s2_error_function_and_its_rate_by_finite_differences():
    rng = np.random.default_rng(11)
    for _ in range(20):
        R, Rd = random_rotation(rng), random_rotation(rng)
        w, wd = rng.standard_normal(3), rng.standard_normal(3)
        b3, bd = R[:, 2], Rd[:, 2]
        phi, e = s2_errors(b3, bd)
        assert phi == pytest.approx(1 - bd @ b3) and np.allclose(e, np.cross(bd, b3))  # (5-2), (5-5)
        h = 1e-6
        f = lambda t: s2_errors(exp_so3(t * w) @ b3, exp_so3(t * wd) @ bd)
        np.testing.assert_allclose(s2_error_rate(b3, bd, w, wd), (f(h)[1] - f(-h)[1]) / (2 * h), atol=1e-8)
        assert (f(h)[0] - f(-h)[0]) / (2 * h) == pytest.approx(e @ (w - wd), abs=1e-8)  # (5-4)


def test_switching_functions_have_the_standard_sign():
    x = np.array([-2.0, -0.01, 0.0, 0.02, 3.0])
    np.testing.assert_array_equal(sgn(x), [-1, -1, 0, 1, 1])
    np.testing.assert_allclose(sat(x, 0.05), [-1, -0.2, 0, 0.4, 1])


def _state(rng, tilt=0.6):
    axis = rng.standard_normal(3)
    axis[2] = 0
    R = exp_so3(tilt * axis / np.linalg.norm(axis)) @ exp_so3(np.array([0, 0, rng.uniform(-3, 3)]))
    return R, rng.standard_normal(3), rng.standard_normal(3)


@pytest.mark.parametrize("manifold", ["SO3", "S2"])
def test_computed_torque_imposes_the_error_dynamics(manifold):
    """With the plant's own model, omega_b_dot = u exactly (5-11), i.e. (5-13) / (5-20) hold."""
    ctrl = GeometricController(AttitudeGains(law="computed-torque", manifold=manifold))
    model = BallbotModel(NOMINAL)
    rng = np.random.default_rng(12)
    for _ in range(10):
        R, ws, wb = _state(rng)
        tau = ctrl.update(R, wb, ws)
        _, wb_dot = model.accelerations(R, ws, wb, tau)
        e_att, e_w = out(ctrl, "e_att"), out(ctrl, "e_omega")
        kp, Kd = 20.0, 10.0
        lhs = wb_dot + (kp * R @ e_att if manifold == "SO3" else kp * e_att) + Kd * e_w
        np.testing.assert_allclose(lhs, 0.0, atol=1e-9)


@pytest.mark.parametrize("manifold", ["SO3", "S2"])
def test_sliding_mode_imposes_the_reaching_law(manifold):
    """With the plant's own model, S' = -eta sat(S) - k S exactly (5-44 / 5-56), by differencing S."""
    g = AttitudeGains(law="sliding-mode", manifold=manifold, eta=2.0, Delta=0.05)
    ctrl = GeometricController(g)
    model = BallbotModel(NOMINAL)
    rng = np.random.default_rng(13)
    for _ in range(10):
        R, ws, wb = _state(rng)
        tau = ctrl.update(R, wb, ws)
        S0 = out(ctrl, "S").copy()
        ws_dot, wb_dot = model.accelerations(R, ws, wb, tau)
        h = 1e-6

        def S_at(t):
            c = GeometricController(g)
            c.update(exp_so3(t * wb) @ R, wb + t * wb_dot, ws + t * ws_dot)
            return out(c, "S").copy()

        S_dot = (S_at(h) - S_at(-h)) / (2 * h)
        np.testing.assert_allclose(S_dot, -g.eta * sat(S0, g.Delta) - g.k * S0, atol=1e-6)


def test_planner_inversion_and_maximum_acceleration():
    """(5-74) inverts f exactly; omega_s_dot_max = |f(b3_max)| = 54.5510 rad/s^2 (5-5-6)."""
    model = BallbotModel(NOMINAL)
    for wd in ([10.0, 0.0], [0.0, -30.0], [20.0, 35.0], [-50.0, 10.0]):
        b3 = model.invert_static_relation(np.array(wd), 5)
        assert b3[2] > 0 and np.linalg.norm(b3) == pytest.approx(1.0)
        np.testing.assert_allclose(model.static_acceleration(b3), [*wd, 0.0], atol=1e-8)
    ctrl = GeometricController(planner=PlannerParams(position_control=True, max_tilt=math.pi / 4))
    assert round(ctrl.omega_s_dot_max, 4) == 54.5510
    assert ctrl.omega_s_dot_max == pytest.approx(static_tilt_acceleration(NOMINAL, math.pi / 4), rel=1e-12)


def test_planner_saturates_at_the_maximum_tilt_and_points_the_right_way():
    ctrl = GeometricController(planner=PlannerParams(position_control=True))
    ctrl.update(np.eye(3), np.zeros(3), np.zeros(3), p=(0.0, 0.0), p_ref=(100.0, 0.0))
    bd = out(ctrl, "b_d")
    assert math.degrees(math.acos(bd[2])) == pytest.approx(45.0, abs=1e-6)  # saturated (5-77)
    assert bd[0] > 0 and abs(bd[1]) < 1e-12  # lean towards +x to go +x
    assert np.hypot(*out(ctrl, "omega_s_dot_d")) == pytest.approx(ctrl.omega_s_dot_max)


def test_integral_action_accumulates_and_freezes_under_saturation():
    ctrl = GeometricController(planner=PlannerParams(position_control=True, C_i=1.0))
    for _ in range(10):
        ctrl.update(np.eye(3), np.zeros(3), np.zeros(3), p=(0.1, 0.0), dt=0.01)
    np.testing.assert_allclose(ctrl.integral, [0.01, 0.0])
    for _ in range(10):
        ctrl.update(np.eye(3), np.zeros(3), np.zeros(3), p=(50.0, 0.0), dt=0.01)
    np.testing.assert_allclose(ctrl.integral, [0.01, 0.0])  # saturated: frozen


def test_heading_gives_the_desired_rotation():
    ctrl = GeometricController(planner=PlannerParams(position_control=True, heading=(0.0, 1.0, 0.0)))
    bd = np.array([0.3, -0.2, math.sqrt(1 - 0.13)])
    Rd = ctrl.desired_attitude(bd)
    np.testing.assert_allclose(Rd.T @ Rd, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(Rd[:, 2], bd)
    assert np.linalg.det(Rd) == pytest.approx(1.0) and Rd[1, 0] > 0.9  # b1 close to the heading


@pytest.mark.parametrize("b3z", [-0.2, -1.0 / 2.509, -0.9])
def test_outside_lemma1_the_torque_stays_finite_saturated_and_flagged(b3z):
    """b3z <= 0, including c b3z = -1 where g2 is singular: no NaN, |tau| <= tau_sat, a flag, one warning."""
    warnings = []
    ctrl = GeometricController(AttitudeGains(law="computed-torque", manifold="SO3", tau_sat=40.0), warn=warnings.append)
    c = ctrl.model.lemma1_c
    z = -1.0 / c if abs(b3z + 1 / 2.509) < 1e-9 else b3z
    R = exp_so3(np.array([math.acos(z), 0.0, 0.0]))
    for _ in range(3):
        tau = ctrl.update(R, np.array([0.5, 0, 0]), np.zeros(3))
        assert np.all(np.isfinite(tau)) and np.max(np.abs(tau)) <= 40.0
        assert ctrl.out_of_domain
    assert len(warnings) >= 1 and "Lemma 1" in warnings[0]
    assert len(warnings) == len(set(warnings))  # each warned once


@pytest.mark.parametrize(
    "field, value", [("law", "pid"), ("manifold", "SE3"), ("switching", "tanh"), ("eta", -1.0), ("Delta", 0.0)]
)
def test_bad_law_names_and_gains_are_named(field, value):
    with pytest.raises(ValueError, match=f"'{field}'"):
        GeometricController(AttitudeGains(**{field: value}))


def test_non_finite_state_is_an_error_not_a_torque(fmu_dir):
    ctrl = GeometricController(planner=PlannerParams(position_control=True))
    with pytest.raises(ValueError, match="'R_b'"):
        ctrl.update(np.full((3, 3), np.nan), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="'p'"):
        ctrl.update(np.eye(3), np.zeros(3), np.zeros(3), p=(np.nan, 0.0))
    with pytest.raises(ValueError, match="overflowed: input 'omega_b'"):  # finite, but beyond range
        ctrl.update(np.eye(3), np.array([0.0, 1e300, 0.0]), np.zeros(3))
    from scenarios.engine.fmu import FMICallException, FmuInstance

    f = FmuInstance(fmu_dir / "GeometricController.fmu", "ctrl")
    f.initialize()
    f.set({"R_b[1,1]": 1.0, "R_b[2,2]": 1.0, "R_b[3,3]": 1.0})
    with pytest.raises(FMICallException) as err:  # refused where it enters
        f.set({"omega_b[2]": float("inf")})
    assert err.value.status == 3 and "the value inf of 'omega_b[2]' is not finite" in f.last_error()
    f.slave.doStep(0.0, 1e-3)
    assert all(np.isfinite(f.get(["tau[1]", "tau[2]", "tau[3]", "V1", "b_d[1]"])))
    f.free()
