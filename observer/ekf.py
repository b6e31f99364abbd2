r"""Minimum-variance geometric observer (thesis section 8-1): an error-state extended Kalman
filter on the ballbot's configuration space, with its errors on the Lie algebra.

Error state (12, :data:`ERROR_STATE`): the attitude error :math:`\theta \in \mathfrak{so}(3)` with
:math:`R_b = \exp(\theta^\wedge)\hat R_b` (inertial frame, as the rates), then
:math:`\delta\omega_b, \delta\omega_s` (rad/s, inertial) and the wheel angles :math:`\delta\varphi`.
The ball's attitude and position are dead-reckoned with the prediction (not observable).

At each sample :math:`t_k`, with the torque held since :math:`t_{k-1}`:

.. math::
    \hat x^- &= f(\hat x, \tau, \tau_{dist}, h) \quad\text{(the plant library's RKMK4 step, the observer's
        parameters; } \tau_{dist} \text{ the known part of the body torque)} \\
    P^- &= F P F^T + G \Sigma_d G^T + \tfrac h2 (F Q_c F^T + Q_c), \qquad
          F = \partial f/\partial\delta, \quad G = \partial f/\partial\tau_{dist}
          \text{ (central differences of } f\text{)} \\
    y &= (\text{gyro}, \text{acc}, \text{mag}, \text{enc}), \quad
    h(x) = (R_b^T\omega_b,\ R_b^T v_a,\ R_b^T v_m,\ \varphi) \quad (6\text{-}3), (6\text{-}5), (6\text{-}6) \\
    H &= \partial h/\partial\delta: \quad \partial(R_b^T u)/\partial\theta = \hat R_b^T u^\wedge \\
    K &= P^- H^T (H P^- H^T + R_v)^{-1}, \quad \delta = K (y - h(\hat x^-)), \quad
    \hat x = \hat x^- \oplus \delta \\
    P &= J\big((I - KH) P^- (I - KH)^T + K R_v K^T\big) J^T, \quad J = I + \tfrac12\hat\theta^\wedge
        \text{ on the attitude block}

:math:`\Sigma_d` is the variance of an unknown torque on the body, white per sample and held over
it (the process noise of a disturbed plant), :math:`Q_c` the density of other unmodelled angular
acceleration of body and ball, :math:`R_v` the sensors' noise variances per sample. A rounded
encoder (resolution q) is read when its count changes: the wheel then crossed the cell boundary
:math:`\beta = \text{enc} - s q/2` (s the sign of the change) within the last period, so
:math:`\beta = \varphi - s u`, u uniform on :math:`[0, d]`, :math:`d = \min(q, |\dot\varphi| h)`
(q after a change of two counts or more): the row
:math:`\beta = \varphi - s\,|\dot\varphi(x)|\,h/2` (or :math:`\varphi - s q/2`) with variance
:math:`d^2/12` plus the white part; no row while the count stays, the cell itself at the first
sample.
(observer/csrc/ekf.c; the derivation and the choices in docs/observer.md.)
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import numpy as np

from plant import BallbotParams
from plant.params import check_finite, check_length, check_positive, check_squares_representable, param
from plant.signals import Layout, Signal
from plant.so3 import orthogonality_error, rot_from_theta
from plant.system import DEFAULT_H_INT, MAX_SUBSTEPS
from plant.warn import WarnsOnce

from ._core import EKF_NO_ACC, EKF_NO_MAG, EKF_NOT_PD, CEkfParams, lib
from .attitude import calibration_triad, measured_attitude
from .geometric import STATE
from .prediction import check_prediction, prediction_model, state_signals

__all__ = ["EkfNoise", "EkfStart", "ErrorStateEkf", "ERROR_STATE", "COVARIANCE_OUTPUTS", "NEES_DOF"]

#: the filter's error state, in the order of its covariance P
ERROR_STATE = Layout(
    Signal("theta", (3,), "rad", "attitude error theta, R_b = exp(theta~) R_b_hat, inertial frame"),
    Signal("omega_b", (3,), "rad/s", "body angular-velocity error, inertial frame"),
    Signal("omega_s", (3,), "rad/s", "sphere angular-velocity error, inertial frame"),
    Signal("phi", (3,), "rad", "wheel-angle error"),
)
#: the diagonal of P as the observer FMU's outputs (variances of the error state)
COVARIANCE_OUTPUTS = Layout(
    *(
        Signal(f"var_{s.name}", s.shape, {"rad": "rad2", "rad/s": "rad2/s2"}[s.unit], f"variance of the {s.doc}")
        for s in ERROR_STATE.signals
    )
)
#: degrees of freedom of :meth:`ErrorStateEkf.nees` (attitude and rates)
NEES_DOF = 9
#: step of the central-difference Jacobian of the prediction (rad, rad/s)
JACOBIAN_STEP = 1e-6


@dataclass(frozen=True)
class EkfNoise:
    """The filter's noise model: the sensors' noise per sample (the plant's noisy scenarios, from
    the STM32F3 board's data sheets) and the process noise: an unknown torque on the body, and a
    floor of other unmodelled angular acceleration."""

    gyro_std: float = param(0.005, "rad/s", "gyroscope noise per sample (L3GD20: 0.03 dps/sqrt(Hz) over 100 Hz)")
    acc_std: float = param(0.004, "1", "accelerometer noise per sample, of the normalised reading (LSM303DLHC)")
    mag_std: float = param(0.01, "1", "magnetometer noise per sample, of the normalised reading (LSM303DLHC)")
    enc_std: float = param(
        1e-5,
        "rad",
        "white encoder noise per sample (before the rounding when enc_quantum > 0; there also the floor of a "
        "count change's variance)",
    )
    enc_quantum: float = param(
        2 * math.pi / 2048,
        "rad",
        "encoder resolution (2048 counts/rev): > 0 reads an encoder only when its count changes (the wheel "
        "crossed a cell boundary); 0 = continuous readings with white noise enc_std",
    )
    dist_std: float = param(
        0.1,
        "N.m",
        "unknown torque on the body (inertial, per axis), white per sample and held over it: a torque drawn "
        "every T s is dist_std at T = the filter's period (a slower one is correlated, this model misstates it)",
    )
    q_omega_b: float = param(1e-10, "rad2/s3", "density of the body's other unmodelled angular acceleration")
    q_omega_s: float = param(1e-10, "rad2/s3", "density of the ball's other unmodelled angular acceleration")

    def validate(self) -> EkfNoise:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        check_finite(self)
        check_positive(self, "gyro_std", "acc_std", "mag_std", "enc_std", "q_omega_b", "q_omega_s")
        check_squares_representable(self, ("gyro_std", "acc_std", "mag_std", "enc_std"), "variance {}^2")
        for name in ("enc_quantum", "dist_std"):  # 0: continuous encoders, no body torque modelled
            if getattr(self, name) < 0:
                raise ValueError(f"parameter '{name}' must be >= 0, got {getattr(self, name)!r}")
            if getattr(self, name) > 0:
                check_squares_representable(self, (name,), "variance {}^2")
        return self


@dataclass(frozen=True)
class EkfStart:
    """Initial estimate and covariance, and the calibration readings of acc and mag."""

    acc_cal: tuple = param((0.0, 0.0, 1.0), "1", "accelerometer reading at R_b = I (calibration, 6-16)")
    mag_cal: tuple = param((0.39, 0.0, -0.92), "1", "magnetometer reading at R_b = I (calibration, 6-16)")
    theta_hat0: tuple = param((0.0, 0.0, 0.0), "rad", "initial estimate R_hat(0) = Rz Ry Rx (default I)")
    init_from_measurement: bool = param(
        False, "-", "start from the first sample: R_hat from acc/mag (TRIAD), omega_hat_b = R_hat gyro, phi_hat = enc"
    )
    std_theta0: float = param(0.03, "rad", "initial standard deviation of the attitude error")
    std_omega_b0: float = param(0.01, "rad/s", "initial standard deviation of the body-rate error")
    std_omega_s0: float = param(0.1, "rad/s", "initial standard deviation of the sphere-rate error")
    std_phi0: float = param(0.003, "rad", "initial standard deviation of the wheel-angle error")

    def validate(self) -> EkfStart:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        for name in ("acc_cal", "mag_cal", "theta_hat0"):
            check_length(self, name, 3)
        check_finite(self)
        check_positive(self, "std_theta0", "std_omega_b0", "std_omega_s0", "std_phi0")
        calibration_triad(self.acc_cal, self.mag_cal)
        return self

    def covariance(self) -> np.ndarray:
        """The initial covariance P(0), diagonal (12 x 12)."""
        stds = [self.std_theta0, self.std_omega_b0, self.std_omega_s0, self.std_phi0]
        return np.diag(np.repeat(np.square(stds), 3))


def _three_finite(**values) -> dict[str, np.ndarray]:
    """The named inputs as float arrays, or ``ValueError`` naming one that is not 3 finite values."""
    out = {k: np.ascontiguousarray(v, dtype=float) for k, v in values.items()}
    for name, v in out.items():
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ValueError(f"input '{name}' of the EKF must be 3 finite values, got {v.tolist()}")
    return out


def _unit(v) -> tuple:
    """``v`` normalised, as a tuple."""
    return tuple(np.asarray(v, float) / np.linalg.norm(v))


class ErrorStateEkf(WarnsOnce):
    """Sampled error-state EKF; :meth:`update` takes one sample of the sensors.

    Parameters
    ----------
    noise : EkfNoise
    start : EkfStart
    model : BallbotParams
        The filter's model of the robot (its own parameter set, three wheels).
    use_friction : bool
        Keep the model's friction in the prediction (default: friction left out).
    h_int : float
        Internal step of the prediction (as the plant's ``h_int``).
    """

    def __init__(
        self,
        noise=EkfNoise(),
        start=EkfStart(),
        model=BallbotParams(),
        use_friction=False,
        h_int=DEFAULT_H_INT,
        warn=None,
    ):
        self.noise, self.start = noise.validate(), start.validate()
        if not (math.isfinite(h_int) and h_int > 0):
            raise ValueError(f"parameter 'h_int' must be > 0 and finite, got {h_int!r}")
        self.model = prediction_model(model, use_friction)
        self.h_int = float(h_int)
        self.init_warnings(warn, "ballbot.observer")
        self.M0 = calibration_triad(start.acc_cal, start.mag_cal)
        n = self.noise
        self._c = CEkfParams(
            var_gyro=n.gyro_std**2,
            var_acc=n.acc_std**2,
            var_mag=n.mag_std**2,
            var_enc=n.enc_std**2,
            enc_quantum=n.enc_quantum,
            q_omega_b=n.q_omega_b,
            q_omega_s=n.q_omega_s,
            var_dist=(n.dist_std**2,) * 3,
            v_acc=_unit(start.acc_cal),  # the inertial directions: R_b = I reads them
            v_mag=_unit(start.mag_cal),
            eps=JACOBIAN_STEP,
        )
        self.reset()

    def reset(self) -> None:
        """Back to the initial estimate and covariance."""
        self.x = STATE.pack(R_s=np.eye(3), R_b=rot_from_theta(np.asarray(self.start.theta_hat0, float)))
        #: the last sample's encoder readings (rad): a count change is a crossing of a cell boundary
        self.enc_prev = np.zeros(3)
        self.P = self.start.covariance()
        self.started = False
        self.fallback = False
        self.nis = 0.0
        #: degrees of freedom of :attr:`nis`: the rows of the last correction, less one per direction sensor
        self.nis_dof = 0
        self.warned = set()

    def state_outputs(self) -> np.ndarray:
        """The standard state signals (:data:`plant.system.STATE_SIGNALS`) of the estimate."""
        return state_signals(self.model, self.x)

    def update(self, gyro, acc, mag, enc, tau=(0.0, 0.0, 0.0), tau_dist=(0.0, 0.0, 0.0), h=1e-3) -> None:
        """One sample: predict over the last period ``h`` (s) with the held ``tau`` (N m, per
        wheel) and ``tau_dist`` (N m, inertial), then correct with the readings (standard sensor
        signals). A zero acc or mag reading leaves its rows out (flag :attr:`fallback`)."""
        y = _three_finite(gyro=gyro, acc=acc, mag=mag, enc=enc)
        q = self.noise.enc_quantum
        if q > 0 and not np.all(np.abs(y["enc"] / q - np.round(y["enc"] / q)) <= 1e-6):
            raise ValueError(
                f"input 'enc' = {y['enc'].tolist()} rad is not a whole number of counts of enc_quantum = {q!r} rad: "
                "set enc_quantum to the encoders' resolution, or to 0 for continuous encoders"
            )
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"the EKF's step size must be > 0 and finite, got {h!r}")
        first = not self.started
        if not first:
            self._predict(**_three_finite(tau=tau, tau_dist=tau_dist), h=h)
        elif self.start.init_from_measurement:
            self.started = True
            self._initialise(y)
            self.enc_prev[:] = y["enc"]
            return
        self.started = True
        nis, dof = ctypes.c_double(), ctypes.c_int()
        status = lib.bb_ekf_correct(
            self.model.ref,
            ctypes.byref(self._c),
            self.x.ctypes.data,
            self.P.ctypes.data,
            y["gyro"].ctypes.data,
            y["acc"].ctypes.data,
            y["mag"].ctypes.data,
            y["enc"].ctypes.data,
            None if first else self.enc_prev.ctypes.data,  # the first sample: each encoder's cell
            float(h),
            ctypes.byref(nis),
            ctypes.byref(dof),
        )
        self.enc_prev[:] = y["enc"]
        if status & EKF_NOT_PD:
            raise FloatingPointError("the EKF's covariance is no longer positive definite")
        self.nis, self.nis_dof = nis.value, dof.value
        self.fallback = bool(status & (EKF_NO_ACC | EKF_NO_MAG))
        if self.fallback:
            self.warn_once(
                "fallback",
                "an accelerometer or magnetometer reading is zero: its rows left out (flag attitude_fallback)",
            )

    def _predict(self, tau, tau_dist, h):
        """The prediction over ``h`` with the held torques (float arrays of 3, checked by the caller)."""
        status = lib.bb_ekf_predict(
            self.model.ref,
            ctypes.byref(self._c),
            self.x.ctypes.data,
            self.P.ctypes.data,
            tau.ctypes.data,
            tau_dist.ctypes.data,
            float(h),
            self.h_int,
            MAX_SUBSTEPS,
        )
        check_prediction(status, tau.tolist(), tau_dist.tolist(), self.h_int, h)

    def _initialise(self, y):
        """The estimate from the first sample: the TRIAD attitude, its gyro rate, the encoders."""
        R_y, ok = measured_attitude(self.M0, y["acc"], y["mag"])
        if not ok:
            raise ValueError("init_from_measurement: the first acc and mag readings are zero or parallel")
        STATE.pack(self.x, R_b=R_y, omega_b=R_y @ y["gyro"], phi=y["enc"])

    def error(self, R_b, omega_b, omega_s) -> np.ndarray:
        r"""The true state minus the estimate in the error coordinates, (9,):
        :math:`(\log(R_b\hat R_b^T)^\vee,\ \omega_b - \hat\omega_b,\ \omega_s - \hat\omega_s)`."""
        R_b = np.ascontiguousarray(R_b, dtype=float)
        if R_b.shape != (3, 3) or not np.all(np.isfinite(R_b)) or orthogonality_error(R_b) > 1e-6:
            raise ValueError(f"the true attitude R_b is not a rotation: {R_b.tolist()}")
        rates = _three_finite(omega_b=omega_b, omega_s=omega_s)
        e = np.empty(NEES_DOF)
        lib.bb_ekf_error(self.x.ctypes.data, R_b.ctypes.data, *(v.ctypes.data for v in rates.values()), e.ctypes.data)
        return e

    def nees(self, R_b, omega_b, omega_s) -> float:
        r"""Normalised estimation error squared of attitude and rates against the truth,
        :math:`e^T P_9^{-1} e` (:meth:`error`, :math:`P_9` its block of P): chi-square with
        :data:`NEES_DOF` degrees of freedom for a consistent filter."""
        e = self.error(R_b, omega_b, omega_s)
        P9 = self.P[:NEES_DOF, :NEES_DOF]
        return float(e @ np.linalg.solve(P9, e))
