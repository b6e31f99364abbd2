"""Physics and mathematics of the plant library (issue: plant, must-show 1-5 and bad input)."""

import math

import numpy as np
import pytest
from conftest import HANGING, THESIS_551, random_rotation, ref_params
from reference_models import newton_euler_accelerations, planar_upright_eigenvalues, total_energy

from plant import (
    PARAMETER_SETS,
    BallbotModel,
    BallbotParams,
    BallbotPlant,
    InitialState,
    SensorParams,
    static_tilt_acceleration,
)
from plant.so3 import dexpinv_so3, exp_so3, hat, orthogonality_error, rot_from_theta, vee

NOMINAL = PARAMETER_SETS["table5-1-nominal"]


# --- SO(3) helpers ---------------------------------------------------------------------------
def test_hat_vee_exp_identities():
    rng = np.random.default_rng(1)
    for _ in range(20):
        a, b = rng.standard_normal(3), rng.standard_normal(3)
        np.testing.assert_allclose(hat(a) @ b, np.cross(a, b), atol=1e-15)  # (3-2)
        np.testing.assert_allclose(vee(hat(a)), a, atol=1e-15)  # (3-3)
        assert -0.5 * np.trace(hat(a) @ hat(b)) == pytest.approx(a @ b)  # (3-6), x2
        R = exp_so3(a)
        assert orthogonality_error(R) < 1e-14 and np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R @ hat(b) @ R.T, hat(R @ b), atol=1e-14)  # (3-13)


def test_dexpinv_inverts_the_derivative_of_exp():
    """d/dt exp(Theta(t)) exp(Theta)^T = hat(omega) when Theta' = dexpinv(Theta) omega."""
    rng = np.random.default_rng(2)
    for th in (1e-5, 0.3, 2.5):
        T = rng.standard_normal(3)
        T *= th / np.linalg.norm(T)
        w = rng.standard_normal(3)
        Td = dexpinv_so3(T, w)
        eps = 1e-6
        dR = (exp_so3(T + eps * Td) - exp_so3(T - eps * Td)) / (2 * eps)
        np.testing.assert_allclose(vee(dR @ exp_so3(T).T), w, atol=1e-8)


def test_initial_attitude_matches_errata():
    """R(0) = Rz Ry Rx for (30, 40, 110) deg gives b3(0) = (0.279, 0.694, 0.663), 48 deg tilt."""
    R = rot_from_theta(np.radians([30.0, 40.0, 110.0]))
    np.testing.assert_allclose(R[:, 2], [0.279, 0.694, 0.663], atol=5e-4)
    assert math.degrees(math.acos(R[2, 2])) == pytest.approx(48.4, abs=0.1)


# --- must-show 1: energy and the group structure ---------------------------------------------
@pytest.mark.parametrize("initial, T", [(THESIS_551, 0.3), (HANGING, 10.0)], ids=["fall-0.3s", "swing-10s"])
def test_energy_conserved_and_rotations_stay_rotations(initial, T):
    plant = BallbotPlant(initial=initial, warn=lambda m: None)
    E0 = plant.output("energy")
    worst = 0.0
    for _ in range(int(round(T / 1e-3))):
        plant.advance(1e-3)
        worst = max(worst, orthogonality_error(plant.R_b), orthogonality_error(plant.R_s))
    drift = abs(plant.output("energy") - E0) / abs(E0)
    assert drift < 1e-10, drift
    assert worst < 1e-12, worst
    if initial is THESIS_551:
        assert plant.output("b3[3]") < 0.25  # it really falls (horizontal at ~0.34 s)


def test_fall_passes_horizontal_near_0_34_s():
    """Errata: uncontrolled from the 5-5-1 state, the body passes horizontal at t = 0.34 s."""
    plant = BallbotPlant(initial=THESIS_551, warn=lambda m: None)
    while not plant.fallen:
        plant.advance(1e-3)
    assert plant.t == pytest.approx(0.34, abs=0.005)


def test_spin_of_the_sphere_about_z_is_decoupled():
    """Errata: omega_s,z is decoupled from the other states (tau = 0, no friction)."""
    plant = BallbotPlant(
        initial=InitialState(theta0=(0.3, -0.2, 0.4), omega_b0=(0.3, 0.1, -0.4), omega_s0=(0.2, 0.5, 1.3)),
        warn=lambda m: None,
    )
    for _ in range(300):
        plant.advance(1e-3)
    assert plant.omega_s[2] == pytest.approx(1.3, abs=1e-12)


# --- must-show 2: mass matrix and Lemma 1 ----------------------------------------------------
@pytest.mark.parametrize("name", list(PARAMETER_SETS))
def test_mass_matrix_spd_and_lemma1(name):
    p = PARAMETER_SETS[name]
    model = BallbotModel(p)
    c = p.l * p.m_b * p.r_s / (p.j_s + p.m_b * p.r_s**2 + p.m_s * p.r_s**2)  # (5-9)
    assert model.lemma1_c == pytest.approx(c, rel=1e-15)
    rng = np.random.default_rng(3)
    for _ in range(50):
        R = random_rotation(rng)
        M = model.mass_matrix(R)
        assert np.max(np.abs(M - M.T)) < 1e-12
        assert np.min(np.linalg.eigvalsh(M)) > 0
        M11, M12, M21, M22 = model.mass_blocks(R)
        np.testing.assert_allclose(M11, np.diag(np.diag(M11)), atol=0)  # M11 diagonal
        b = R[:, 2]
        lemma = np.array([[c * b[2] + 1, 0, 0], [0, c * b[2] + 1, 0], [-c * b[0], -c * b[1], 1]])
        np.testing.assert_allclose(np.eye(3) + M21 @ np.linalg.inv(M11), lemma, atol=1e-12)


# --- must-show 3: an independent formulation, and power = dE/dt ------------------------------
@pytest.mark.parametrize("name", list(PARAMETER_SETS))
def test_equations_of_motion_match_newton_euler(name):
    p = PARAMETER_SETS[name]
    model, prm = BallbotModel(p), ref_params(p)
    rng = np.random.default_rng(4)
    for _ in range(100):
        Rs, Rb = random_rotation(rng), random_rotation(rng)
        ws, wb = 3 * rng.standard_normal(3), 3 * rng.standard_normal(3)
        tau, dist = 5 * rng.standard_normal(3), 5 * rng.standard_normal(3)
        a_s, a_b = model.accelerations(Rb, ws, wb, tau, dist)
        r_s, r_b = newton_euler_accelerations(Rs, Rb, ws, wb, tau, dist, prm)
        scale = 1.0 + np.max(np.abs(np.concatenate((r_s, r_b))))
        assert np.max(np.abs(a_s - r_s)) / scale < 1e-12
        assert np.max(np.abs(a_b - r_b)) / scale < 1e-12
        assert model.energy(Rb, ws, wb) == pytest.approx(total_energy(Rb, ws, wb, prm), rel=1e-13)


def test_input_and_friction_power_equals_energy_rate():
    """dE/dt along the exact vector field = q_r^T (B tau - D) + tau_dist . omega_b."""
    p = NOMINAL.with_(
        D_c1=(0.1, 0.1, 0.1), D_c2=(0.1, 0.1, 0.1), D_v1=(0.2, 0.2, 0.2), D_v2=(1.0, 1.0, 2.0), coulomb_width=0.05
    )
    model = BallbotModel(p)
    rng = np.random.default_rng(5)
    for _ in range(30):
        Rb = random_rotation(rng)
        ws, wb = rng.standard_normal(3), rng.standard_normal(3)
        tau, dist = 3 * rng.standard_normal(3), 3 * rng.standard_normal(3)
        a_s, a_b = model.accelerations(Rb, ws, wb, tau, dist)
        E = lambda e: model.energy(exp_so3(e * wb) @ Rb, ws + e * a_s, wb + e * a_b)
        D = lambda h: (E(h) - E(-h)) / (2 * h)
        dE = (4 * D(5e-5) - D(1e-4)) / 3  # Richardson: O(h^4) truncation
        P = model.power(Rb, ws, wb, tau, dist)
        assert dE == pytest.approx(P, rel=1e-9, abs=1e-9)


def test_friction_dissipates_and_opposes_motion():
    p = NOMINAL.with_(D_v2=(1.0, 1.0, 2.0), D_v1=(0.2, 0.2, 0.2), D_c1=(0.1,) * 3, D_c2=(0.1,) * 3)
    model = BallbotModel(p)
    rng = np.random.default_rng(6)
    for _ in range(50):
        ws, wb = rng.standard_normal(3), rng.standard_normal(3)
        assert np.concatenate((ws, wb)) @ model.friction(ws, wb) >= 0.0


# --- must-show 4: linearisation about upright ------------------------------------------------
def test_upright_linearisation_eigenvalues_match_planar_formula():
    model = BallbotModel(NOMINAL)
    zero = np.zeros(3)

    def f(x):  # x = (exponential coordinates of R_b, omega_s, omega_b)
        a_s, a_b = model.accelerations(exp_so3(x[:3]), x[3:6], x[6:9], zero)
        return np.concatenate((x[6:9], a_s, a_b))  # d/dt Theta = omega_b to first order

    eps = 1e-6
    A = np.column_stack([(f(eps * e) - f(-eps * e)) / (2 * eps) for e in np.eye(9)])
    ev = np.linalg.eigvals(A)
    unstable = np.sort(ev.real[ev.real > 1e-6])
    expected = np.sort(
        np.concatenate([np.ravel(planar_upright_eigenvalues(ref_params(NOMINAL), axis)) for axis in ("x", "y")])
    )
    np.testing.assert_allclose(unstable, expected, rtol=1e-7)


# --- must-show 5: the static relation (5-70) -------------------------------------------------
def test_static_tilt_acceleration_is_thesis_number():
    assert round(static_tilt_acceleration(NOMINAL, math.pi / 4), 4) == 54.5510
    assert round(static_tilt_acceleration(PARAMETER_SETS["table7-1"], math.pi / 4), 3) == 54.568


@pytest.mark.parametrize("direction", [0.0, 1.0, 2.5])
def test_static_tilt_relation_from_the_model(direction):
    """Hold the body still at 45 deg with the torque that zeroes omega_b_dot: |omega_s_dot| = f(b3)."""
    model = BallbotModel(NOMINAL)
    tilt = math.pi / 4
    axis = np.array([math.cos(direction), math.sin(direction), 0.0])
    Rb = exp_so3(tilt * axis)
    z = np.zeros(3)
    f1, f2, g1, g2 = model.partition(Rb, z, z)
    tau = -np.linalg.solve(g2, f2)
    a_s = f1 + g1 @ tau
    assert np.linalg.norm(a_s) == pytest.approx(static_tilt_acceleration(NOMINAL, tilt), rel=1e-12)
    assert abs(a_s[2]) < 1e-12  # z-component is zero


def test_partition_reproduces_accelerations():
    model = BallbotModel(NOMINAL)
    rng = np.random.default_rng(7)
    Rb = random_rotation(rng)
    ws, wb, tau = rng.standard_normal(3), rng.standard_normal(3), rng.standard_normal(3)
    f1, f2, g1, g2 = model.partition(Rb, ws, wb)
    a_s, a_b = model.accelerations(Rb, ws, wb, tau)
    np.testing.assert_allclose(f1 + g1 @ tau, a_s, atol=1e-12)
    np.testing.assert_allclose(f2 + g2 @ tau, a_b, atol=1e-12)


def test_general_wheel_geometry_four_wheels():
    """Any wheel layout enters through W = [r_j x u_j]: B = (r_s/r_w) [I; -I] R_b W (4-48)."""
    s = math.sin(math.pi / 4)
    r_hat = np.array([[s, 0, s], [0, s, s], [-s, 0, s], [0, -s, s]])
    u_hat = np.array([[0, 1, 0], [-1, 0, 0], [0, -1, 0], [1, 0, 0]], dtype=float)
    model = BallbotModel(NOMINAL, r_hat, u_hat)
    Rb = random_rotation(np.random.default_rng(8))
    B = model.input_matrix(Rb)
    assert B.shape == (6, 4)
    for j in range(4):
        col = (NOMINAL.r_s / NOMINAL.r_w) * Rb @ np.cross(r_hat[j], u_hat[j])
        np.testing.assert_allclose(B[:3, j], col, atol=1e-15)
        np.testing.assert_allclose(B[3:, j], -col, atol=1e-15)
    with pytest.raises(ValueError, match="unit vectors"):
        BallbotModel(NOMINAL, 2 * r_hat, u_hat)


# --- sensors ---------------------------------------------------------------------------------
def test_noiseless_sensors_follow_section_6_1():
    plant = BallbotPlant(initial=THESIS_551, warn=lambda m: None)
    for _ in range(50):
        plant.advance(1e-3, tau=(0.5, -0.2, 0.3))
    Rb = plant.R_b
    gyro = [plant.output(f"gyro[{i}]") for i in (1, 2, 3)]
    acc = [plant.output(f"acc[{i}]") for i in (1, 2, 3)]
    mag = [plant.output(f"mag[{i}]") for i in (1, 2, 3)]
    m = np.array(SensorParams().mag_field) / np.linalg.norm(SensorParams().mag_field)
    np.testing.assert_allclose(gyro, Rb.T @ plant.omega_b, atol=1e-15)  # (6-3)
    np.testing.assert_allclose(acc, Rb.T @ [0, 0, 1], atol=1e-15)  # (6-5)
    np.testing.assert_allclose(mag, Rb.T @ m, atol=1e-15)  # (6-6)


def test_encoders_measure_wheel_angle_relative_to_body():
    """Spinning the whole robot rigidly about z (omega_s = omega_b) turns no wheel (errata)."""
    plant = BallbotPlant(initial=InitialState(omega_b0=(0, 0, 1.0), omega_s0=(0, 0, 1.0)), warn=lambda m: None)
    for _ in range(100):
        plant.advance(1e-3)
    assert max(abs(plant.output(f"enc[{i}]")) for i in (1, 2, 3)) < 1e-14
    # and rolling the ball under a still body turns them at (r_s/r_w) W^T R_b^T omega_s
    plant = BallbotPlant(initial=InitialState(omega_s0=(0.5, 0.0, 0.0)), warn=lambda m: None)
    plant.advance(1e-3)
    expected = (NOMINAL.r_s / NOMINAL.r_w) * plant.model.W.T @ np.array([0.5, 0, 0]) * 1e-3
    np.testing.assert_allclose([plant.output(f"enc[{i}]") for i in (1, 2, 3)], expected, rtol=1e-6)


def test_noise_is_seeded_and_has_the_set_level():
    s = SensorParams(gyro_noise=0.01, acc_noise=0.02, enc_noise=0.001, seed=42)
    a, b = (BallbotPlant(sensors=s, warn=lambda m: None) for _ in range(2))
    samples = []
    for _ in range(2000):
        a.advance(1e-3)
        b.advance(1e-3)
        assert a.output("gyro[1]") == b.output("gyro[1]")
        samples.append([a.output("gyro[1]"), a.output("enc[2]")])
    std = np.std(samples, axis=0)
    assert std[0] == pytest.approx(0.01, rel=0.1) and std[1] == pytest.approx(0.001, rel=0.1)


def test_bias_and_quantisation():
    s = SensorParams(gyro_bias=(0.1, 0.0, -0.2), enc_quantum=2 * math.pi / 2048)
    plant = BallbotPlant(initial=InitialState(omega_s0=(0.3, 0.1, 0.0)), sensors=s, warn=lambda m: None)
    for _ in range(20):
        plant.advance(1e-3)
    assert plant.output("gyro[1]") == pytest.approx(0.1 + (plant.R_b.T @ plant.omega_b)[0], abs=1e-15)
    e = plant.output("enc[1]") / s.enc_quantum
    assert e == pytest.approx(round(e), abs=1e-9)


# --- actuator realism ------------------------------------------------------------------------
def test_torque_limit_saturates_with_one_warning():
    warnings = []
    plant = BallbotPlant(params=NOMINAL.with_(tau_max=2.0), warn=warnings.append)
    ref = BallbotPlant(warn=lambda m: None)
    for _ in range(5):
        plant.advance(1e-3, tau=(5.0, -3.0, 1.0))
        ref.advance(1e-3, tau=(2.0, -2.0, 1.0))
    np.testing.assert_array_equal(plant.x, ref.x)
    assert len(warnings) == 1 and "tau_max" in warnings[0]


def test_ripple_frequency_follows_wheel_speed():
    """The ripple torque on wheel j is A sin(n phi_j), so the body shakes at n |phi_j'| / 2 pi.

    Hanging body, ball spinning about the vertical: all wheels turn at one speed relative to the
    body; the body's angular acceleration about z (minus that of the same plant without ripple)
    must peak at n times the measured wheel speed over 2 pi.
    """
    p = NOMINAL.with_(ripple_amplitude=0.05, ripple_switches=10.0)
    initial = InitialState(theta0=(math.pi, 0, 0), omega_s0=(0.0, 0.0, 3.0))
    plant, quiet = BallbotPlant(params=p, initial=initial), BallbotPlant(initial=initial)
    h, n, wb = 5e-4, 8000, []
    for _ in range(n):
        plant.advance(h)
        quiet.advance(h)
        wb.append(plant.omega_b[2] - quiet.omega_b[2])
    wheel_rate = np.abs(plant.phi) / (n * h)
    assert np.ptp(wheel_rate) < 1e-9  # one speed for all wheels
    acc = np.diff(wb) / h
    freqs = np.fft.rfftfreq(len(acc), h)
    peak = freqs[np.argmax(np.abs(np.fft.rfft(acc * np.hanning(len(acc))))[1:]) + 1]
    assert peak == pytest.approx(10.0 * wheel_rate[0] / (2 * math.pi), abs=0.25)  # 1/(n h) bins


# --- bad input -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "change, name",
    [
        (dict(m_b=0.0), "m_b"),
        (dict(m_s=-1.0), "m_s"),
        (dict(r_s=0.0), "r_s"),
        (dict(r_w=-0.05), "r_w"),
        (dict(j_b=(1.0, 1.0, 2.5)), "j_b"),
        (dict(l=float("nan")), "l"),
        (dict(j_s=float("inf")), "j_s"),
        (dict(D_v2=(0.0, -1.0, 0.0)), "D_v2"),
        (dict(alpha=0.0), "alpha"),
        (dict(coulomb_width=0.0), "coulomb_width"),
    ],
)
def test_non_physical_parameters_are_named(change, name):
    with pytest.raises(ValueError, match=f"'{name}'"):
        BallbotModel(BallbotParams(**change))


def test_bad_step_and_inputs_are_named_and_leave_the_state():
    with pytest.raises(ValueError, match="'h_int'"):
        BallbotPlant(h_int=0.0)
    plant = BallbotPlant(initial=THESIS_551)
    x = plant.x.copy()
    with pytest.raises(ValueError, match="'tau'"):
        plant.advance(1e-3, tau=(0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="'tau_dist'"):
        plant.advance(1e-3, tau_dist=(float("inf"), 0.0, 0.0))
    np.testing.assert_array_equal(plant.x, x)
    assert np.all(np.isfinite(plant.y))


def test_fallen_warns_once():
    warnings = []
    plant = BallbotPlant(initial=THESIS_551, warn=warnings.append)
    for _ in range(600):
        plant.advance(1e-3)
    assert plant.fallen and len(warnings) == 1 and "below horizontal" in warnings[0]


def test_fixed_ball_is_the_3d_pendulum_of_6_31():
    """With the ball held, the body obeys (6-31) in the body frame with J about the pivot."""
    rng = np.random.default_rng(20)
    model = BallbotModel(NOMINAL, fixed_ball=True)
    p = NOMINAL
    J = np.diag(p.j_b) + p.m_b * p.l**2 * np.diag([1.0, 1.0, 0.0])
    pb = np.array([0.0, 0.0, p.l])
    for _ in range(20):
        R, w, tau = random_rotation(rng), rng.standard_normal(3), rng.standard_normal(3)
        wb = R.T @ w
        wdot_b = np.linalg.solve(
            J, np.cross(J @ wb, wb) - p.m_b * p.g * np.cross(pb, R.T @ [0, 0, 1]) + R.T @ tau
        )  # (6-31)
        np.testing.assert_allclose(model.pendulum_acceleration(R, w, tau), R @ wdot_b, atol=1e-12)
    pend = BallbotPlant(
        initial=InitialState(theta0=(-0.7, 1.05, -1.9), omega_b0=(0.2, 0.1, 0.05)), fixed_ball=True, warn=lambda m: None
    )
    E0 = pend.output("energy")
    for _ in range(3000):
        pend.advance(1e-3)
    assert abs(pend.output("energy") - E0) < 1e-9 * abs(E0)
    assert np.all(pend.omega_s == 0.0) and np.all(pend.state()["p"] == 0.0)


def test_the_noise_disturbance_is_white_per_period_with_the_given_deviation_and_reproducible():
    """DisturbanceSchedule "noise": A z_k held over each period T (z_k standard normal): per-axis
    standard deviation A, no correlation between periods, the same draws for the same seed at any
    sampling of a period, zero before the start; bad parameters named."""
    from plant.disturbance import DisturbanceSchedule

    A = (0.1, 0.2, 0.0)
    d = DisturbanceSchedule("noise", start=0.5, amplitude=A, period=0.002, seed=3).validate()
    v = np.array([d.value(0.5 + 0.002 * k) for k in range(20000)])
    assert np.allclose(v.std(axis=0), A, rtol=0.02) and np.all(np.abs(v.mean(axis=0)) <= 0.03 * np.array(A))
    assert abs(np.corrcoef(v[:-1, 0], v[1:, 0])[0, 1]) < 0.03 and abs(np.corrcoef(v[:, 0], v[:, 1])[0, 1]) < 0.03
    assert d.value(0.5 + 0.002 * 7 + 0.0015) == d.value(0.5 + 0.002 * 7)  # held over the period
    assert d.value(0.4999) == (0.0, 0.0, 0.0)
    other = DisturbanceSchedule("noise", start=0.5, amplitude=A, period=0.002, seed=4)
    assert other.value(0.6) != d.value(0.6) and DisturbanceSchedule(**vars(d)).value(0.6) == d.value(0.6)
    for bad, name in (
        ({"amplitude": (-0.1, 0.0, 0.0)}, "'amplitude'"),
        ({"period": 0.0}, "'period'"),
        ({"seed": -1}, "'seed'"),
    ):
        with pytest.raises(ValueError, match=name):
            DisturbanceSchedule("noise", **bad).validate()
