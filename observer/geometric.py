r"""Geometric observers (chapter 6): the global observer on SO(3) (6-25) and the ballbot observer.

Both run as sampled systems. At each sample :math:`t_k` the observer first *predicts* its state
from :math:`t_{k-1}` with its own model (the plant library's equations and RKMK4 integrator,
with the observer's parameter set and the torque held since :math:`t_{k-1}`), then *corrects* it
with the measurements at :math:`t_k` over one sample period h (a Lie–Trotter splitting of the
continuous observer). A correct model is then reproduced exactly: the true state is a fixed point.

Measurements: :math:`R_y` from acc/mag (:mod:`observer.attitude`), :math:`\omega_y = R_y\,\text{gyro}`
(6-17), encoders :math:`\varphi_y`. Errors (inertial frame): :math:`R_e = R_y^T\hat R`,
:math:`e_R = \tfrac12(R_e - R_e^T)^\vee`, :math:`e_{\omega_b} = \hat\omega_b - \omega_y`,
:math:`e_\varphi = \hat\varphi - \varphi_y`.

Derived ballbot observer (``form = "derived"``; docs/observer.md gives the derivation from the
Lyapunov function (6-34)-(6-36)):

.. math::
    \dot{\hat R} &= (\hat\omega_b - \alpha L_2 \hat R e_R)^\sim \hat R \\
    \dot{\hat\omega}_b &= f_b(\hat x, \tau) - L_1 e_{\omega_b} - \alpha \hat R e_R \\
    \dot{\hat\omega}_s &= f_s(\hat x, \tau) - L_3 \hat R C^{-1} L_4 e_\varphi \\
    \dot{\hat\varphi} &= C \hat R^T(\hat\omega_s - \hat\omega_b) - L_4 e_\varphi, \qquad
    C = \tfrac{r_s}{r_w} W^T

(the encoder relation of the errata). ``form = "printed"`` implements (6-50) exactly as printed
(body-frame :math:`R^T e_\omega` beside inertial terms, :math:`-e_R` without :math:`\hat R`,
the measured :math:`R_y` for the true R, and :math:`\dot{\hat\varphi} = C\hat R^T\hat\omega_s`);
it does not converge from the 6-3-1 start (tested). ``kind = "so3"`` is the observer (6-25) for
the 3D pendulum (the body on a held ball): the body equations above without the sphere, with
``form = "printed"`` dropping the :math:`-\alpha\hat R e_R` term as (6-25) does.

Position and ball velocity are dead-reckoned from :math:`\hat\omega_s` (not observable).
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import numpy as np

from plant import BallbotParams
from plant._core import as_c, state_layout
from plant.params import check_finite, check_one_of, check_positive, param
from plant.signals import Layout, Signal
from plant.system import DEFAULT_H_INT, MAX_SUBSTEPS
from plant.warn import WarnsOnce

from ._core import OBS_FALLBACK, CObserverParams, lib
from .attitude import calibration_triad
from .prediction import check_prediction, prediction_model, state_signals

__all__ = ["ObserverGains", "GeometricObserver", "OBSERVER_DIAGNOSTICS", "KINDS", "FORMS"]

KINDS = ("ballbot", "so3")
FORMS = ("derived", "printed")


@dataclass(frozen=True)
class ObserverGains:
    """Observer structure and gains; defaults are section 6-3-1's (L1 = 10, alpha = 20, L2 = I,
    L3 = 10 I, L4 = 20 I); the calibration readings default to the plant's default field."""

    kind: str = param("ballbot", "-", "ballbot (section 6-3) or so3 (the 3D pendulum observer of 6-2)")
    form: str = param("derived", "-", "derived (consistent frames) or printed (the equations as printed)")
    alpha_obs: float = param(20.0, "1/s2", "attitude gain alpha of (6-19)/(6-35)")
    L1: tuple = param((10.0, 10.0, 10.0), "1/s", "body-rate gain L1, diagonal")
    L2: tuple = param((1.0, 1.0, 1.0), "s", "attitude gain L2, diagonal")
    L3: tuple = param((10.0, 10.0, 10.0), "1/s", "sphere-rate gain L3, diagonal")
    L4: tuple = param((20.0, 20.0, 20.0), "1/s", "encoder gain L4, diagonal")
    acc_cal: tuple = param((0.0, 0.0, 1.0), "1", "accelerometer reading at R_b = I (calibration, 6-16)")
    mag_cal: tuple = param((0.39, 0.0, -0.92), "1", "magnetometer reading at R_b = I (calibration, 6-16)")
    theta_hat0: tuple = param((0.0, 0.0, 0.0), "rad", "initial estimate R_hat(0) = Rz Ry Rx (default I)")
    init_from_measurement: bool = param(
        False, "-", "start from the first sample: R_hat = R_y, omega_hat_b = omega_y, phi_hat = phi_y"
    )

    def validate(self) -> ObserverGains:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        check_one_of(self, "kind", KINDS)
        check_one_of(self, "form", FORMS)
        check_finite(self)
        check_positive(self, "alpha_obs", "L1", "L2", "L3", "L4")
        calibration_triad(self.acc_cal, self.mag_cal)
        return self


#: diagnostics after the standard state outputs (the C kernel's ``diag`` array)
OBSERVER_DIAGNOSTICS = Layout(
    Signal("e_R", (3,), "1", "attitude error e_R of R_y^T R_hat"),
    Signal("e_omega_b", (3,), "rad/s", "body-rate error omega_hat - omega_y (inertial)"),
    Signal("e_phi", (3,), "rad", "encoder error phi_hat - phi_y, per wheel"),
    Signal("V", (), "1/s2", "measurable Lyapunov value alpha phi(R_e) + |e_omega_b|^2/2 [+ |e_phi|^2/2] (6-19, 6-34)"),
    Signal("att_angle", (), "rad", "rotation angle between R_hat and the measured R_y"),
)
#: the observer's state: the plant's state array for three wheels
STATE = state_layout(3)


class GeometricObserver(WarnsOnce):
    """Sampled geometric observer; :meth:`update` takes one sample of the sensors.

    Parameters
    ----------
    gains : ObserverGains
    model : BallbotParams
        The observer's model of the robot (its own parameter set).
    use_friction : bool
        Keep the model's friction in the prediction (default: friction left out).
    h_int : float
        Internal step of the prediction (as the plant's ``h_int``).
    """

    def __init__(
        self, gains=ObserverGains(), model=BallbotParams(), use_friction=False, h_int=DEFAULT_H_INT, warn=None
    ):
        self.gains = gains.validate()
        if not (math.isfinite(h_int) and h_int > 0):
            raise ValueError(f"parameter 'h_int' must be > 0 and finite, got {h_int!r}")
        self.model = prediction_model(model, use_friction, fixed_ball=gains.kind == "so3")
        self.h_int = float(h_int)
        self.init_warnings(warn, "ballbot.observer")
        g = self.gains
        self._c = CObserverParams(
            kind=KINDS.index(g.kind),
            form=FORMS.index(g.form),
            alpha=g.alpha_obs,
            L1=tuple(g.L1),
            L2=tuple(g.L2),
            L3=tuple(g.L3),
            L4=tuple(g.L4),
            h_int=self.h_int,
            init_from_measurement=int(g.init_from_measurement),
            max_substeps=MAX_SUBSTEPS,
        )
        # the calibration readings were checked by gains.validate() (calibration_triad): 1 or a singular C
        if (
            lib.bb_observer_setup(self.model.ref, as_c(g.acc_cal).ctypes, as_c(g.mag_cal).ctypes, ctypes.byref(self._c))
            != 1
        ):
            raise ValueError("the observer model's encoder map C = (r_s/r_w) W^T is singular")
        self.reset()

    def _matrix(self, name) -> np.ndarray:
        return np.array(getattr(self._c, name)).reshape(3, 3)

    @property
    def C(self) -> np.ndarray:
        """The encoder map C = (r_s/r_w) W^T (errata to (6-9)), (3, 3)."""
        return self._matrix("C")

    @property
    def C_inv(self) -> np.ndarray:
        """C^-1, (3, 3)."""
        return self._matrix("C_inv")

    @property
    def M0(self) -> np.ndarray:
        """The calibration triad M(0) of (6-16), (3, 3)."""
        return self._matrix("M0")

    def reset(self) -> None:
        """Back to the initial estimate (R_hat from ``theta_hat0``, zero rates and angles)."""
        self.x, self.R_y = np.empty(STATE.size), np.empty((3, 3))
        #: started (a first sample was taken), correcting, attitude fallback this sample (BB_OBS_*)
        self.flags = np.empty(3, dtype=np.int32)
        lib.bb_observer_reset(as_c(self.gains.theta_hat0).ctypes, self.x.ctypes, self.R_y.ctypes, self.flags.ctypes)
        self.warned = set()
        self.diag = np.zeros(OBSERVER_DIAGNOSTICS.size)

    @property
    def fallback(self) -> bool:
        """True when this sample's accelerometer and magnetometer gave no attitude."""
        return bool(self.flags[OBS_FALLBACK])

    @property
    def R_hat(self) -> np.ndarray:
        """The attitude estimate, a (3, 3) view of the state."""
        return STATE.split(self.x)["R_b"]

    def state_outputs(self) -> np.ndarray:
        """The standard state signals (:data:`plant.system.STATE_SIGNALS`) of the estimate."""
        return state_signals(self.model, self.x)

    def update(self, gyro, acc, mag, enc, tau=(0.0, 0.0, 0.0), tau_dist=(0.0, 0.0, 0.0), h=1e-3) -> None:
        """One sample: predict over the last period with the held ``tau`` (N m, per wheel) and
        ``tau_dist`` (N m, inertial), then correct with the readings (standard sensor signals);
        the C kernel's ``bb_observer_update`` (observer/csrc), as in the GeometricObserver FMU."""
        tau, tau_dist = as_c(tau), as_c(tau_dist)
        status = lib.bb_observer_update(
            self.model.ref,
            ctypes.byref(self._c),
            self.x.ctypes,
            self.R_y.ctypes,
            self.flags.ctypes,
            as_c(gyro).ctypes,
            as_c(acc).ctypes,
            as_c(mag).ctypes,
            as_c(enc).ctypes,
            tau.ctypes,
            tau_dist.ctypes,
            float(h),
            self.diag.ctypes,
        )
        check_prediction(status, tau.tolist(), tau_dist.tolist(), self.h_int, h)
        if self.fallback:
            self.warn_once(
                "fallback",
                "accelerometer and magnetometer readings are zero or parallel: keeping the last "
                "good attitude (flag attitude_fallback)",
            )
