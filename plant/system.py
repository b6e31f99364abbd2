"""The ballbot plant as a system with named inputs, outputs and parameters (Drake-like).

The FMU in ``fmus/ballbot_plant.py`` is a thin adapter over :class:`BallbotPlant`; the names
below are the project's standard signal names (README, "Signals").
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from . import _core
from ._core import lib
from .model import BallbotModel
from .params import BallbotParams, InitialState, SensorParams
from .signals import Layout, Signal
from .warn import WarnsOnce

__all__ = [
    "BallbotPlant",
    "INPUTS",
    "OUTPUTS",
    "STATE_SIGNALS",
    "CONTROLLER_STATE",
    "DEFAULT_H_INT",
    "plant_inputs",
    "plant_outputs",
    "sensor_layout",
]

#: default internal integration step (s); see docs/benchmarks.md for accuracy and speed
DEFAULT_H_INT = 1e-3
#: most internal steps in one advance: a smaller h_int for the step is an error, not a hang
#: (``BB_MAX_SUBSTEPS`` of ballbot.h, read from the library)
MAX_SUBSTEPS = _core.MAX_SUBSTEPS


def plant_inputs(n_wheels: int = 3) -> Layout:
    """Real inputs of the plant (the C core's ``tau``, then ``tau_dist``)."""
    return Layout(
        Signal("tau", (n_wheels,), "N.m", "motor torque of wheel"),
        Signal("tau_dist", (3,), "N.m", "disturbance torque on the body, inertial frame"),
    )


def plant_outputs(n_wheels: int = 3) -> Layout:
    """Real outputs of the plant in the order of :attr:`BallbotPlant.y` (the C core's
    ``bb_fill_outputs``); ``fallen`` is separate (Boolean)."""
    state = _core.state_layout(n_wheels).select("R_b", "R_s", "omega_b", "omega_s", "p")
    return Layout(
        *state.signals,
        Signal("v", (2,), "m/s", "ball-centre velocity, inertial frame"),
        Signal("b3", (3,), "1", "body z axis, third column of R_b"),
        Signal("gyro", (3,), "rad/s", "gyroscope, body frame"),
        Signal("acc", (3,), "1", "normalised accelerometer, body frame"),
        Signal("mag", (3,), "1", "normalised magnetometer, body frame"),
        Signal("enc", (n_wheels,), "rad", "wheel encoder angle relative to the body"),
        Signal("energy", (), "J", "total energy (kinetic + m_b g l b3z)"),
    )


#: the three-wheel robot's inputs and outputs (the BallbotPlant FMU's)
INPUTS, OUTPUTS = plant_inputs(), plant_outputs()
#: the standard state signals that observers estimate and controllers read
STATE_SIGNALS = OUTPUTS.select("R_b", "omega_b", "omega_s", "p", "v", "b3")
#: what a controller reads of the state (b3 is the last column of R_b)
CONTROLLER_STATE = STATE_SIGNALS.select("R_b", "omega_b", "omega_s", "p", "v")


def sensor_layout(n_wheels: int = 3) -> Layout:
    """The sensor readings an observer reads: gyro, acc, mag and one encoder per wheel."""
    return plant_outputs(n_wheels).select("gyro", "acc", "mag", "enc")


class BallbotPlant(WarnsOnce):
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
        self.sensors = sensors.for_wheels(self.model.n_wheels).validate()
        self.initial = initial.validate()
        self.h_int = float(h_int)
        self.init_warnings(warn, "ballbot.plant")
        n = self.model.n_wheels
        self._c_sensors = _core.CSensors()
        s = self.sensors
        bias = s.bias()
        lib.bb_sensors_init(
            ctypes.byref(self._c_sensors),
            n,
            bias.ctypes.data,
            s.sigma().ctypes,
            float(s.enc_quantum),
            np.asarray(s.mag_field, float).ctypes,
        )
        #: layouts of the state array ``x`` and the output array ``y`` for this wheel count
        self.state_layout, self.output_layout = _core.state_layout(n), plant_outputs(n)
        self.y = np.zeros(self.output_layout.size)
        self.reset()

    # --- state ---------------------------------------------------------------------------
    def reset(self) -> None:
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

    def state(self) -> dict[str, np.ndarray]:
        """Views of the state array by name: ``R_s``, ``R_b`` (3, 3), ``p``, ``omega_s``,
        ``omega_b``, ``phi`` (one angle per wheel)."""
        return self.state_layout.split(self.x)

    @property
    def R_b(self) -> np.ndarray:
        """Body attitude (body to inertial), a (3, 3) view of the state."""
        return self.state()["R_b"]

    @property
    def R_s(self) -> np.ndarray:
        """Sphere attitude (sphere to inertial), a (3, 3) view of the state."""
        return self.state()["R_s"]

    @property
    def omega_s(self) -> np.ndarray:
        """Sphere angular velocity (rad/s, inertial), a view of the state."""
        return self.state()["omega_s"]

    @property
    def omega_b(self) -> np.ndarray:
        """Body angular velocity (rad/s, inertial), a view of the state."""
        return self.state()["omega_b"]

    @property
    def phi(self) -> np.ndarray:
        """Wheel angles relative to the body (rad), a view of the state."""
        return self.state()["phi"]

    @property
    def b3z(self) -> float:
        """Vertical component of the body axis, :math:`e_3^T R_b e_3`."""
        return float(self.R_b[2, 2])

    @property
    def fallen(self) -> bool:
        """True while the body is below horizontal (:math:`b_{3,z} < 0`)."""
        return self.b3z < 0.0

    def output(self, name: str) -> float | bool:
        """Value of one output by its standard scalar name (``"b3[3]"``, ``"fallen"``)."""
        return self.fallen if name == "fallen" else float(self.y[self.output_layout.index(name)])

    # --- simulation ------------------------------------------------------------------------
    def advance(self, h, tau=(0.0, 0.0, 0.0), tau_dist=(0.0, 0.0, 0.0)) -> None:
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
            self.warn_once(
                "tau_max",
                f"motor torque {tau.tolist()} N.m saturated at tau_max = "
                f"{self.model.params.tau_max} N.m (t = {self.t:.6g} s; warned once)",
            )
        self.t += h
        self._update_outputs()
        if self.fallen:
            self.warn_once("fallen", f"the body is below horizontal (b3z = {self.b3z:.3f}) at t = {self.t:.6g} s")

    def _update_outputs(self):
        model, x, _, _, sensors, rng, y = self._p
        lib.bb_fill_outputs(model, sensors, rng, x, y)
