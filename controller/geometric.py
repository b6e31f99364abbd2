r"""Geometric attitude control (section 5-3) and the shape-space position planner (section 5-4).

Attitude laws (all vectors inertial), with :math:`\dot\omega_b = f_2 + g_2\tau` from the
controller's own :class:`plant.BallbotModel`:

- computed torque (5-11): :math:`\tau = g_2^{-1}(-f_2 + u)` with
  :math:`u = \dot\omega_d - k_p R_b e_R - K_d e_\omega` on SO(3) (5-12) or
  :math:`u = \dot\omega_d - k_p e_{b_3} - K_d e_\omega` on S^2 (5-19);
- sliding mode on SO(3) (5-44): :math:`S = \alpha e_R + R_b^T e_\omega` (5-32),
  :math:`\tau = g_2^{-1}(\dot\omega_d - R_b\alpha\dot e_R + \tilde\omega_b e_\omega - f_2
  - R_b(\eta\,\sigma(S) + kS))`;
- sliding mode on S^2 (5-56): :math:`S = \alpha e_{b_3} + e_\omega` (5-46),
  :math:`\tau = g_2^{-1}(\dot\omega_d - \alpha\dot e_{b_3} - f_2 - \eta\,\sigma(S) - kS)`;

with :math:`\sigma` = sgn or sat (boundary layer :math:`\Delta`), standard signs (errata).

Planner: :math:`\dot v_d = -C_p e_p - C_d e_v + \dot v_{traj}\,[- C_i\int e_p]` (5-63),
:math:`\dot\omega_{s,d} = [-\dot v_{d,y}, \dot v_{d,x}]/r_s` (5-67), saturated at
:math:`\|f(b_{3,max})\|` (5-76, 5-77), inverted through (5-70) by repeated first-order Taylor
steps (5-73, 5-74) on the upper half sphere (5-75); optional heading :math:`b_{1,d}` gives
:math:`R_d = [b_1', b_2', b_{3,d}]` with :math:`b_2' = b_{3,d}\times b_{1,d}/\|\cdot\|`,
:math:`b_1' = b_2'\times b_{3,d}` (errata). The planner gives no desired body rate:
:math:`\omega_d = \dot\omega_d = 0`.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import numpy as np

from plant import BallbotModel, BallbotParams
from plant.params import check_finite, check_one_of, check_positive, param
from plant.signals import Layout, Signal
from plant.system import CONTROLLER_STATE, plant_inputs
from plant.warn import WarnsOnce

from ._core import (
    GC_INPUT_NONFINITE,
    GC_NOT_ROTATION,
    GC_OUT_OF_DOMAIN,
    GC_OVERFLOW,
    GC_SATURATED,
    GC_ZEROED,
    CGeometricParams,
    lib,
)
from .reference import REFERENCE

__all__ = [
    "AttitudeGains",
    "PlannerParams",
    "GeometricController",
    "LAWS",
    "MANIFOLDS",
    "SWITCHINGS",
    "CONTROLLER_OUTPUTS",
    "KERNEL_INPUTS",
    "controller_outputs",
]

LAWS = ("computed-torque", "sliding-mode")
MANIFOLDS = ("SO3", "S2")
SWITCHINGS = ("sgn", "sat")


@dataclass(frozen=True)
class AttitudeGains:
    """Attitude law and gains; defaults are section 5-5-1's (k_p = 20, K_d = 10 I, alpha = 3,
    k = 30, eta = 0.1, Delta = 0.05)."""

    law: str = param("sliding-mode", "-", "computed-torque or sliding-mode")
    manifold: str = param("S2", "-", "SO3 (attitude with heading) or S2 (body axis only)")
    switching: str = param("sat", "-", "sliding-mode switching: sgn or sat (boundary layer Delta)")
    k_p: float = param(20.0, "1/s2", "computed torque: attitude gain k_p (5-12, 5-19)")
    K_d: tuple = param((10.0, 10.0, 10.0), "1/s", "computed torque: rate gain K_d, diagonal")
    alpha_S: float = param(
        3.0, "1/s", "sliding surface gain alpha (5-32, 5-46); named apart from the wheel angle alpha"
    )
    k: float = param(30.0, "1/s", "sliding mode: linear reaching gain k")
    eta: float = param(0.1, "rad/s2", "sliding mode: switching gain eta")
    Delta: float = param(0.05, "rad/s", "sliding mode: boundary layer width Delta of sat (5-58)")
    tau_sat: float = param(100.0, "N.m", "torque limit of the controller output (warned when hit)")

    def validate(self) -> AttitudeGains:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        for name, allowed in (("law", LAWS), ("manifold", MANIFOLDS), ("switching", SWITCHINGS)):
            check_one_of(self, name, allowed)
        check_finite(self)
        check_positive(self, "k_p", "K_d", "alpha_S", "k", "eta", "Delta", "tau_sat")
        return self


@dataclass(frozen=True)
class PlannerParams:
    """Shape-space position planner (section 5-4); defaults are section 5-5-4's C_p = 4, C_d = 2."""

    position_control: bool = param(
        False, "-", "false: hold R_d = I (b_d = e3); true: plan b_d from the position reference"
    )
    C_p: float = param(4.0, "1/s2", "position gain C_p (5-63)")
    C_d: float = param(2.0, "1/s", "velocity gain C_d (5-63)")
    C_i: float = param(0.0, "1/s3", "integral gain on the position error (beyond the thesis, section 8-1); 0 = off")
    max_tilt: float = param(math.pi / 4, "rad", "maximum tilt of b_d, sets omega_s_dot_max (5-76)")
    n_iter: int = param(10, "1", "maximum Taylor-inversion iterations of (5-74); stops earlier at a step below 1e-12")
    heading: tuple = param((1.0, 0.0, 0.0), "1", "desired heading b1_d for SO(3) tracking (inertial)")

    def validate(self) -> PlannerParams:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        check_finite(self)
        check_positive(self, "C_p", "C_d")
        if self.C_i < 0:
            raise ValueError(f"parameter 'C_i' must be >= 0, got {self.C_i!r}")
        if not 0 < self.max_tilt < math.pi / 2:
            raise ValueError(f"parameter 'max_tilt' must lie in (0, pi/2) rad, got {self.max_tilt!r}")
        if self.n_iter < 1:
            raise ValueError(f"parameter 'n_iter' must be >= 1, got {self.n_iter!r}")
        h = np.asarray(self.heading, dtype=float)
        if np.linalg.norm(h[:2]) == 0.0:
            raise ValueError("parameter 'heading' must have a horizontal component")
        return self


#: the C kernel's inputs of one sample (``BB_GC_IN`` of geometric_control.h), in its order
KERNEL_INPUTS = Layout(
    *CONTROLLER_STATE.select("R_b", "omega_s", "omega_b", "p", "v").signals,
    *REFERENCE.signals,
    Signal("dt", (), "s", "time since the last sample"),
)


def controller_outputs(n_wheels: int = 3) -> Layout:
    """Real outputs of the controller for ``n_wheels`` wheels, in the order of
    :attr:`GeometricController.y` (``BB_GC_OUT`` of geometric_control.h)."""
    return Layout(
        plant_inputs(n_wheels).signal("tau"),  # the plant's input
        Signal("b_d", (3,), "1", "desired body axis b_d"),
        Signal("e_att", (3,), "1", "attitude error e_R (SO3) or e_b3 (S2)"),
        Signal("e_omega", (3,), "rad/s", "rate error omega_b - omega_d (inertial)"),
        Signal("S", (3,), "rad/s", "sliding variable S (0 for computed torque)"),
        Signal("V1", (), "1", "error function phi(R_e) or phi(b3, b_d) (5-35, 5-49)"),
        Signal("V2", (), "1/s2", "sliding mode: S'S/2 (5-45); computed torque: k_p phi + e_w'e_w/2 (5-16, 5-23)"),
        Signal("omega_s_dot_d", (2,), "rad/s2", "planned sphere acceleration (5-77)"),
    )


#: the three-wheel controller's outputs (the GeometricController FMU's)
CONTROLLER_OUTPUTS = controller_outputs()
#: what GeometricController derives from its parameters again after a restore (not its state)
_DERIVED = ("_c", "_args", "_R_b", "outputs", "_tau", "_b_d")
_KERNEL_SIGNALS = tuple((n, KERNEL_INPUTS.slice(n)) for n in KERNEL_INPUTS.names if n != "dt")


class GeometricController(WarnsOnce):
    """Geometric attitude controller with the optional shape-space position planner.

    A sampled system: :meth:`update` takes the state and the reference at one sample and
    returns the torque to hold until the next sample. The model terms come from a
    :class:`plant.BallbotModel` built from ``model`` (the controller's own parameter set).

    Parameters
    ----------
    gains : AttitudeGains
    planner : PlannerParams
    model : BallbotParams
        The controller's model of the robot; mismatch with the plant is a different set.
    use_friction : bool
        Include the model's friction in f2 (the thesis' "known friction").
    warn : callable, optional
        Receives one-time warnings (domain of Lemma 1, torque saturation).
    wheels : tuple of (n, 3) arrays, optional
        ``(r_hat, u_hat)`` of the robot's wheel layout (see :func:`plant.omni_wheel_layout`);
        default: three omni-wheels at ``model.alpha``. With more than three wheels the torque is
        the least-norm solution of :math:`g_2\tau = u - f_2`.
    """

    def __init__(
        self,
        gains=AttitudeGains(),
        planner=PlannerParams(),
        model=BallbotParams(),
        use_friction=False,
        warn=None,
        wheels=None,
    ):
        self.gains = gains.validate()
        self.planner = planner.validate()
        r_hat, u_hat = wheels or (None, None)
        self.model = BallbotModel(model, r_hat, u_hat)
        self.use_friction = bool(use_friction)
        self.init_warnings(warn, "ballbot.controller")
        self._in = np.zeros(KERNEL_INPUTS.size)
        self.reset()

    def _c_params(self):
        """The law, gains and planner as the C kernel's ``bb_geometric_params``, completed by it
        (unit heading, the limit of (5-76))."""
        g, pl = self.gains, self.planner
        c = CGeometricParams(
            law=LAWS.index(g.law),
            manifold=MANIFOLDS.index(g.manifold),
            switching=SWITCHINGS.index(g.switching),
            use_friction=int(self.use_friction),
            position_control=int(pl.position_control),
            n_iter=pl.n_iter,
            k_p=g.k_p,
            K_d=tuple(g.K_d),
            alpha=g.alpha_S,
            k=g.k,
            eta=g.eta,
            Delta=g.Delta,
            C_p=pl.C_p,
            C_d=pl.C_d,
            C_i=pl.C_i,
            heading=tuple(pl.heading),
        )
        lib.bb_geometric_prepare(self.model.ref, pl.max_tilt, ctypes.byref(c))
        return c

    @property
    def omega_s_dot_max(self) -> float:
        """The maximum sphere acceleration of (5-76), |f(b3_max)| with b3_max at max_tilt (rad/s2)."""
        return self._c.omega_s_dot_max

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in _DERIVED}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind()

    def reset(self) -> None:
        """Clear the integral state, the flags and the one-time warnings."""
        self.integral = np.zeros(2)
        self.y = np.zeros(controller_outputs(self.model.n_wheels).size)
        self.saturated = False
        self.out_of_domain = False
        self.warned = set()
        self._bind()
        self.y[self._b_d] = (0.0, 0.0, 1.0)  # before the first sample: no torque, b_d = e3

    def _bind(self):
        """The C parameter struct and the addresses of the arrays the kernel reads and writes."""
        self._c = self._c_params()
        #: layout of :attr:`y` for this robot's wheel count, and its torque and b_d slices
        self.outputs = controller_outputs(self.model.n_wheels)
        self._tau, self._b_d = self.outputs.slice("tau"), self.outputs.slice("b_d")
        self._R_b = KERNEL_INPUTS.split(self._in)["R_b"]  # (3, 3) view of the attitude input
        self._args = (
            self.model.ref,
            ctypes.addressof(self._c),
            ctypes.c_double(self.gains.tau_sat),
            self._in.ctypes.data,
            self.integral.ctypes.data,
            self.y.ctypes.data,
        )

    def desired_attitude(self, b3d) -> np.ndarray:
        """R_d = [b1', b2', b3_d] from the heading b1_d (section 5-4, errata)."""
        Rd = np.empty((3, 3))
        lib.bb_attitude_from_axis(
            np.ascontiguousarray(b3d, dtype=float).ctypes, ctypes.byref(self._c.heading), Rd.ctypes
        )
        return Rd

    def update(
        self,
        R_b,
        omega_b,
        omega_s,
        p=(0.0, 0.0),
        v=(0.0, 0.0),
        p_ref=(0.0, 0.0),
        v_ref=(0.0, 0.0),
        a_ref=(0.0, 0.0),
        dt=1e-3,
    ) -> np.ndarray:
        """One sample: returns the motor torques (N m) and fills :attr:`y` (diagnostics).

        The planner (5-63)-(5-77) gives b_d from the position reference (if ``position_control``),
        the attitude law the torque; both in one call of the C kernel (controller/csrc).
        The edges of the law's domain are the C kernel's (``bb_geometric_sample``): outside the
        domain of Lemma 1 (b3z <= 0) the law is still evaluated but the flag ``out_of_domain`` is
        raised with a warning; there a non-finite torque (g2 singular) becomes zero, and any torque
        beyond ``tau_sat`` is clipped (the torque reported in the warning is the clipped one), each
        with a flag and a warning. A non-finite input, or inside the domain a non-finite result from
        finite inputs, is a ``ValueError`` naming the input.
        """
        x = KERNEL_INPUTS.pack(
            self._in, R_b=R_b, omega_s=omega_s, omega_b=omega_b, p=p, v=v, p_ref=p_ref, v_ref=v_ref, a_ref=a_ref, dt=dt
        )
        flags = lib.bb_geometric_sample(*self._args)
        self.out_of_domain = bool(flags & GC_OUT_OF_DOMAIN)
        self.saturated = bool(flags & GC_SATURATED)
        if flags & GC_INPUT_NONFINITE:
            name = next(n for n in KERNEL_INPUTS.names if not np.all(np.isfinite(x[KERNEL_INPUTS.slice(n)])))
            raise ValueError(f"input '{name}' of the controller is not finite: {x[KERNEL_INPUTS.slice(name)].tolist()}")
        if flags & GC_OVERFLOW:
            name, sl = max(_KERNEL_SIGNALS, key=lambda item: float(np.max(np.abs(x[item[1]]))))
            raise ValueError(
                f"the attitude law overflowed: input '{name}' = {x[sl].tolist()} is beyond the range of the model"
            )
        if flags & GC_NOT_ROTATION:
            self.warn_once(
                "rotation",
                f"input 'R_b' is not a rotation (R^T R = I to 1e-6, det > 0): "
                f"{np.round(self._R_b.ravel(), 6).tolist()}; torque 0 and out_of_domain raised",
            )
            return self.y[self._tau].copy()
        if self._R_b[2, 2] <= 0.0:
            self.warn_once(
                "domain",
                f"b3z = {float(self._R_b[2, 2]):.3f} <= 0: outside the domain of Lemma 1; the torque "
                "is kept finite and within tau_sat, and the flag out_of_domain is raised",
            )
        if flags & GC_ZEROED:
            self.warn_once(
                "nonfinite",
                "the attitude law gave a non-finite result outside the domain of Lemma 1 "
                "(g2 singular); the torque and the non-finite diagnostics are set to 0",
            )
        if self.saturated:
            self.warn_once(
                "tau_sat",
                f"torque {np.round(self.y[self._tau], 3).tolist()} N.m clipped at tau_sat = {self.gains.tau_sat} N.m "
                "(warned once)",
            )
        return self.y[self._tau].copy()
