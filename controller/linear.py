r"""The linear pipeline of chapter 7: linearisation about upright, ZOH at 200 Hz, discrete LQR,
steady-state Kalman filter, Euler angles from the measured attitude.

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

(the encoder relation of the errata: the thesis' (7-16) drops the body rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from plant import BallbotModel, BallbotParams
from plant.params import _f, _positive

__all__ = [
    "linear_models",
    "zoh",
    "dlqr",
    "kalman_gain",
    "euler_from_rotation",
    "LinearDesign",
    "LqrWeights",
    "LqrOutput",
    "KalmanNoise",
    "dare_residual",
    "LqrController",
]


def euler_from_rotation(R):
    r"""Angles of :math:`R = R_z(\theta_3)R_y(\theta_2)R_x(\theta_1)` with atan2 (errata to 7-2-3).

    .. math:: \theta_1 = \operatorname{atan2}(R_{32}, R_{33}), \quad
              \theta_2 = \operatorname{atan2}(-R_{31}, \sqrt{R_{32}^2 + R_{33}^2}), \quad
              \theta_3 = \operatorname{atan2}(R_{21}, R_{11})
    """
    return np.array(
        [math.atan2(R[2][1], R[2][2]), math.atan2(-R[2][0], math.hypot(R[2][1], R[2][2])), math.atan2(R[1][0], R[0][0])]
    )


def linear_models(params: BallbotParams = BallbotParams()):
    """Continuous-time ``(A_c, B_c, A_o, B_o, C_o)`` about upright (module docstring)."""
    model = BallbotModel(params)
    p = params
    M = model.mass_matrix(np.eye(3))
    B0 = model.input_matrix(np.eye(3))
    Minv = np.linalg.inv(M)
    # accelerations as linear functions of theta and tau: [ws_dot; wb_dot] = Ftheta theta + Ftau tau
    G = np.zeros((6, 3))
    G[3:, :] = -(-p.m_b * p.g * p.l * np.diag([1.0, 1.0, 0.0]))  # -G2 = m_b g l diag(1,1,0) theta
    Ft, Fu = Minv @ G, Minv @ B0
    rt = np.array([[0.0, p.r_s, 0.0], [-p.r_s, 0.0, 0.0]])  # v_k = r~ omega_s (x, y rows)
    S = np.array([[0.0, -1.0 / p.r_s, 0.0], [1.0 / p.r_s, 0.0, 0.0], [0.0, 0.0, 1.0]])  # (7-15)
    # controller model, x_c = [v(2), wb(3), p(2), theta(3)]
    A_c = np.zeros((10, 10))
    B_c = np.zeros((10, 3))
    A_c[0:2, 7:10], B_c[0:2] = rt @ Ft[:3], rt @ Fu[:3]
    A_c[2:5, 7:10], B_c[2:5] = Ft[3:], Fu[3:]
    A_c[5:7, 0:2] = np.eye(2)
    A_c[7:10, 2:5] = np.eye(3)
    # observer model, x_o = [v(2), wsz, wb(3), theta(3), phi(3)]
    A_o = np.zeros((12, 12))
    B_o = np.zeros((12, 3))
    A_o[0:2, 6:9], B_o[0:2] = rt @ Ft[:3], rt @ Fu[:3]
    A_o[2, 6:9], B_o[2] = Ft[2], Fu[2]
    A_o[3:6, 6:9], B_o[3:6] = Ft[3:], Fu[3:]
    A_o[6:9, 3:6] = np.eye(3)
    Cenc = (p.r_s / p.r_w) * model.W.T
    A_o[9:12, 0:3] = Cenc @ S  # C omega_s(v, wsz)
    A_o[9:12, 3:6] = -Cenc  # - C omega_b (errata)
    C_o = np.zeros((9, 12))
    C_o[0:3, 3:6] = np.eye(3)  # gyro = omega_b at upright
    C_o[3:6, 6:9] = np.eye(3)  # theta from R_y
    C_o[6:9, 9:12] = np.eye(3)  # encoders
    return A_c, B_c, A_o, B_o, C_o


def zoh(A, B, h):
    """Zero-order-hold discretisation (MATLAB's c2d) through the matrix exponential."""
    n, m = B.shape
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * h)
    return E[:n, :n], E[:n, n:]


def _weights(q_name, Q, r_name, R):
    """Validate a (positive semidefinite, positive definite) weight pair; errors name the matrix."""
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


def dlqr(A, B, Q, R):
    r"""Discrete LQR (MATLAB's dlqr): :math:`K = (R + B^TPB)^{-1}B^TPA` with P from the DARE."""
    Q, R = _weights("Q", Q, "R", R)
    try:
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise ValueError(f"the LQR design (A, B, Q, R) is not stabilisable/detectable: {e}") from None
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    if np.max(np.abs(np.linalg.eigvals(A - B @ K))) >= 1.0:
        raise ValueError("the LQR design does not stabilise (A, B): closed-loop eigenvalue outside the unit circle")
    return K, P


def kalman_gain(A, C, Qw, Rv):
    r"""Steady-state Kalman filter: P of (7-27), predictor gain L of (7-28), filter gain M.

    .. math:: P = APA^T + Q - APC^T(CPC^T + R)^{-1}CPA^T, \quad L = APC^T(CPC^T + R)^{-1},
              \quad M = PC^T(CPC^T + R)^{-1}
    """
    Qw, Rv = _weights("Q_kalman", Qw, "R_kalman", Rv)
    try:
        P = scipy.linalg.solve_discrete_are(A.T, C.T, Qw, Rv)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise ValueError(f"the Kalman design (A, C, Q_kalman, R_kalman) has no stabilising solution: {e}") from None
    S = C @ P @ C.T + Rv
    M = np.linalg.solve(S, C @ P).T
    return P, A @ M, M


def dare_residual(A, C, Qw, Rv, P):
    """Relative residual of (7-27) for P (0 for the exact solution)."""
    APC = A @ P @ C.T
    res = A @ P @ A.T + Qw - APC @ np.linalg.solve(C @ P @ C.T + Rv, APC.T) - P
    return float(np.max(np.abs(res)) / max(1.0, np.max(np.abs(P))))


def _squares_representable(obj, names, what):
    """``ValueError`` naming the first field whose square (a weight or a variance) is zero or
    overflows in floating point, which the Riccati solvers would turn into a division by zero."""
    for n in names:
        v = float(getattr(obj, n))
        if not 1e-150 < v < 1e150:
            raise ValueError(
                f"parameter '{n}' = {v!r}: the {what.format(n)} is not a representable positive "
                "number (keep it within 1e-150..1e150)"
            )


@dataclass(frozen=True)
class LqrWeights:
    """Bryson's rule: Q = diag(1/x_max^2), R = diag(1/tau_max^2) (docs/linear.md says why)."""

    v_max: float = _f(0.5, "m/s", "acceptable ball speed")
    omega_max: float = _f(1.0, "rad/s", "acceptable body rate")
    p_max: float = _f(0.5, "m", "acceptable position error")
    theta_max: float = _f(0.087, "rad", "acceptable tilt (5 deg)")
    heading_max: float = _f(1.0, "rad", "acceptable heading error")
    tau_rms: float = _f(2.0, "N.m", "acceptable motor torque")

    def validate(self):
        names = ("v_max", "omega_max", "p_max", "theta_max", "heading_max", "tau_rms")
        _positive(self, *names)
        _squares_representable(self, names, "1/{}^2 of Bryson's rule")
        return self

    def matrices(self):
        self.validate()
        q = (
            [1 / self.v_max**2] * 2
            + [1 / self.omega_max**2] * 3
            + [1 / self.p_max**2] * 2
            + [1 / self.theta_max**2] * 2
            + [1 / self.heading_max**2]
        )
        return np.diag(q), np.eye(3) / self.tau_rms**2


@dataclass(frozen=True)
class LqrOutput:
    """What the discrete LQR does with its torque: the limit it clips at, and the samples of
    computation delay before it is applied (0, or 1 as on the robot, section 7-3)."""

    tau_sat: float = _f(100.0, "N.m", "torque limit of the output (warned when hit)")
    delay: int = _f(0, "1", "samples of computation delay: 0, or 1 as on the robot")

    def validate(self):
        _positive(self, "tau_sat")
        if self.delay not in (0, 1):
            raise ValueError(f"parameter 'delay' must be 0 or 1 sample, got {self.delay!r}")
        return self


@dataclass(frozen=True)
class KalmanNoise:
    """Noise model of the Kalman filter: sensor variances from the data sheets (as the plant's
    noisy scenarios), process noise as an acceleration disturbance (docs/linear.md)."""

    gyro_std: float = _f(0.005, "rad/s", "gyroscope noise")
    theta_std: float = _f(0.01, "rad", "attitude angles from acc/mag")
    enc_std: float = _f(0.0009, "rad", "encoder: quantum / sqrt(12) for 2048 counts/rev")
    accel_std: float = _f(2.0, "rad/s2", "process noise: unmodelled angular acceleration")

    def validate(self):
        names = ("gyro_std", "theta_std", "enc_std", "accel_std")
        _positive(self, *names)
        _squares_representable(self, names, "variance {}^2")
        return self

    def matrices(self, r_s, h):
        self.validate()
        Rv = np.diag([self.gyro_std**2] * 3 + [self.theta_std**2] * 3 + [self.enc_std**2] * 3)
        G = np.zeros((12, 6))
        G[0:2, 0:2] = np.eye(2) * h * r_s  # the sphere's angular-acceleration disturbance, on v (m/s)
        G[2, 2] = h
        G[3:6, 3:6] = np.eye(3) * h  # body angular-acceleration disturbance
        Qw = (self.accel_std**2) * (G @ G.T) + 1e-12 * np.eye(12)
        return Qw, Rv


class LinearDesign:
    """The discrete designs at period h from one parameter set: ZOH models, K, L, M."""

    def __init__(self, params=BallbotParams(), h=0.005, weights=LqrWeights(), noise=KalmanNoise()):
        if not h > 0:
            raise ValueError(f"parameter 'period' must be > 0, got {h!r}")
        self.params, self.h = params.validate(), float(h)
        self.A_c, self.B_c, self.A_o, self.B_o, self.C_o = linear_models(params)
        self.Ad_c, self.Bd_c = zoh(self.A_c, self.B_c, h)
        self.Ad_o, self.Bd_o = zoh(self.A_o, self.B_o, h)
        Q, R = weights.matrices()
        self.K, self.P_lqr = dlqr(self.Ad_c, self.Bd_c, Q, R)
        self.Qw, self.Rv = noise.matrices(params.r_s, h)
        self.P, self.L, self.M = kalman_gain(self.Ad_o, self.C_o, self.Qw, self.Rv)


class LqrController:
    r"""Sampled discrete LQR (7-14): :math:`u = -K x_c`, :math:`x_c = [v - v_{ref}, \omega_b,
    p - p_{ref}, \theta]` with θ from the attitude input (atan2 forms). ``delay = 1`` outputs the
    torque of the previous sample (the robot's computation delay, section 7-3)."""

    def __init__(self, design: LinearDesign, output: LqrOutput = LqrOutput(), warn=None):
        output.validate()
        self.design, self.tau_sat, self.delay = design, float(output.tau_sat), int(output.delay)
        self._warn = warn or (lambda m: None)
        self.saturated, self.warned = False, False
        self.x_c = np.zeros(10)
        self._previous = np.zeros(3)  # the torque computed at the last sample (delay = 1)

    def update(self, R_b, omega_b, omega_s, p, v, p_ref=(0.0, 0.0), v_ref=(0.0, 0.0)):
        for name, value in (("R_b", R_b), ("omega_b", omega_b), ("p", p), ("v", v), ("p_ref", p_ref), ("v_ref", v_ref)):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"input '{name}' of the LQR is not finite: {np.asarray(value).tolist()}")
        x = self.x_c
        x[0:2] = np.subtract(v, v_ref)
        x[2:5] = omega_b
        x[5:7] = np.subtract(p, p_ref)
        x[7:10] = euler_from_rotation(np.reshape(R_b, (3, 3)))
        tau = -self.design.K @ x
        self.saturated = bool(np.any(np.abs(tau) > self.tau_sat))
        if self.saturated:
            if not self.warned:
                self.warned = True
                self._warn(
                    f"LQR torque {np.round(tau, 2).tolist()} N.m clipped at tau_sat = {self.tau_sat} N.m (warned once)"
                )
            tau = np.clip(tau, -self.tau_sat, self.tau_sat)
        if self.delay:  # one sample of computation delay, as on the robot
            tau, self._previous = self._previous, tau
        return tau
