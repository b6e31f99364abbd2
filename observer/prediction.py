"""The observers' prediction model: the plant library's model with the observer's own parameter
set, and the errors of one prediction step (shared by the geometric observer and the EKF)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from plant import BallbotModel, BallbotParams
from plant import _core as dyn
from plant._core import state_layout
from plant.system import MAX_SUBSTEPS, STATE_SIGNALS

__all__ = ["prediction_model", "check_prediction", "state_signals"]


def prediction_model(params: BallbotParams, use_friction: bool, fixed_ball: bool = False) -> BallbotModel:
    """The model an observer predicts with: ``params`` without torque limit and ripple (the
    observer knows the torque it is told), and without friction unless ``use_friction``."""
    if not use_friction:
        z = (0.0, 0.0, 0.0)
        params = replace(params, D_c1=z, D_v1=z, D_c2=z, D_v2=z)
    return BallbotModel(
        replace(params, ripple_amplitude=0.0, ripple_amplitude2=0.0, tau_max=0.0), fixed_ball=fixed_ball
    )


def check_prediction(status: int, tau, tau_dist, h_int: float, h: float) -> None:
    """Raise for the status bits of one prediction over ``h`` (s): ``ValueError`` naming a
    non-finite torque or a too small ``h_int``, ``FloatingPointError`` for a non-finite state."""
    if status & (dyn.ST_TAU_NONFINITE | dyn.ST_DIST_NONFINITE):
        raise ValueError(f"the observer's torque input is not finite: tau = {list(tau)}, tau_dist = {list(tau_dist)}")
    if status & dyn.ST_TOO_MANY_SUBSTEPS:
        raise ValueError(
            f"parameter 'h_int' = {h_int:g} s would take more than {MAX_SUBSTEPS} "
            f"internal steps for the period of {h:g} s"
        )
    if status & dyn.ST_STATE_NONFINITE:
        raise FloatingPointError("the observer's prediction became non-finite")


def state_signals(model: BallbotModel, x) -> np.ndarray:
    """The standard state signals (:data:`plant.system.STATE_SIGNALS`) of an estimate in the
    three-wheel state array ``x``: the ball velocity from omega_s by ``model``, b3 = R_b e3."""
    s = state_layout(3).split(x)
    R, ws = s["R_b"], s["omega_s"]
    return STATE_SIGNALS.pack(R_b=R, omega_b=s["omega_b"], omega_s=ws, p=s["p"], v=model.ball_velocity(ws), b3=R[:, 2])
