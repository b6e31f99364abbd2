r"""The omni-wheel ripple canceller (thesis 8-1, first implementation recommendation;
docs/ripple.md).

As a double-row omni-wheel turns, its contact with the ball switches rows :math:`n` times a turn,
and each wheel adds a torque periodic in its own angle. The canceller models wheel :math:`j`'s as

.. math::

    r_j(\varphi_j) = \sum_{h=1}^{H} a_{jh}\sin(h n\varphi_j) + b_{jh}\cos(h n\varphi_j)
                   = \sum_h A_{jh}\sin(h n\varphi_j + \psi_{jh}),

knows :math:`n` (the wheel's design), not :math:`A` or :math:`\psi`, and measures the ripple in
the sphere's equation of (4-55), which holds neither gravity nor the disturbance on the body:

.. math::

    y = M_{11} a_s + M_{12} a_b + h_1 - B_s\bar u = B_s\bar\Phi\,\theta - D_s,

with the rates from the gyro and the encoders as triangle-weighted means over ``span`` samples
either side, :math:`B_s = (r_s/r_w) R_b W` (4-48), :math:`D_s` the sphere's friction, whose 12
coefficients it estimates beside the ripple's; the body rate in the velocity terms is the
observer's (the gyro's bias would enter there). A Kalman filter solves the high-passed regression
(what varies slowly carries no information once seen; the high-pass starts from zero, so a wheel
held at rest against its ripple from the start is learnt), each coefficient a mean-reverting random walk; an
estimate within ``threshold`` posterior standard deviations of zero counts as zero.
It subtracts the estimate from the commanded torque at the wheel angle of the next sample:
:math:`\tau = \tau_{cmd} - \hat r(\hat\varphi_{next})`. It sits between any controller and the plant.

The law is C (controller/csrc/ripple.c), the same in the RippleCanceller FMU.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass, fields

import numpy as np

from plant import BallbotModel, BallbotParams
from plant.params import check_finite, param
from plant.signals import Layout, Signal

from ._core import (
    RIP_INPUT_NONFINITE,
    RIP_MAX_HARMONICS,
    RIP_MAX_SPAN,
    RIP_NOT_ROTATION,
    CRippleParams,
    lib,
)

__all__ = ["RippleParams", "RippleCanceller", "ripple_outputs"]

#: the canceller's inputs, in the kernel's order
INPUTS = ("tau_cmd", "enc", "gyro", "R_b", "omega_b")


@dataclass(frozen=True)
class RippleParams:
    """The canceller's knowledge of the wheels and its estimator's tuning (docs/ripple.md, "Choices")."""

    switches: float = param(10.0, "1", "contact-row switches per wheel revolution n (the wheel's design)")
    harmonics: int = param(1, "1", f"harmonics of n phi estimated: 1 or {RIP_MAX_HARMONICS}")
    span: int = param(4, "1", f"samples either side of the wheel angles' second difference (1..{RIP_MAX_SPAN})")
    amplitude_prior: float = param(
        1.0, "N.m", "prior standard deviation of each coefficient (the friction's in N.m and N.m.s/rad)"
    )
    memory: float = param(100.0, "s", "mean-reversion time of the harmonic coefficients")
    highpass: float = param(0.05, "s", "time constant of the high-pass on the measurement and its regressors")
    residual_noise: float = param(0.3, "N.m", "standard deviation of the residual of the sphere's equation")
    threshold: float = param(3.0, "1", "an estimate within this many posterior standard deviations of zero is zero")
    tau_max: float = param(0.0, "N.m", "motor limit the plant clips the torque at (the applied torque); 0 = none")
    cancel: bool = param(True, "1", "subtract the estimate from the command (false: estimate only, tau = cmd.tau)")

    def validate(self) -> RippleParams:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self`` (the rules
        are the C kernel's bb_ripple_check, which the FMU shares)."""
        check_finite(self)
        for name in ("harmonics", "span"):
            if not isinstance(getattr(self, name), int) or isinstance(getattr(self, name), bool):
                raise ValueError(f"parameter '{name}' must be an integer, got {getattr(self, name)!r}")
        msg = ctypes.create_string_buffer(200)
        if not lib.bb_ripple_check(ctypes.byref(self.c_struct()), msg, 200):
            raise ValueError(msg.value.decode())
        return self

    def c_struct(self, use_friction=False) -> CRippleParams:
        """The kernel's ``bb_ripple_params`` (``use_friction``: the model's friction is known)."""
        return CRippleParams(**{f.name: getattr(self, f.name) for f in fields(self)}, use_friction=use_friction)


def ripple_outputs(n_wheels: int = 3) -> Layout:
    """The canceller's diagnostic outputs (the kernel's ``out``), beside the torque ``tau``."""
    w = (n_wheels,)
    return Layout(
        Signal("tau_ripple", w, "N.m", "ripple torque subtracted from the command, per wheel"),
        Signal("ripple_amplitude", w, "N.m", "estimated ripple amplitude A_j (first harmonic)"),
        Signal("ripple_phase", w, "rad", "estimated ripple phase psi_j of A sin(n phi_j + psi_j), in (-pi, pi]"),
        Signal("ripple_amplitude2", w, "N.m", "estimated amplitude of the second harmonic (0 unless harmonics = 2)"),
        Signal("ripple_phase2", w, "rad", "estimated phase of the second harmonic"),
    )


class RippleCanceller:
    """The ripple canceller: a sampled system between a controller and the plant.

    Parameters
    ----------
    params : RippleParams
    model : BallbotParams
        The canceller's model of the robot (its own parameter set; its torque limit and ripple
        do not enter the accelerations it explains).
    use_friction : bool
        Keep the model's friction in the accelerations it explains (the friction is "known").
    """

    def __init__(self, params=RippleParams(), model=BallbotParams(), use_friction=False):
        self.params = params.validate()
        self.model = BallbotModel(model)
        self.c = params.c_struct(use_friction)
        self.n = self.model.n_wheels
        self.state = np.zeros(lib.bb_ripple_state_size(ctypes.byref(self.c), self.n))
        self.outputs = ripple_outputs(self.n)
        self.y = np.zeros(self.outputs.size)
        self.reset()

    def reset(self) -> None:
        """Forget the history; the estimates back at zero with the prior's covariance."""
        lib.bb_ripple_reset(ctypes.byref(self.c), self.n, self.state.ctypes.data)
        self.y[:] = 0.0

    def update(self, tau_cmd, enc, gyro, R_b, omega_b, h) -> np.ndarray:
        """One sample of period ``h`` (s): the torque for the plant (N m, one per wheel) from the
        commanded torque, the encoder readings (rad), the gyro (rad/s, body frame) and the
        observer's attitude and body rate (rad/s, body frame: free of the gyro's bias);
        :attr:`y` holds :func:`ripple_outputs`. A non-finite input or an ``R_b`` that is no
        rotation is a ``ValueError`` naming it."""
        ins = {
            k: np.ascontiguousarray(v, dtype=float)
            for k, v in zip(INPUTS, (tau_cmd, enc, gyro, R_b, omega_b), strict=True)
        }
        for name, size in zip(INPUTS, (self.n, self.n, 3, 9, 3), strict=True):
            if ins[name].size != size:
                raise ValueError(f"input '{name}' of the ripple canceller needs {size} values, got {ins[name].size}")
        tau = np.empty(self.n)
        st = lib.bb_ripple_update(
            self.model.ref,
            ctypes.byref(self.c),
            self.state.ctypes.data,
            *(ins[k].ctypes.data for k in INPUTS),
            float(h),
            tau.ctypes.data,
            self.y.ctypes.data,
        )
        if st & RIP_INPUT_NONFINITE:
            bad = next(k for k, v in ins.items() if not np.all(np.isfinite(v)))
            raise ValueError(f"input '{bad}' of the ripple canceller is not finite: {ins[bad].tolist()}")
        if st & RIP_NOT_ROTATION:
            raise ValueError(f"input 'R_b' is not a rotation (R^T R = I to 1e-6, det > 0): {ins['R_b'].tolist()}")
        if st:
            raise FloatingPointError("the ripple canceller's estimate became non-finite")
        return tau
