r"""The steady-state Kalman filter of chapter 7 (7-2-3, 7-2-5) on the plant's linear observer
model about upright (:mod:`plant.linear`): the noise model, the gains from the DARE (7-27),
(7-28) at the filter's period, and the sampled filter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from plant import BallbotParams
from plant.linear import (
    OBSERVER_LINEAR_STATE,
    OBSERVER_MEASUREMENTS,
    check_weights,
    linear_models,
    sphere_rate_map,
    zoh,
)
from plant.params import check_positive, check_squares_representable, param
from plant.so3 import euler_from_rotation, rot_from_theta
from plant.system import STATE_SIGNALS
from plant.warn import WarnsOnce

from .attitude import calibration_triad, measured_attitude

__all__ = ["KalmanNoise", "KalmanDesign", "KalmanObserver", "kalman_gain", "dare_residual"]


def kalman_gain(A, C, Qw, Rv) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Steady-state Kalman filter: P of (7-27), predictor gain L of (7-28), filter gain M.

    .. math:: P = APA^T + Q - APC^T(CPC^T + R)^{-1}CPA^T, \quad L = APC^T(CPC^T + R)^{-1},
              \quad M = PC^T(CPC^T + R)^{-1}
    """
    Qw, Rv = check_weights("Q_kalman", Qw, "R_kalman", Rv)
    try:
        P = scipy.linalg.solve_discrete_are(A.T, C.T, Qw, Rv)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise ValueError(f"the Kalman design (A, C, Q_kalman, R_kalman) has no stabilising solution: {e}") from None
    S = C @ P @ C.T + Rv
    M = np.linalg.solve(S, C @ P).T
    return P, A @ M, M


def dare_residual(A, C, Qw, Rv, P) -> float:
    """Relative residual of (7-27) for P (0 for the exact solution)."""
    APC = A @ P @ C.T
    res = A @ P @ A.T + Qw - APC @ np.linalg.solve(C @ P @ C.T + Rv, APC.T) - P
    return float(np.max(np.abs(res)) / max(1.0, np.max(np.abs(P))))


@dataclass(frozen=True)
class KalmanNoise:
    """Noise model of the Kalman filter: sensor variances from the data sheets (as the plant's
    noisy scenarios), process noise as an acceleration disturbance (docs/linear.md)."""

    gyro_std: float = param(0.005, "rad/s", "gyroscope noise")
    theta_std: float = param(0.01, "rad", "attitude angles from acc/mag")
    enc_std: float = param(0.0009, "rad", "encoder: quantum / sqrt(12) for 2048 counts/rev")
    accel_std: float = param(2.0, "rad/s2", "process noise: unmodelled angular acceleration")

    def validate(self) -> KalmanNoise:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        names = ("gyro_std", "theta_std", "enc_std", "accel_std")
        check_positive(self, *names)
        check_squares_representable(self, names, "variance {}^2")
        return self

    def matrices(self, r_s, h) -> tuple[np.ndarray, np.ndarray]:
        """Process and measurement covariances ``(Qw, Rv)`` (12 x 12, 9 x 9) at period ``h`` (s)
        for the ball radius ``r_s`` (m)."""
        self.validate()
        Rv = np.diag([self.gyro_std**2] * 3 + [self.theta_std**2] * 3 + [self.enc_std**2] * 3)
        G = np.zeros((12, 6))
        G[0:2, 0:2] = np.eye(2) * h * r_s  # the sphere's angular-acceleration disturbance, on v (m/s)
        G[2, 2] = h
        G[3:6, 3:6] = np.eye(3) * h  # body angular-acceleration disturbance
        Qw = (self.accel_std**2) * (G @ G.T) + 1e-12 * np.eye(12)
        return Qw, Rv


class KalmanDesign:
    """The steady-state Kalman filter at period ``h`` from one parameter set: the ZOH observer
    model ``(Ad_o, Bd_o, C_o)``, the noise covariances ``(Qw, Rv)`` and the gains ``P, L, M``."""

    def __init__(self, params=BallbotParams(), h=0.005, noise=KalmanNoise()):
        if not h > 0:
            raise ValueError(f"parameter 'period' must be > 0, got {h!r}")
        self.params, self.h = params.validate(), float(h)
        *_, self.A_o, self.B_o, self.C_o = linear_models(params)
        self.Ad_o, self.Bd_o = zoh(self.A_o, self.B_o, h)
        self.Qw, self.Rv = noise.matrices(params.r_s, h)
        self.P, self.L, self.M = kalman_gain(self.Ad_o, self.C_o, self.Qw, self.Rv)


class KalmanObserver(WarnsOnce):
    r"""Sampled steady-state Kalman filter on the ZOH observer model (7-24)-(7-29).

    At each sample: predict :math:`\hat x(k|k-1) = A\hat x(k-1|k-1) + B u(k-1)` with the torque
    held since the last sample, then filter :math:`\hat x(k|k) = \hat x(k|k-1) + M(y(k) -
    C\hat x(k|k-1))` (the innovation form of (7-29): its predictor gain L = A M). The position
    is integrated from the estimated velocity (7-23); it is not observable.
    """

    def __init__(
        self,
        design: KalmanDesign,
        acc_cal=(0.0, 0.0, 1.0),
        mag_cal=(0.39, 0.0, -0.92),
        bias_from_first_sample=False,
        warn=None,
    ):
        self.design, self.M0 = design, calibration_triad(acc_cal, mag_cal)
        #: subtract the first gyroscope sample as its bias, as the robot did (section 7-3)
        self.bias_from_first_sample = bool(bias_from_first_sample)
        self.init_warnings(warn, "ballbot.observer")
        self.reset()

    def reset(self) -> None:
        """Back to the state before the first sample (zero estimate, no bias, identity attitude)."""
        self.x = np.zeros(OBSERVER_LINEAR_STATE.size)
        self.p = np.zeros(2)
        self.gyro_bias = np.zeros(3)
        self.R_y = np.eye(3)
        self.started, self.fallback = False, False
        self.warned = set()

    def update(self, gyro, acc, mag, enc, tau, h) -> None:
        """One sample: the sensor readings (standard signals), the torque (3,) N.m held since
        the last sample, and the period ``h`` (s), which must be the design's."""
        d = self.design
        if abs(h - d.h) > 1e-9 * d.h:
            raise ValueError(f"the Kalman filter was designed for a period of {d.h} s but is stepped with {h} s")
        for name, value in (("gyro", gyro), ("acc", acc), ("mag", mag), ("enc", enc), ("tau", tau)):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"input '{name}' of the Kalman filter is not finite: {np.asarray(value).tolist()}")
        if self.started:
            self.x = d.Ad_o @ self.x + d.Bd_o @ np.asarray(tau, float)
        R_y, ok = measured_attitude(self.M0, np.asarray(acc, float), np.asarray(mag, float))
        self.fallback = not ok
        if ok:
            self.R_y = R_y
        else:
            self.warn_once(
                "fallback",
                "accelerometer and magnetometer readings are zero or parallel: keeping the last good attitude",
            )
        gyro = np.asarray(gyro, dtype=float)
        if self.bias_from_first_sample and not self.started:
            self.gyro_bias = gyro.copy()
        theta = euler_from_rotation(self.R_y)
        heading = self.x[OBSERVER_LINEAR_STATE.slice("theta")][2]
        theta[2] = heading + math.remainder(theta[2] - heading, 2 * math.pi)  # heading: no 2 pi jumps
        y = OBSERVER_MEASUREMENTS.pack(gyro=gyro - self.gyro_bias, theta=theta, enc=enc)
        self.x = self.x + d.M @ (y - d.C_o @ self.x)
        if self.started:
            self.p = self.p + h * self.x[OBSERVER_LINEAR_STATE.slice("v")]  # (7-23)
        self.started = True

    def state_outputs(self) -> np.ndarray:
        """Standard state signals (:data:`plant.system.STATE_SIGNALS`) from the estimate."""
        x = OBSERVER_LINEAR_STATE.split(self.x)
        R = rot_from_theta(x["theta"].copy())
        ws = sphere_rate_map(self.design.params.r_s) @ np.append(x["v"], x["omega_sz"])  # (7-15)
        return STATE_SIGNALS.pack(R_b=R, omega_b=x["omega_b"], omega_s=ws, p=self.p, v=x["v"], b3=R[:, 2])
