"""n omni-wheels: the layout, the plant and the controller with 3, 4 and 5 wheels.

Only the body torque W tau enters the dynamics (B = (r_s/r_w)[I; -I] R_b W, (4-48)), so a
controller that allocates the same body torque over n wheels (least norm for n > 3) must give
the three-wheel motion, with motor torques whose squared norm scales as 3/n (W W^T is
proportional to n for evenly spaced wheels)."""

import math

import numpy as np
import pytest

from controller.geometric import AttitudeGains, GeometricController, PlannerParams
from plant import PARAMETER_SETS, BallbotModel, BallbotPlant, InitialState, SensorParams, omni_wheel_layout

NOMINAL = PARAMETER_SETS["table5-1-nominal"]
START = InitialState(theta0=(math.pi / 6, 2 * math.pi / 9, 11 * math.pi / 18), omega_b0=(0.2, 0.1, 0.05))


def test_three_wheel_layout_is_figure_4_3_and_four_wheels_are_90_degrees_apart():
    s, c, h = math.sin(math.pi / 4), math.cos(math.pi / 4), math.sqrt(3) / 2
    r, u = omni_wheel_layout(math.pi / 4)
    np.testing.assert_array_equal(r, [[s, 0, c], [-0.5 * s, h * s, c], [-0.5 * s, -h * s, c]])
    np.testing.assert_array_equal(u, [[0, 1, 0], [-h, -0.5, 0], [h, -0.5, 0]])
    r, u = omni_wheel_layout(math.pi / 4, 4)
    np.testing.assert_array_equal(r, [[s, 0, c], [0, s, c], [-s, 0, c], [0, -s, c]])
    np.testing.assert_array_equal(u, [[0, 1, 0], [-1, 0, 0], [0, -1, 0], [1, 0, 0]])


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 8])
def test_evenly_spaced_wheels_are_unit_orthogonal_and_their_map_scales_with_n(n):
    r, u = omni_wheel_layout(0.7, n)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.sum(r * u, axis=1), 0.0, atol=1e-15)  # drive direction tangent to the ball
    W = BallbotModel(NOMINAL, r, u).W
    W3 = BallbotModel(NOMINAL, *omni_wheel_layout(0.7, 3)).W
    np.testing.assert_allclose(W @ W.T, (n / 3) * (W3 @ W3.T), atol=1e-14)


@pytest.mark.parametrize("n", [2, 9])
def test_a_wheel_count_outside_3_to_8_is_named(n):
    with pytest.raises(ValueError, match=f"number of wheels must lie in \\[3, 8\\], got {n}"):
        omni_wheel_layout(math.pi / 4, n)


def _closed_loop(n, seconds=3.0, h=1e-3):
    wheels = omni_wheel_layout(NOMINAL.alpha, n)
    plant = BallbotPlant(NOMINAL, initial=START, wheels=wheels, warn=lambda m: None)
    ctrl = GeometricController(AttitudeGains(), PlannerParams(position_control=True), NOMINAL, wheels=wheels)
    states, torques = [], []
    for _ in range(round(seconds / h)):
        o = plant.output_layout.split(plant.y)
        tau = ctrl.update(o["R_b"], o["omega_b"], o["omega_s"], o["p"], o["v"], dt=h)
        plant.advance(h, tau)
        states.append(np.concatenate((plant.R_b.ravel(), plant.omega_b, plant.omega_s)))
        torques.append(tau)
    return np.array(states), np.array(torques), plant


def test_four_and_five_wheels_give_the_three_wheel_motion_with_least_norm_torques():
    x3, t3, _ = _closed_loop(3)
    for n in (4, 5):
        x, t, plant = _closed_loop(n)
        assert t.shape[1] == n and plant.output_layout.signal("enc").shape == (n,)
        np.testing.assert_allclose(x, x3, atol=1e-9)  # the same body torque every sample
        np.testing.assert_allclose(np.sum(t**2, axis=1), (3 / n) * np.sum(t3**2, axis=1), rtol=1e-6, atol=1e-12)
    assert x3[:, 8].min() > 0.6 and x3[-1, 8] > 0.95  # b3z: the 5-5-1 start recovering


def test_torques_and_encoder_offsets_sized_for_another_wheel_count_are_named():
    plant = BallbotPlant(NOMINAL, wheels=omni_wheel_layout(NOMINAL.alpha, 4), warn=lambda m: None)
    with pytest.raises(ValueError, match="'tau' needs 4"):
        plant.advance(1e-3, tau=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="'enc_bias' has 3 entries but the robot has 4 wheels"):
        BallbotPlant(NOMINAL, SensorParams(enc_bias=(0.1, 0.0, 0.0)), wheels=omni_wheel_layout(NOMINAL.alpha, 4))
    four = BallbotPlant(
        NOMINAL, SensorParams(enc_bias=(0.0, 0.0, 0.0, 0.2)), wheels=omni_wheel_layout(NOMINAL.alpha, 4)
    )
    assert four.output("enc[4]") == pytest.approx(0.2)


@pytest.mark.slow
def test_the_four_wheel_scenario_repeats_station_keeping_with_three_quarters_of_the_effort(scenario_result):
    from scenarios.outputs.results import evaluate

    three, _ = evaluate(scenario_result("station-smc-s2"))
    four, _ = evaluate(scenario_result("station-smc-s2-4wheels"))
    for name in ("final_error", "min_b3z", "max_tilt", "x_min", "y_min"):
        assert math.isclose(four[name], three[name], rel_tol=1e-9, abs_tol=1e-12), name
    assert four["effort"] == pytest.approx(0.75 * three["effort"], rel=1e-6)
