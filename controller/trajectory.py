r"""Trajectory planning with the full dynamics and one tracking controller for position and
attitude (thesis 8-1, recommendations 2 and 3; docs/trajectory.md).

The planner is iterative LQR over the model core's own step
:math:`x_{k+1} = f(x_k, u_k)` (``bb_advance``, the plant's integrator), on the Lie-algebra error
state :math:`\delta = (\theta_b, \delta\omega_b, \delta\omega_s, \delta p)`,
:math:`R_b = \exp(\tilde\theta_b)\bar R_b`. It minimises

.. math::

    J = \sum_k \tfrac12\big[q_p\lVert p_k - r_k\rVert^2 + q_v\lVert v_k - \dot r_k\rVert^2
        + q_w\lVert\omega_{b,k}\rVert^2 + r\lVert u_k\rVert^2
        + w(\sin\vartheta_k - \sin\vartheta_{max})_+^2\big]

with :math:`r(t)` the path blended from the start position over the lead-in. Every planned state
is a rollout of the plant's step with the torque clipped at ``max_torque``, so the plan is
dynamically feasible by construction.

The tracker is the time-varying LQR of the same Jacobians, with the integral of the position
error in the frame that turns with the planned velocity (heading :math:`\psi_k`):

.. math::

    u = \bar u_k - K_k\,[\delta(x, \bar x_k);\ z],\qquad
    z_{k+1} = z_k + h\,\mathrm{Rot}(\psi_k)^T(p - \bar p_k).

The law is C (controller/csrc/trajectory.c), the same in the TrajectoryController FMU.
"""

from __future__ import annotations

import ctypes
import math
import time
from dataclasses import dataclass, field

import numpy as np

from plant import BallbotModel, BallbotParams
from plant._core import check
from plant.params import check_finite, check_positive, param
from plant.signals import Layout, Signal
from plant.system import DEFAULT_H_INT
from plant.warn import WarnsOnce

from ._core import (
    PLAN_FAILED,
    PLAN_NOT_CONVERGED,
    PLAN_TILT,
    TRACK_BEYOND,
    TRACK_CLIPPED,
    TRACK_NONFINITE,
    TRAJ_INFO,
    TRAJ_NA,
    TRAJ_NS,
    CTrajParams,
    lib,
)
from .reference import Reference, _c_struct

__all__ = ["PlanParams", "TrackingWeights", "Plan", "plan_trajectory", "TrajectoryController", "TRAJECTORY_OUTPUTS"]


@dataclass(frozen=True)
class PlanParams:
    """The planner's horizon, limits and cost weights (docs/trajectory.md, "Choices")."""

    lead_in: float = param(5.0, "s", "the reference blends from the start position onto the path over this time")
    horizon: float = param(16.0, "s", "length of the plan; beyond it the last sample is held")
    max_tilt: float = param(math.pi / 4, "rad", "largest tilt of the planned body")
    max_torque: float = param(10.0, "N.m", "largest planned torque per wheel")
    q_p: float = param(1e3, "1/m2", "planning weight of the position error")
    q_v: float = param(1.0, "s2/m2", "planning weight of the velocity error")
    q_w: float = param(0.1, "s2/rad2", "planning weight of the body rate")
    r: float = param(1e-2, "1/(N.m)2", "planning weight of the torque")
    w_limit: float = param(1e4, "1", "weight of the penalty beyond max_tilt")
    jacobian_stride: int = param(5, "1", "the step's Jacobians are computed every this many samples and held")
    max_iter: int = param(40, "1", "iLQR iterations at most")
    tol: float = param(1e-4, "1", "stop once an iteration lowers the cost by less than this fraction")

    def validate(self) -> PlanParams:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self`` (the C
        kernel's bb_traj_check does the rest)."""
        check_finite(self)
        check_positive(self, "horizon", "max_torque", "r", "tol")
        for name in ("jacobian_stride", "max_iter"):
            if not isinstance(getattr(self, name), int) or isinstance(getattr(self, name), bool):
                raise ValueError(f"parameter '{name}' must be an integer, got {getattr(self, name)!r}")
        return self


@dataclass(frozen=True)
class TrackingWeights:
    """Weights of the tracker's time-varying LQR (the diagonal Q over the error state and the
    integral, R = k_u I), the speed below which the path frame keeps its heading and the torque
    limit of the output (the plan keeps its own max_torque below it, as headroom for the feedback)."""

    k_theta: float = param(100.0, "1/rad2", "attitude error theta_b")
    k_omega_b: float = param(1.0, "s2/rad2", "body rate error")
    k_omega_s: float = param(0.1, "s2/rad2", "sphere rate error")
    k_p: float = param(1e3, "1/m2", "position error")
    k_i: float = param(1e4, "1/(m.s)2", "integral of the position error in the path frame; 0 = no integral")
    k_u: float = param(1.0, "1/(N.m)2", "torque")
    v_min: float = param(0.05, "m/s", "planned speed below which the path frame keeps its heading")
    tau_sat: float = param(100.0, "N.m", "torque limit of the controller output (clipped, warned once); >= max_torque")

    def validate(self) -> TrackingWeights:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        check_finite(self)
        check_positive(self, "k_u")
        return self


#: status bits of a plan, by name
PLAN_STATUS = {"not converged": PLAN_NOT_CONVERGED, "tilt": PLAN_TILT, "failed": PLAN_FAILED}


@dataclass
class Plan:
    """A planned trajectory: samples at ``t`` (s, from the plan's start), the torques held over
    each sample, the tracker's gains and what the planner reports.

    ``R_b`` (n+1, 3, 3), ``omega_b``, ``omega_s`` (n+1, 3; rad/s), ``p`` (n+1, 2; m), ``tau``
    (n, wheels; N m), ``K`` (n, wheels, 13), ``psi`` (n; rad, the path frame's heading);
    ``info``: iterations, cost, max_tilt (rad), max_torque (N m), rms_error and final_error (m,
    of the plan against the path after the lead-in), jacobian_columns; ``seconds``: planning time.
    """

    t: np.ndarray
    samples: np.ndarray
    tau: np.ndarray
    K: np.ndarray
    psi: np.ndarray
    status: int
    info: dict
    seconds: float
    c: CTrajParams = field(repr=False)

    @property
    def R_b(self) -> np.ndarray:
        """Planned body attitudes (n+1, 3, 3)."""
        return self.samples[:, :9].reshape(-1, 3, 3)

    @property
    def omega_b(self) -> np.ndarray:
        """Planned body rates (n+1, 3), rad/s, inertial."""
        return self.samples[:, 9:12]

    @property
    def omega_s(self) -> np.ndarray:
        """Planned sphere rates (n+1, 3), rad/s, inertial."""
        return self.samples[:, 12:15]

    @property
    def p(self) -> np.ndarray:
        """Planned ball positions (n+1, 2), m."""
        return self.samples[:, 15:17]

    @property
    def problems(self) -> list[str]:
        """Names of the status bits set (empty for a converged plan within its limits)."""
        return [n for n, bit in PLAN_STATUS.items() if self.status & bit]


def traj_struct(
    path: Reference, plan: PlanParams, tracking: TrackingWeights, h: float, h_int: float, use_friction: bool = False
) -> CTrajParams:
    """The C kernel's ``bb_traj_params``; raises ``ValueError`` naming a parameter at fault."""
    path.validate(), plan.validate(), tracking.validate()
    n = math.floor(plan.horizon / h + 0.5) if h > 0 else 0  # as the FMU rounds
    c = CTrajParams(
        path=_c_struct(path),
        h=float(h),
        h_int=float(h_int),
        n=n if n <= 2**31 - 1 else -1,
        use_friction=int(bool(use_friction)),
    )
    for name in (*PlanParams.__dataclass_fields__, *TrackingWeights.__dataclass_fields__):
        if name != "horizon":
            setattr(c, name, getattr(plan if name in PlanParams.__dataclass_fields__ else tracking, name))
    msg = ctypes.create_string_buffer(256)
    check(lib.bb_traj_check(ctypes.byref(c), 3, msg, 256), msg)
    return c


def plan_trajectory(model: BallbotModel, c: CTrajParams, start) -> Plan:
    """Plan from the robot's state ``start`` (R_b (9, row by row), omega_b, omega_s, p: the layout of
    a plan's sample) with the model and the kernel parameters ``c`` (:func:`traj_struct`; the
    model's friction is left out unless ``use_friction``); raises ``RuntimeError`` if no rollout
    stays upright (status bit "failed")."""
    n, nu = c.n, model.n_wheels
    if nu != 3:
        raise ValueError(f"the trajectory planner is built for three wheels, got {nu}")
    start = np.ascontiguousarray(start, dtype=float)
    if start.shape != (TRAJ_NS,):
        raise ValueError(f"the start state needs {TRAJ_NS} values (R_b, omega_b, omega_s, p), got shape {start.shape}")
    work = np.zeros(lib.bb_traj_workspace(n, nu))
    xs, us = np.zeros((n + 1, TRAJ_NS)), np.zeros((n, nu))
    K, psi, info = np.zeros((n, nu, TRAJ_NA)), np.zeros(n), np.zeros(TRAJ_INFO)
    t0 = time.perf_counter()
    status = lib.bb_traj_plan(
        model.ref,
        ctypes.byref(c),
        start.ctypes.data,
        work.ctypes.data,
        xs.ctypes.data,
        us.ctypes.data,
        K.ctypes.data,
        psi.ctypes.data,
        info.ctypes.data,
    )
    seconds = time.perf_counter() - t0
    if status & PLAN_FAILED:
        raise RuntimeError("the planner found no rollout that stays upright: the path is beyond the limits")
    # the BB_TRAJ_INFO_* entries of trajectory.h, in their order
    names = ("iterations", "cost", "max_tilt", "max_torque", "rms_error", "final_error", "jacobian_columns")
    return Plan(
        np.arange(n + 1) * c.h, xs, us, K, psi, status, dict(zip(names, info.tolist(), strict=True)), seconds, c
    )


#: the controller's real outputs (FMU variables, in order)
TRAJECTORY_OUTPUTS = Layout(
    Signal("tau", (3,), "N.m", "motor torques"),
    Signal("p_plan", (2,), "m", "planned ball position at this sample"),
    Signal("R_b_plan", (3, 3), "1", "planned body attitude at this sample"),
    Signal("e_att", (3,), "rad", "attitude error theta_b, R_b = exp(theta_b~) R_b_plan (inertial)"),
    Signal("e_p", (2,), "m", "position error p - p_plan"),
    Signal("z", (2,), "m.s", "integral of the position error in the path frame"),
)


class TrajectoryController(WarnsOnce):
    """One controller for position and attitude along a plan made with the full dynamics.

    A sampled system: the first :meth:`update` plans from the state it is given (the robot's
    actual initial state), later ones track the plan. The plan and the gains come from a
    :class:`plant.BallbotModel` built from ``model`` (the controller's own parameter set).

    Parameters
    ----------
    path : Reference
        The desired ball path (set point, circle, segments, figure-eight).
    plan, tracking : PlanParams, TrackingWeights
    model : BallbotParams
        The controller's model of the robot; mismatch with the plant is a different set.
    use_friction : bool
        Plan with the model's friction (the friction is "known").
    sample_period, h_int : float
        The controller's sample period (the plan's step, s) and the integrator step inside it.
    warn : callable, optional
        Receives one-time warnings (a plan beyond its limits, the horizon passed, a torque
        clipped at ``tracking.tau_sat``).
    """

    def __init__(
        self,
        path=Reference(),
        plan=PlanParams(),
        tracking=TrackingWeights(),
        model=BallbotParams(),
        use_friction=False,
        sample_period=1e-3,
        h_int=DEFAULT_H_INT,
        warn=None,
    ):
        self.model = BallbotModel(model)
        self.c = traj_struct(path, plan, tracking, sample_period, h_int, use_friction)
        self.init_warnings(warn, "ballbot.controller")
        self.reset()

    def reset(self) -> None:
        """Forget the plan, the integral and the one-time warnings."""
        self.plan: Plan | None = None
        self.t0 = 0.0
        self.z = np.zeros(2)
        self.y = np.zeros(TRAJECTORY_OUTPUTS.size)
        self.warned = set()
        self._in = np.zeros(TRAJ_NS)

    def make_plan(self, R_b, omega_b, omega_s, p) -> Plan:
        """Plan from the state (R_b, omega_b, omega_s, p); warn if it leaves its limits."""
        start = np.concatenate([np.asarray(R_b, dtype=float).ravel(), omega_b, omega_s, p])
        plan = plan_trajectory(self.model, self.c, start)
        if plan.status & (PLAN_TILT | PLAN_NOT_CONVERGED):
            info = plan.info
            self.warn_once(
                "plan",
                f"the plan is {', '.join(plan.problems)}: max tilt {math.degrees(info['max_tilt']):.1f} deg, "
                f"max torque {info['max_torque']:.2f} N.m after {info['iterations']:.0f} iterations",
            )
        self.plan = plan
        return plan

    def update(self, t, R_b, omega_b, omega_s, p, v=(0.0, 0.0)) -> np.ndarray:
        """One sample at time ``t`` (s): the torques (N m); :attr:`y` holds the outputs of
        :data:`TRAJECTORY_OUTPUTS`. The first call plans from the state it is given and makes its
        ``t`` the plan's start. ``v`` is not used (the ball's velocity is a function of omega_s).
        A non-finite input, or an R_b that is no rotation, is a ``ValueError`` naming it."""
        del v
        self._in[:9] = np.asarray(R_b, dtype=float).ravel()
        self._in[9:12], self._in[12:15], self._in[15:17] = omega_b, omega_s, p
        for name, sl in (
            ("R_b", slice(0, 9)),
            ("omega_b", slice(9, 12)),
            ("omega_s", slice(12, 15)),
            ("p", slice(15, 17)),
        ):
            if not np.all(np.isfinite(self._in[sl])):
                raise ValueError(f"input '{name}' of the controller is not finite: {self._in[sl].tolist()}")
        if lib.bb_rotation_problem(self._in.ctypes.data):
            raise ValueError(f"input 'R_b' is not a rotation (R^T R = I to 1e-6, det > 0): {self._in[:9].tolist()}")
        pl = self.plan
        if pl is None:
            pl = self.make_plan(R_b, omega_b, omega_s, p)
            self.t0 = float(t)
        st = lib.bb_traj_track(
            ctypes.byref(self.c),
            3,
            pl.samples.ctypes.data,
            pl.tau.ctypes.data,
            pl.K.ctypes.data,
            pl.psi.ctypes.data,
            float(t) - self.t0,
            self._in.ctypes.data,
            self.z.ctypes.data,
            self.y.ctypes.data,
        )
        if st & TRACK_NONFINITE:
            raise ValueError(f"the torque is not finite at t = {t:g} s: an input is beyond the range of the model")
        if st & TRACK_BEYOND:
            self.warn_once(
                "horizon",
                f"t = {t:g} s is beyond the plan's horizon {self.c.n * self.c.h:g} s from its start: its last sample "
                "is held",
            )
        if st & TRACK_CLIPPED:
            self.warn_once("clipped", f"torque clipped at tau_sat = {self.c.tau_sat:g} N.m (warned once)")
        return self.y[:3].copy()
