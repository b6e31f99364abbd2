"""The signal layouts (plant.signals) against the arrays the C core writes and reads.

Each layout is declared once in Python in the C core's order; if a block were declared at the
wrong offset or with the wrong size, the named views below would disagree with the physics they
stand for."""

import numpy as np
import pytest

from controller.geometric import KERNEL_INPUTS, AttitudeGains, GeometricController, controller_outputs
from observer.geometric import OBSERVER_DIAGNOSTICS, GeometricObserver
from plant import PARAMETER_SETS, BallbotPlant, InitialState, omni_wheel_layout
from plant.signals import Layout, Signal
from plant.so3 import rotation_angle, s2_errors
from plant.system import CONTROLLER_STATE, STATE_SIGNALS, plant_outputs

NOMINAL = PARAMETER_SETS["table5-1-nominal"]
START = InitialState(theta0=(0.4, -0.3, 1.2), omega_b0=(0.2, -0.1, 0.3), omega_s0=(0.5, 0.2, -0.1))


def test_layout_names_slices_and_fmu_variables():
    lay = Layout(Signal("R", (3, 3), "1", "rotation"), Signal("w", (3,), "rad/s", "rate"), Signal("e", (), "J", "e"))
    assert lay.size == 13 and lay.slice("w") == slice(9, 12) and lay.index("R[2,3]") == 5 and lay.index("e") == 12
    assert [n for n, _, _ in lay.scalars()][:2] == ["R[1,1]", "R[1,2]"] and lay.scalars()[9][1] == "rad/s"
    flat = np.arange(13.0)
    v = lay.split(flat)
    assert v["R"][1, 2] == 5.0 and v["w"].tolist() == [9.0, 10.0, 11.0] and float(v["e"]) == 12.0
    v["w"][0] = -1.0  # views: writing through a block writes the array
    assert flat[9] == -1.0
    np.testing.assert_array_equal(lay.pack(w=(1, 2, 3))[9:12], [1, 2, 3])
    with pytest.raises(ValueError, match="declared twice"):
        Layout(Signal("a", (2,), "m", ""), Signal("a", (2,), "m", ""))
    with pytest.raises(ValueError, match="13 values"):
        lay.split(np.zeros(12))


@pytest.mark.parametrize("n", [3, 4])
def test_plant_output_layout_matches_what_the_c_core_writes(n):
    plant = BallbotPlant(NOMINAL, initial=START, wheels=omni_wheel_layout(NOMINAL.alpha, n), warn=lambda m: None)
    for _ in range(20):
        plant.advance(1e-3, tau=np.linspace(0.3, -0.2, n))
    y, s = plant.output_layout.split(plant.y), plant.state()
    assert plant.output_layout.size == plant_outputs(n).size == 41 + n
    np.testing.assert_array_equal(y["R_b"], s["R_b"])
    np.testing.assert_array_equal(y["R_s"], s["R_s"])
    np.testing.assert_array_equal(y["omega_b"], s["omega_b"])
    np.testing.assert_array_equal(y["omega_s"], s["omega_s"])
    np.testing.assert_array_equal(y["p"], s["p"])
    np.testing.assert_array_equal(y["b3"], s["R_b"][:, 2])
    np.testing.assert_array_equal(y["v"], plant.model.ball_velocity(s["omega_s"]))
    np.testing.assert_allclose(y["gyro"], s["R_b"].T @ s["omega_b"], atol=1e-15)  # (6-3)
    np.testing.assert_allclose(y["acc"], s["R_b"][2], atol=1e-15)  # R_b^T e3 (6-5)
    np.testing.assert_array_equal(y["enc"], s["phi"])  # noise-free, continuous encoders
    assert float(y["energy"]) == plant.model.energy(s["R_b"], s["omega_s"], s["omega_b"])
    assert STATE_SIGNALS.names == ("R_b", "omega_b", "omega_s", "p", "v", "b3")


def test_controller_layouts_match_the_c_kernel():
    assert KERNEL_INPUTS.size == 26  # BB_GC_IN of geometric_control.h
    plant = BallbotPlant(NOMINAL, initial=START, warn=lambda m: None)
    ctrl = GeometricController(AttitudeGains(law="computed-torque", manifold="S2"))
    x = CONTROLLER_STATE.split(
        np.concatenate([plant.output_layout.split(plant.y)[k].ravel() for k in CONTROLLER_STATE.names])
    )
    tau = ctrl.update(**x)
    y = controller_outputs(3).split(ctrl.y)
    phi, e = s2_errors(x["R_b"][:, 2], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(y["tau"], tau)
    np.testing.assert_array_equal(y["b_d"], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(y["e_att"], e)
    np.testing.assert_array_equal(y["e_omega"], x["omega_b"])  # omega_d = 0
    assert float(y["V1"]) == phi and float(y["V2"]) == pytest.approx(20.0 * phi + 0.5 * x["omega_b"] @ x["omega_b"])


def test_observer_diagnostics_layout_matches_the_c_kernel():
    obs = GeometricObserver()
    R = np.eye(3)
    obs.update(gyro=[0.1, 0.0, 0.0], acc=R.T @ [0, 0, 1], mag=[0.39, 0.0, -0.92], enc=[0.0, 0.0, 0.0], h=1e-3)
    d = OBSERVER_DIAGNOSTICS.split(obs.diag)
    assert float(d["att_angle"]) == pytest.approx(rotation_angle(obs.R_y.T @ obs.R_hat), abs=1e-12)
    np.testing.assert_allclose(d["e_omega_b"], -(obs.R_y @ [0.1, 0.0, 0.0]), atol=1e-15)  # zero estimate before
    assert STATE_SIGNALS.split(obs.state_outputs())["omega_b"][0] == pytest.approx(0.1 * obs.gains.L1[0] * 1e-3)
