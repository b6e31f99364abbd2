"""Section 5-5 reproduced through the FMUs and the master (issue: geometric control, must-show)."""

import math

import numpy as np
import pytest

from plant import PARAMETER_SETS
from scenarios.engine.fmu import FMICallException, FmuInstance

NOMINAL = PARAMETER_SETS["table5-1-nominal"]


def xy(res):
    return np.column_stack((res.data["plant.p[1]"], res.data["plant.p[2]"]))


def test_friction_ct_settles_at_constant_tilt_while_the_ball_runs_away(scenario_result):
    res = scenario_result("friction-ct-s2")
    late = res.t > res.t[-1] - 2.0
    b3z = res.data["plant.b3[3]"][late]
    assert np.ptp(b3z) < 0.01 and math.degrees(math.acos(b3z[-1])) > 50  # constant, large tilt
    speed = np.hypot(res.data["plant.v[1]"], res.data["plant.v[2]"])[late]
    assert np.min(speed) > 1.0  # still running away
    assert scenario_result("friction-smc-s2").data["ctrl.V1"][-1] < 1e-4


def _lateral_deviation(path):
    """Largest distance of the path from the straight line through its start and farthest point."""
    far = path[np.argmax(np.linalg.norm(path - path[0], axis=1))] - path[0]
    n = np.array([-far[1], far[0]]) / np.linalg.norm(far)
    return np.max(np.abs((path - path[0]) @ n))


def test_station_keeping_returns_and_the_s2_path_is_straighter(scenario_result):
    so3, s2 = scenario_result("station-smc-so3"), scenario_result("station-smc-s2")
    for res in (so3, s2):
        assert np.linalg.norm(xy(res)[-1]) < 0.01
    d_so3, d_s2 = _lateral_deviation(xy(so3)), _lateral_deviation(xy(s2))
    assert d_s2 < 0.5 * d_so3, (d_s2, d_so3)  # Figure 5-14


def test_p2p_backs_away_first_from_upright_rest(scenario_result):
    """Non-minimum-phase zero dynamics: to go to (1, 1) the ball first moves away from it."""
    res = scenario_result("p2p-1-1-upright")
    dist = np.linalg.norm(xy(res) - [1.0, 1.0], axis=1)
    assert dist.max() - dist[0] > 0.1
    assert dist[-1] < 0.05
    res = scenario_result("p2p-1-1")
    assert res.data["plant.p[1]"].min() < -0.01 and np.linalg.norm(xy(res)[-1] - [1, 1]) < 0.05


def test_p2p_15_15_converges_upright_and_overshoots_the_tilt_limit(scenario_result):
    res = scenario_result("p2p-15-15")
    assert np.linalg.norm(xy(res)[-1] - [15, 15]) < 0.05
    assert res.data["plant.b3[3]"].min() > 0
    max_tilt = math.degrees(math.acos(res.data["plant.b3[3]"].min()))
    desired = math.degrees(math.acos(res.data["ctrl.b_d[3]"].min()))
    assert desired == pytest.approx(45.0, abs=0.01)  # b_d is held at the 45 deg limit
    assert max_tilt > 45.0  # the body overshoots it (Figure 5-16)


def test_persistent_push_steady_error_matches_the_static_balance(scenario_result):
    """At rest with tau_dist = (-20, 0, 0): the wheels carry no torque, gravity balances the push,
    m_b g l b3y = -20, and the planner must be asking for the sphere acceleration f(b3) of that
    lean: C_p e_p = -(v_dot) with v_dot_y = -r_s f_x(b3)."""
    res = scenario_result("push-persistent")
    p = NOMINAL
    s = 20.0 / (p.m_b * p.g * p.l)  # sin of the lean
    a = p.j_s + (p.m_s + p.m_b) * p.r_s**2
    f_x = p.m_b * p.g * p.l * s / (a + p.m_b * p.r_s * p.l * math.sqrt(1 - s * s))
    e_y = p.r_s * f_x / 4.0  # C_p = 4
    assert res.data["plant.b3[2]"][-1] == pytest.approx(-s, abs=2e-3)
    assert res.data["plant.p[2]"][-1] == pytest.approx(e_y, abs=0.01)
    assert res.data["plant.p[1]"][-1] == pytest.approx(4.0, abs=0.01)
    fixed = scenario_result("push-persistent-integral")
    assert np.linalg.norm(xy(fixed)[-1] - [4.0, 0.0]) < 0.01


def test_push_recovers(scenario_result):
    res = scenario_result("push")
    during = (res.t > 1.0) & (res.t < 2.0)
    assert np.max(np.abs(res.data["plant.p[2]"][during])) > 0.05  # it was pushed off the line
    assert np.linalg.norm(xy(res)[-1] - [4.0, 0.0]) < 0.05


def test_circle_radius_is_smaller_and_triangle_lags(scenario_result):
    res = scenario_result("circle")
    r = np.linalg.norm(xy(res), axis=1)[res.t > 10.0]
    assert r.max() < 2.0 and r.min() > 1.5
    tri = scenario_result("triangle")
    ref = np.column_stack((tri.data["ref.p_ref[1]"], tri.data["ref.p_ref[2]"]))
    err = np.linalg.norm(xy(tri) - ref, axis=1)
    # lag: the error is smallest when the reference is shifted back in time by some 0.1 s
    shifts = range(0, 200, 5)
    errs = [np.mean(np.linalg.norm(xy(tri)[s:] - ref[: len(ref) - s], axis=1)) for s in shifts]
    best = list(shifts)[int(np.argmin(errs))] * 0.005
    assert 0.1 < best < 1.0 and np.mean(err) < 0.5


def test_sampled_sliding_mode_at_200_hz(scenario_result):
    """h (eta/Delta + k) < 1 keeps the boundary layer: 1 kHz with the thesis' gains and 200 Hz with
    Delta = 0.3 converge; 200 Hz with the thesis' Delta = 0.05 chatters."""
    fast, slow, tuned = (
        scenario_result(n) for n in ("station-smc-s2-1khz", "station-smc-s2-200hz", "station-smc-s2-200hz-tuned")
    )
    late = lambda r: r.t > r.t[-1] - 3.0
    chatter = lambda r: np.std(np.diff(r.data["ctrl.tau[1]"][late(r)]))
    assert chatter(slow) > 10 * chatter(fast) and chatter(slow) > 10 * chatter(tuned)
    assert np.linalg.norm(xy(tuned)[-1]) < 0.05 and np.linalg.norm(xy(fast)[-1]) < 0.05


def test_omega_s_dot_max_is_a_calculated_parameter(fmu_dir):
    f = FmuInstance(fmu_dir / "GeometricController.fmu", "ctrl")
    f.initialize(parameters={"max_tilt": math.pi / 4})
    assert f.variables["omega_s_dot_max"].causality == "calculatedParameter"
    assert round(f.get(["omega_s_dot_max"])[0], 4) == 54.5510
    f.free()


@pytest.mark.parametrize("name, value", [("law", "lqr"), ("manifold", "S3"), ("switching", "tanh")])
def test_unknown_law_fails_initialisation(fmu_dir, name, value):
    f = FmuInstance(fmu_dir / "GeometricController.fmu", "ctrl")
    with pytest.raises(FMICallException) as err:
        f.initialize(parameters={name: value})
    assert err.value.status == 3 and f"'{name}'" in f.last_error()
    f.free()
