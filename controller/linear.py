r"""The discrete LQR of chapter 7 (7-2-2, 7-2-4) on the plant's linear model about upright
(:mod:`plant.linear`): Bryson weights, dlqr on the ZOH model at the controller's period, and the
sampled law :math:`u = -K x_c`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from plant import BallbotParams
from plant.linear import CONTROLLER_LINEAR_STATE, check_weights, linear_models, zoh
from plant.params import check_positive, check_squares_representable, param
from plant.so3 import euler_from_rotation
from plant.warn import WarnsOnce

__all__ = ["dlqr", "LqrDesign", "LqrWeights", "LqrOutput", "LqrController"]


def dlqr(A, B, Q, R) -> tuple[np.ndarray, np.ndarray]:
    r"""Discrete LQR (MATLAB's dlqr): :math:`K = (R + B^TPB)^{-1}B^TPA` with P from the DARE."""
    Q, R = check_weights("Q", Q, "R", R)
    try:
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise ValueError(f"the LQR design (A, B, Q, R) is not stabilisable/detectable: {e}") from None
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    if np.max(np.abs(np.linalg.eigvals(A - B @ K))) >= 1.0:
        raise ValueError("the LQR design does not stabilise (A, B): closed-loop eigenvalue outside the unit circle")
    return K, P


@dataclass(frozen=True)
class LqrWeights:
    """Bryson's rule: Q = diag(1/x_max^2), R = diag(1/tau_max^2) (docs/linear.md says why)."""

    v_max: float = param(0.5, "m/s", "acceptable ball speed")
    omega_max: float = param(1.0, "rad/s", "acceptable body rate")
    p_max: float = param(0.5, "m", "acceptable position error")
    theta_max: float = param(0.087, "rad", "acceptable tilt (5 deg)")
    heading_max: float = param(1.0, "rad", "acceptable heading error")
    tau_rms: float = param(2.0, "N.m", "acceptable motor torque")

    def validate(self) -> LqrWeights:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        names = ("v_max", "omega_max", "p_max", "theta_max", "heading_max", "tau_rms")
        check_positive(self, *names)
        check_squares_representable(self, names, "1/{}^2 of Bryson's rule")
        return self

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        r"""Bryson weights ``(Q, R)``: :math:`Q = \mathrm{diag}(1/x_{max}^2)` on x_c (10 x 10),
        :math:`R = I/\tau_{rms}^2` (3 x 3)."""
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

    tau_sat: float = param(100.0, "N.m", "torque limit of the output (warned when hit)")
    delay: int = param(0, "1", "samples of computation delay: 0, or 1 as on the robot")

    def validate(self) -> LqrOutput:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        check_positive(self, "tau_sat")
        if self.delay not in (0, 1):
            raise ValueError(f"parameter 'delay' must be 0 or 1 sample, got {self.delay!r}")
        return self


class LqrDesign:
    """The discrete LQR at period ``h`` from one parameter set: the ZOH controller model
    ``(Ad_c, Bd_c)``, the gain ``K`` (3 x 10, ``u = -K x_c``) and the DARE solution ``P_lqr``."""

    def __init__(self, params=BallbotParams(), h=0.005, weights=LqrWeights()):
        if not h > 0:
            raise ValueError(f"parameter 'period' must be > 0, got {h!r}")
        self.params, self.h = params.validate(), float(h)
        self.A_c, self.B_c, *_ = linear_models(params)
        self.Ad_c, self.Bd_c = zoh(self.A_c, self.B_c, h)
        Q, R = weights.matrices()
        self.K, self.P_lqr = dlqr(self.Ad_c, self.Bd_c, Q, R)


class LqrController(WarnsOnce):
    r"""Sampled discrete LQR (7-14): :math:`u = -K x_c`, :math:`x_c = [v - v_{ref}, \omega_b,
    p - p_{ref}, \theta]` (:data:`plant.linear.CONTROLLER_LINEAR_STATE`) with θ from the
    attitude input (atan2 forms). ``delay = 1`` outputs the torque of the previous sample (the
    robot's computation delay, section 7-3).

    Parameters
    ----------
    design : LqrDesign
        The gain K at the controller's period.
    output : LqrOutput
        Torque limit and delay.
    warn : callable, optional
        Receives the one-time saturation warning; default :mod:`logging`.
    """

    def __init__(self, design: LqrDesign, output: LqrOutput = LqrOutput(), warn=None):
        output.validate()
        self.design, self.tau_sat, self.delay = design, float(output.tau_sat), int(output.delay)
        self.init_warnings(warn, "ballbot.controller")
        self.saturated = False
        self.x_c = np.zeros(CONTROLLER_LINEAR_STATE.size)
        self._previous = np.zeros(3)  # the torque computed at the last sample (delay = 1)

    def update(self, R_b, omega_b, omega_s, p, v, p_ref=(0.0, 0.0), v_ref=(0.0, 0.0)) -> np.ndarray:
        """Torque (3,) N.m for the state (standard signals, ``R_b`` as (3, 3) or 9 values) and
        the reference; ``ValueError`` naming a non-finite input."""
        for name, value in (("R_b", R_b), ("omega_b", omega_b), ("p", p), ("v", v), ("p_ref", p_ref), ("v_ref", v_ref)):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"input '{name}' of the LQR is not finite: {np.asarray(value).tolist()}")
        x = CONTROLLER_LINEAR_STATE.pack(
            self.x_c,
            v=np.subtract(v, v_ref),
            omega_b=omega_b,
            p=np.subtract(p, p_ref),
            theta=euler_from_rotation(np.reshape(R_b, (3, 3))),
        )
        tau = -self.design.K @ x
        self.saturated = bool(np.any(np.abs(tau) > self.tau_sat))
        if self.saturated:
            self.warn_once(
                "tau_sat",
                f"LQR torque {np.round(tau, 2).tolist()} N.m clipped at tau_sat = {self.tau_sat} N.m (warned once)",
            )
            tau = np.clip(tau, -self.tau_sat, self.tau_sat)
        if self.delay:  # one sample of computation delay, as on the robot
            tau, self._previous = self._previous, tau
        return tau
