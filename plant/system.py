"""The ballbot plant as a system with named inputs, outputs and parameters (Drake-like).

The FMU in ``fmus/ballbot_plant.py`` is a thin adapter over :class:`BallbotPlant`; the names
below are the project's standard signal names (README, "Signals").
"""
from __future__ import annotations

import logging

import numpy as np

from . import dynamics as dyn
from .model import BallbotModel
from .params import BallbotParams, InitialState, SensorParams
from .sensors import N_NOISE, fill_outputs
from .so3 import rot_from_theta

__all__ = ["BallbotPlant", "INPUTS", "OUTPUTS", "STATE_SIGNALS", "DEFAULT_H_INT"]

#: default internal integration step (s); see docs/benchmarks.md for accuracy and speed
DEFAULT_H_INT = 1e-3


def _vec(name, n, unit, doc):
    return [(f"{name}[{i + 1}]", unit, f"{doc}, component {i + 1}") for i in range(n)]


def _mat(name, doc):
    return [(f"{name}[{i + 1},{j + 1}]", "1", f"{doc}, row {i + 1} column {j + 1}")
            for i in range(3) for j in range(3)]


#: inputs: (name, unit, description)
INPUTS = (_vec("tau", 3, "N.m", "motor torque of wheel")
          + _vec("tau_dist", 3, "N.m", "disturbance torque on the body, inertial frame"))

#: real-valued outputs in the order of :attr:`BallbotPlant.y`; ``fallen`` is separate (Boolean)
OUTPUTS = (_mat("R_b", "body attitude (body to inertial)")
           + _mat("R_s", "sphere attitude (sphere to inertial)")
           + _vec("omega_b", 3, "rad/s", "body angular velocity, inertial frame")
           + _vec("omega_s", 3, "rad/s", "sphere angular velocity, inertial frame")
           + _vec("p", 2, "m", "ball-centre position, inertial frame")
           + _vec("v", 2, "m/s", "ball-centre velocity, inertial frame")
           + _vec("b3", 3, "1", "body z axis, third column of R_b")
           + _vec("gyro", 3, "rad/s", "gyroscope, body frame")
           + _vec("acc", 3, "1", "normalised accelerometer, body frame")
           + _vec("mag", 3, "1", "normalised magnetometer, body frame")
           + _vec("enc", 3, "rad", "wheel encoder angle relative to the body")
           + [("energy", "J", "total energy (kinetic + m_b g l b3z)")])
OUTPUT_INDEX = {name: i for i, (name, _, _) in enumerate(OUTPUTS)}
#: the standard state signals that observers estimate and controllers read
STATE_SIGNALS = [o for o in OUTPUTS if o[0].split("[")[0] in ("R_b", "omega_b", "omega_s", "p", "v", "b3")]


class BallbotPlant:
    r"""The coordinate-free 3D ballbot (chapter 4) with its sensors (section 6-1).

    State: :math:`R_s, R_b \in SO(3)`, ball position :math:`p`, :math:`\omega_s, \omega_b`
    (inertial) and the wheel angles :math:`\varphi`. Inputs are held constant over each
    :meth:`advance` (zero-order hold) and integrated by RKMK4 with internal step ``h_int``.

    Parameters
    ----------
    params, sensors, initial
        Validated parameter sets (``ValueError`` naming the parameter at fault).
    h_int : float
        Maximum internal step (s).
    wheels : tuple of (n, 3) arrays, optional
        ``(r_hat, u_hat)`` of a general wheel layout (body frame); default: three omni-wheels
        at ``params.alpha``.
    fixed_ball : bool
        The 3D pendulum of (6-31): the ball is held, only ``tau_dist`` acts on the body.
    warn : callable, optional
        Receives one-time warnings (fallen body, torque saturation); default ``logging``.
    """

    input_names = tuple(n for n, _, _ in INPUTS)
    output_names = tuple(n for n, _, _ in OUTPUTS) + ("fallen",)

    def __init__(self, params=BallbotParams(), sensors=SensorParams(), initial=InitialState(),
                 h_int=DEFAULT_H_INT, warn=None, wheels=None, fixed_ball=False):
        if not (np.isfinite(h_int) and h_int > 0):
            raise ValueError(f"parameter 'h_int' must be > 0 and finite, got {h_int!r}")
        self.model = BallbotModel(params, *(wheels or (None, None)), fixed_ball=fixed_ball)
        self.sensors = sensors.validate()
        self.initial = initial.validate()
        self.h_int = float(h_int)
        self._warn = warn or logging.getLogger("ballbot.plant").warning
        s = self.sensors
        self._bias = np.concatenate([s.gyro_bias, s.acc_bias, s.mag_bias, s.enc_bias]).astype(float)
        self._sigma = np.array([s.gyro_noise, s.acc_noise, s.mag_noise, s.enc_noise])
        self._m_hat = np.asarray(s.mag_field, dtype=float) / np.linalg.norm(s.mag_field)
        self.y = np.zeros(len(OUTPUTS))
        self._no_noise = np.zeros(N_NOISE)
        self.reset()

    # --- state ---------------------------------------------------------------------------
    def reset(self):
        """Return to the initial state and reseed the noise generator."""
        ini = self.initial
        x = np.zeros(dyn.X_PHI + self.model.n_wheels)
        x[dyn.X_RS:dyn.X_RS + 9] = np.eye(3).ravel()
        x[dyn.X_RB:dyn.X_RB + 9] = rot_from_theta(np.asarray(ini.theta0, dtype=float)).ravel()
        x[dyn.X_P:dyn.X_P + 2] = ini.p0
        x[dyn.X_WS:dyn.X_WS + 3] = ini.omega_s0
        x[dyn.X_WB:dyn.X_WB + 3] = ini.omega_b0
        self.x = x
        self.t = 0.0
        self.rng = np.random.default_rng(self.sensors.seed)
        self.warned = set()
        self._update_outputs()

    @property
    def R_b(self):
        return self.x[dyn.X_RB:dyn.X_RB + 9].reshape(3, 3)

    @property
    def R_s(self):
        return self.x[dyn.X_RS:dyn.X_RS + 9].reshape(3, 3)

    @property
    def omega_s(self):
        return self.x[dyn.X_WS:dyn.X_WS + 3]

    @property
    def omega_b(self):
        return self.x[dyn.X_WB:dyn.X_WB + 3]

    @property
    def phi(self):
        return self.x[dyn.X_PHI:]

    @property
    def fallen(self):
        """True while the body is below horizontal (:math:`b_{3,z} < 0`)."""
        return bool(self.x[dyn.X_RB + 8] < 0.0)

    def output(self, name):
        """Value of one output by its standard name."""
        return self.fallen if name == "fallen" else float(self.y[OUTPUT_INDEX[name]])

    # --- simulation ------------------------------------------------------------------------
    def advance(self, h, tau=(0.0, 0.0, 0.0), tau_dist=(0.0, 0.0, 0.0)):
        """Integrate over ``h`` seconds with ``tau`` (N m, per wheel) and ``tau_dist`` (N m,
        inertial) held constant.

        Raises
        ------
        ValueError
            For a non-finite input or a non-positive step; the state is left unchanged.
        FloatingPointError
            If the integration produced a non-finite state (the state is left unchanged).
        """
        if not (h > 0 and np.isfinite(h)):
            raise ValueError(f"step size must be > 0 and finite, got {h!r}")
        tau = np.asarray(tau, dtype=float)
        tau_dist = np.asarray(tau_dist, dtype=float)
        status, x = dyn.advance(self.model.P, self.model.W, self.x, tau, tau_dist, float(h),
                                self.h_int, self.model.params.tau_max)
        if status & (dyn.ST_TAU_NONFINITE | dyn.ST_DIST_NONFINITE):
            name = "tau" if status & dyn.ST_TAU_NONFINITE else "tau_dist"
            bad = tau if name == "tau" else tau_dist
            raise ValueError(f"input '{name}' is not finite: {bad.tolist()} at t = {self.t:.6g} s")
        if status & dyn.ST_STATE_NONFINITE:
            raise FloatingPointError(f"the plant state became non-finite during [{self.t:.6g}, "
                                     f"{self.t + h:.6g}] s; reduce h_int or check the inputs")
        if status & dyn.ST_SATURATED:
            self._warn_once("tau_max", f"motor torque {tau.tolist()} N.m saturated at tau_max = "
                                       f"{self.model.params.tau_max} N.m (t = {self.t:.6g} s; warned once)")
        self.x = x
        self.t += h
        self._update_outputs()
        if self.x[dyn.X_RB + 8] < 0.0:
            self._warn_once("fallen", f"the body is below horizontal (b3z = {self.x[dyn.X_RB + 8]:.3f}) "
                                      f"at t = {self.t:.6g} s")

    def _warn_once(self, key, msg):
        if key not in self.warned:
            self.warned.add(key)
            self._warn(msg)

    def _update_outputs(self):
        z = self.rng.standard_normal(N_NOISE) if self.sensors.noisy else self._no_noise
        fill_outputs(self.model.P, self.x, self._m_hat, self._bias, self._sigma,
                     self.sensors.enc_quantum, z, self.y)
