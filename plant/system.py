"""The ballbot plant as a system with named inputs, outputs and parameters (Drake-like).

The FMU in ``fmus/ballbot_plant.py`` is a thin adapter over :class:`BallbotPlant`; the names
below are the project's standard signal names (README, "Signals").
"""

from __future__ import annotations

import ctypes
import logging
import math

import numpy as np

from . import _core
from ._core import lib
from .model import BallbotModel
from .params import BallbotParams, InitialState, SensorParams

__all__ = ["BallbotPlant", "INPUTS", "OUTPUTS", "STATE_SIGNALS", "DEFAULT_H_INT"]

#: default internal integration step (s); see docs/benchmarks.md for accuracy and speed
DEFAULT_H_INT = 1e-3
#: most internal steps in one advance: a smaller h_int for the step is an error, not a hang
MAX_SUBSTEPS = 100_000


def _vec(name, n, unit, doc):
    return [(f"{name}[{i + 1}]", unit, f"{doc}, component {i + 1}") for i in range(n)]


def _mat(name, doc):
    return [(f"{name}[{i + 1},{j + 1}]", "1", f"{doc}, row {i + 1} column {j + 1}") for i in range(3) for j in range(3)]


#: inputs: (name, unit, description)
INPUTS = _vec("tau", 3, "N.m", "motor torque of wheel") + _vec(
    "tau_dist", 3, "N.m", "disturbance torque on the body, inertial frame"
)

#: real-valued outputs in the order of :attr:`BallbotPlant.y`; ``fallen`` is separate (Boolean)
OUTPUTS = (
    _mat("R_b", "body attitude (body to inertial)")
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
    + [("energy", "J", "total energy (kinetic + m_b g l b3z)")]
)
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

    output_names = tuple(n for n, _, _ in OUTPUTS) + ("fallen",)

    def __init__(
        self,
        params=BallbotParams(),
        sensors=SensorParams(),
        initial=InitialState(),
        h_int=DEFAULT_H_INT,
        warn=None,
        wheels=None,
        fixed_ball=False,
    ):
        if not (np.isfinite(h_int) and h_int > 0):
            raise ValueError(f"parameter 'h_int' must be > 0 and finite, got {h_int!r}")
        r_hat, u_hat = wheels or (None, None)
        self.model = BallbotModel(params, r_hat, u_hat, fixed_ball=fixed_ball)
        self.sensors = sensors.validate()
        self.initial = initial.validate()
        self.h_int = float(h_int)
        self._warn = warn or logging.getLogger("ballbot.plant").warning
        n = self.model.n_wheels
        self._c_sensors = _core.CSensors()
        s = self.sensors
        bias = np.concatenate([s.bias(), np.zeros(max(0, n - 3))])
        lib.bb_sensors_init(
            ctypes.byref(self._c_sensors),
            n,
            bias.ctypes.data,
            s.sigma().ctypes,
            float(s.enc_quantum),
            np.asarray(s.mag_field, float).ctypes,
        )
        self.y = np.zeros(41 + n)
        self.reset()

    # --- state ---------------------------------------------------------------------------
    def reset(self):
        """Return to the initial state and reseed the noise generator."""
        ini = self.initial
        self.x = self.model.initial_state(ini.theta0, ini.omega_b0, ini.omega_s0, ini.p0)
        self.t = 0.0
        #: state of the sensor-noise generator (xoshiro256**, four 64-bit words)
        self.rng = np.zeros(4, dtype=np.uint64)
        lib.bb_rng_seed(self.rng.ctypes.data, int(self.sensors.seed))
        self.warned = set()
        self._bind()
        self._update_outputs()

    def _bind(self):
        """Addresses of the arrays the C core reads and writes (x, y, inputs, noise state)."""
        self._u = np.zeros(self.model.n_wheels + 3)  # tau, tau_dist as handed to the core
        self._p = (
            self.model.ref,
            self.x.ctypes.data,
            self._u.ctypes.data,
            self._u[self.model.n_wheels :].ctypes.data,
            ctypes.addressof(self._c_sensors),
            self.rng.ctypes.data,
            self.y.ctypes.data,
        )

    def __getstate__(self):
        state = {k: v for k, v in self.__dict__.items() if k not in ("_p", "_u")}
        state["_c_sensors"] = bytes(self._c_sensors)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._c_sensors = _core.CSensors.from_buffer_copy(state["_c_sensors"])
        self._bind()

    @property
    def R_b(self):
        return self.x[_core.X_RB : _core.X_RB + 9].reshape(3, 3)

    @property
    def R_s(self):
        return self.x[_core.X_RS : _core.X_RS + 9].reshape(3, 3)

    @property
    def omega_s(self):
        return self.x[_core.X_WS : _core.X_WS + 3]

    @property
    def omega_b(self):
        return self.x[_core.X_WB : _core.X_WB + 3]

    @property
    def phi(self):
        return self.x[_core.X_PHI :]

    @property
    def fallen(self):
        """True while the body is below horizontal (:math:`b_{3,z} < 0`)."""
        return bool(self.x[_core.X_RB + 8] < 0.0)

    def output(self, name):
        """Value of one output by its standard name."""
        return self.fallen if name == "fallen" else float(self.y[OUTPUT_INDEX[name]])

    # --- simulation ------------------------------------------------------------------------
    def advance(self, h, tau=(0.0, 0.0, 0.0), tau_dist=(0.0, 0.0, 0.0)):
        """Integrate over ``h`` seconds with ``tau`` (N m, per wheel) and ``tau_dist`` (N m,
        inertial) held constant, in RKMK4 steps no longer than ``h_int``.

        Raises
        ------
        ValueError
            For a non-finite input, a non-positive step, or a step needing more than
            :data:`MAX_SUBSTEPS` internal steps; the state is left unchanged.
        FloatingPointError
            If the integration produced a non-finite state (the state is left unchanged).
        """
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"step size must be > 0 and finite, got {h!r}")
        n, u = self.model.n_wheels, self._u
        if len(tau) != n or len(tau_dist) != 3:
            raise ValueError(f"input 'tau' needs {n} and 'tau_dist' 3 values, got {list(tau)} and {list(tau_dist)}")
        u[:n], u[n:] = tau, tau_dist
        model, x, pu, pd, _, _, _ = self._p
        status = lib.bb_advance(model, x, pu, pd, float(h), self.h_int, MAX_SUBSTEPS)
        tau, tau_dist = u[:n], u[n:]
        if status & (_core.ST_TAU_NONFINITE | _core.ST_DIST_NONFINITE):
            name = "tau" if status & _core.ST_TAU_NONFINITE else "tau_dist"
            bad = tau if name == "tau" else tau_dist
            raise ValueError(f"input '{name}' is not finite: {bad.tolist()} at t = {self.t:.6g} s")
        if status & _core.ST_TOO_MANY_SUBSTEPS:
            raise ValueError(
                f"parameter 'h_int' = {self.h_int:g} s would take more than {MAX_SUBSTEPS} "
                f"internal steps for the step of {h:g} s"
            )
        if status & _core.ST_STATE_NONFINITE:
            raise FloatingPointError(
                f"the plant state became non-finite during [{self.t:.6g}, "
                f"{self.t + h:.6g}] s; reduce h_int or check the inputs"
            )
        if status & _core.ST_SATURATED:
            self._warn_once(
                "tau_max",
                f"motor torque {tau.tolist()} N.m saturated at tau_max = "
                f"{self.model.params.tau_max} N.m (t = {self.t:.6g} s; warned once)",
            )
        self.t += h
        self._update_outputs()
        if self.x[_core.X_RB + 8] < 0.0:
            self._warn_once(
                "fallen", f"the body is below horizontal (b3z = {self.x[_core.X_RB + 8]:.3f}) at t = {self.t:.6g} s"
            )

    def _warn_once(self, key, msg):
        if key not in self.warned:
            self.warned.add(key)
            self._warn(msg)

    def _update_outputs(self):
        model, x, _, _, sensors, rng, y = self._p
        lib.bb_fill_outputs(model, sensors, rng, x, y)
