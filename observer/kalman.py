"""The steady-state Kalman filter of chapter 7 (7-2-3, 7-2-5) on the linear design of
:mod:`controller.linear`."""

import math

import numpy as np

from controller.linear import LinearDesign, euler_from_rotation
from plant.so3 import rot_from_theta

from .attitude import measured_attitude, triad

__all__ = ["KalmanObserver"]


class KalmanObserver:
    r"""Sampled steady-state Kalman filter on the ZOH observer model (7-24)-(7-29).

    At each sample: predict :math:`\hat x(k|k-1) = A\hat x(k-1|k-1) + B u(k-1)` with the torque
    held since the last sample, then filter :math:`\hat x(k|k) = \hat x(k|k-1) + M(y(k) -
    C\hat x(k|k-1))` (the innovation form of (7-29): its predictor gain L = A M). The position
    is integrated from the estimated velocity (7-23); it is not observable.
    """

    def __init__(
        self,
        design: LinearDesign,
        acc_cal=(0.0, 0.0, 1.0),
        mag_cal=(0.39, 0.0, -0.92),
        bias_from_first_sample=False,
        warn=None,
    ):
        M0, ok = triad(np.asarray(acc_cal, float), np.asarray(mag_cal, float))
        if not ok:
            raise ValueError("parameters 'acc_cal' and 'mag_cal' must be non-zero and not parallel")
        self.design, self.M0 = design, M0
        #: subtract the first gyroscope sample as its bias, as the robot did (section 7-3)
        self.bias_from_first_sample = bool(bias_from_first_sample)
        self._warn = warn or (lambda m: None)
        self.reset()

    def reset(self):
        self.x = np.zeros(12)
        self.p = np.zeros(2)
        self.gyro_bias = np.zeros(3)
        self.R_y = np.eye(3)
        self.started, self.fallback, self.warned = False, False, False

    def update(self, gyro, acc, mag, enc, tau, h):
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
        elif not self.warned:
            self.warned = True
            self._warn("accelerometer and magnetometer readings are zero or parallel: keeping the last good attitude")
        gyro = np.asarray(gyro, dtype=float)
        if self.bias_from_first_sample and not self.started:
            self.gyro_bias = gyro.copy()
        y = np.concatenate((gyro - self.gyro_bias, euler_from_rotation(self.R_y), enc))
        y[5] = self.x[8] + math.remainder(y[5] - self.x[8], 2 * math.pi)  # heading: no 2 pi jumps
        self.x = self.x + d.M @ (y - d.C_o @ self.x)
        if self.started:
            self.p = self.p + h * self.x[0:2]  # (7-23)
        self.started = True

    def state_outputs(self):
        """Standard state signals from the estimate: R_b, omega_b, omega_s, p, v, b3."""
        x, rs = self.x, self.design.params.r_s
        R = rot_from_theta(x[6:9].copy())
        ws = np.array([-x[1] / rs, x[0] / rs, x[2]])  # (7-15)
        return np.concatenate((R.ravel(), x[3:6], ws, self.p, x[0:2], R[:, 2]))
