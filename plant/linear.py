r"""The plant linearised about upright (chapter 7): the controller's and the observer's linear
models, and their zero-order-hold discretisation.

Controller state (7-12): :math:`x_c = [v_k(2), \omega_b(3), p_k(2), \theta(3)]`, input
:math:`u = \tau`; observer state (7-17): :math:`x_o = [v_k(2), \omega_{s,z}, \omega_b(3),
\theta(3), \varphi(3)]`, measurements :math:`y = [\text{gyro}(3), \theta(3), \varphi(3)]`.
With :math:`R_b = R_z(\theta_3)R_y(\theta_2)R_x(\theta_1) \approx I + \tilde\theta` and
:math:`\dot\theta \approx \omega_b` about upright, the linear model follows from the plant
library's blocks at :math:`R_b = I`:

.. math::
    \bar M_0 [\dot\omega_s; \dot\omega_b] = B_0\tau - [0; G_\theta\theta], \quad
    G_\theta = -m_b g l\,\mathrm{diag}(1, 1, 0), \quad
    v_k = \tilde r\omega_s, \quad \dot\varphi = C(\omega_s - \omega_b)

(the encoder relation of the errata: the thesis' (7-16) drops the body rate). The LQR design
on :math:`x_c` is :mod:`controller.linear`'s, the Kalman design on :math:`x_o`
:mod:`observer.kalman`'s.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .model import OMEGA_B_DOT, OMEGA_S_DOT, BallbotModel
from .params import BallbotParams
from .signals import Layout, Signal

__all__ = [
    "CONTROLLER_LINEAR_STATE",
    "OBSERVER_LINEAR_STATE",
    "OBSERVER_MEASUREMENTS",
    "linear_models",
    "zoh",
    "sphere_rate_map",
    "check_weights",
]

#: x_c of (7-12)
CONTROLLER_LINEAR_STATE = Layout(
    Signal("v", (2,), "m/s", "ball velocity, inertial"),
    Signal("omega_b", (3,), "rad/s", "body angular velocity, inertial"),
    Signal("p", (2,), "m", "ball position, inertial"),
    Signal("theta", (3,), "rad", "attitude angles of R_z R_y R_x"),
)
#: x_o of (7-17)
OBSERVER_LINEAR_STATE = Layout(
    Signal("v", (2,), "m/s", "ball velocity, inertial"),
    Signal("omega_sz", (), "rad/s", "sphere spin about the vertical"),
    Signal("omega_b", (3,), "rad/s", "body angular velocity, inertial"),
    Signal("theta", (3,), "rad", "attitude angles of R_z R_y R_x"),
    Signal("phi", (3,), "rad", "wheel angles relative to the body"),
)
#: y of (7-17)
OBSERVER_MEASUREMENTS = Layout(
    Signal("gyro", (3,), "rad/s", "gyroscope"),
    Signal("theta", (3,), "rad", "attitude angles from acc/mag"),
    Signal("enc", (3,), "rad", "encoders"),
)


def linear_models(
    params: BallbotParams = BallbotParams(),
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Continuous-time linear models about upright (module docstring).

    Returns
    -------
    A_c, B_c : (10, 10), (10, 3) ndarray
        Controller model on :data:`CONTROLLER_LINEAR_STATE`.
    A_o, B_o, C_o : (12, 12), (12, 3), (9, 12) ndarray
        Observer model on :data:`OBSERVER_LINEAR_STATE`, measurements
        :data:`OBSERVER_MEASUREMENTS`.
    """
    model = BallbotModel(params)  # the three omni-wheels of params.alpha
    p = params
    M = model.mass_matrix(np.eye(3))
    B0 = model.input_matrix(np.eye(3))
    Minv = np.linalg.inv(M)
    # accelerations as linear functions of theta and tau: [ws_dot; wb_dot] = Ftheta theta + Ftau tau
    G = np.zeros((6, 3))
    G[3:, :] = -(-p.m_b * p.g * p.l * np.diag([1.0, 1.0, 0.0]))  # -G2 = m_b g l diag(1,1,0) theta
    Ft, Fu = Minv @ G, Minv @ B0
    ws, wb = OMEGA_S_DOT, OMEGA_B_DOT
    rt = model.ball_velocity_map  # v_k = r~ omega_s (x, y rows)
    S = sphere_rate_map(p.r_s)  # omega_s(v, omega_sz) (7-15)
    c = CONTROLLER_LINEAR_STATE.slice
    A_c = np.zeros((10, 10))
    B_c = np.zeros((10, 3))
    A_c[c("v"), c("theta")], B_c[c("v")] = rt @ Ft[ws], rt @ Fu[ws]
    A_c[c("omega_b"), c("theta")], B_c[c("omega_b")] = Ft[wb], Fu[wb]
    A_c[c("p"), c("v")] = np.eye(2)
    A_c[c("theta"), c("omega_b")] = np.eye(3)
    o, y = OBSERVER_LINEAR_STATE.slice, OBSERVER_MEASUREMENTS.slice
    A_o = np.zeros((12, 12))
    B_o = np.zeros((12, 3))
    A_o[o("v"), o("theta")], B_o[o("v")] = rt @ Ft[ws], rt @ Fu[ws]
    A_o[o("omega_sz"), o("theta")], B_o[o("omega_sz")] = Ft[2], Fu[2]
    A_o[o("omega_b"), o("theta")], B_o[o("omega_b")] = Ft[wb], Fu[wb]
    A_o[o("theta"), o("omega_b")] = np.eye(3)
    Cenc = model.encoder_map
    A_o[o("phi"), np.r_[o("v"), o("omega_sz")]] = Cenc @ S  # C omega_s(v, omega_sz)
    A_o[o("phi"), o("omega_b")] = -Cenc  # - C omega_b (errata)
    C_o = np.zeros((9, 12))
    C_o[y("gyro"), o("omega_b")] = np.eye(3)  # gyro = omega_b at upright
    C_o[y("theta"), o("theta")] = np.eye(3)  # theta from R_y
    C_o[y("enc"), o("phi")] = np.eye(3)  # encoders
    return A_c, B_c, A_o, B_o, C_o


def sphere_rate_map(r_s) -> np.ndarray:
    r"""(3, 3) matrix of (7-15): :math:`\omega_s = [-v_y/r_s,\ v_x/r_s,\ \omega_{s,z}]` from
    :math:`[v_x, v_y, \omega_{s,z}]` (rolling without slip inverts :math:`v_k = \tilde r\omega_s`)."""
    return np.array([[0.0, -1.0 / r_s, 0.0], [1.0 / r_s, 0.0, 0.0], [0.0, 0.0, 1.0]])


def zoh(A, B, h) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation (MATLAB's c2d) through the matrix exponential: ``(A_d, B_d)``."""
    n, m = B.shape
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * h)
    return E[:n, :n], E[:n, n:]


def check_weights(q_name, Q, r_name, R) -> list[np.ndarray]:
    """Validate a (positive semidefinite, positive definite) weight pair of an LQ design (LQR or
    Kalman); errors name the matrix. Returns the pair as float arrays."""
    out = []
    for name, M, strict in ((q_name, Q, False), (r_name, R, True)):
        M = np.asarray(M, dtype=float)
        if M.ndim != 2 or M.shape[0] != M.shape[1] or not np.all(np.isfinite(M)):
            raise ValueError(f"matrix '{name}' must be a finite square matrix")
        if not np.allclose(M, M.T, atol=1e-12 * max(1.0, np.abs(M).max())):
            raise ValueError(f"matrix '{name}' must be symmetric")
        low = np.linalg.eigvalsh(M).min()
        if (strict and low <= 0) or (not strict and low < -1e-12):
            kind = "positive definite" if strict else "positive semidefinite"
            raise ValueError(f"matrix '{name}' must be {kind} (smallest eigenvalue {low:.3g})")
        out.append(M)
    return out
