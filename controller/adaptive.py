r"""Adaptive geometric computed torque on SO(3) and S^2 (thesis section 8-1, first item).

The plant's equations of motion (4-55) are linear in the inertial parameters

.. math::
    \theta = [(m_s + m_b) r_s^2,\; j_s,\; m_b l,\; m_b l^2,\; j_{b,x},\; j_{b,y},\; j_{b,z}]^T

(r_s, r_w, g and the wheel geometry are known):
:math:`\bar M(\theta)\ddot q_r + \bar C\dot q_r + \bar G = Y(R_b, \omega_s, \omega_b, \dot\omega_s,
\dot\omega_b)\,\theta` with the 6 x 7 regressor :func:`regressor`. The controller is the
thesis' computed torque (5-11) with the model :class:`plant.BallbotModel` of the current
estimate :math:`\hat\theta`; the estimate follows the gradient law (docs/adaptive.md)

.. math::
    \dot{\hat\theta} = \operatorname{Proj}_\Theta\big(-\Gamma\,\hat\Phi^T s\big),\quad
    s = e_\omega + c\,R_b e_R \;(\text{or } e_\omega + c\,e_{b_3}),\qquad
    \hat\Phi = \big[\bar M(\hat\theta)^{-1} Y(R_b, \omega_s, \omega_b, \hat\alpha_s, u)\big]_{4:6}

where :math:`(\hat\alpha_s, u)` are the accelerations the estimated model predicts for the
applied torque (u of (5-12) or (5-19)), and :math:`\Theta` is the set of physically valid
parameters (a box, the rotated cone :math:`m_s \ge m_{s,min}` and the triangle inequalities
of the body inertia), onto which the step is projected in the :math:`\Gamma^{-1}` metric.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, replace

import numpy as np

from plant import BallbotParams, _core
from plant.model import OMEGA_B_DOT
from plant.params import check_finite, check_length, check_positive, param
from plant.signals import Layout, Signal
from plant.so3 import hat

from .geometric import AttitudeGains, GeometricController, PlannerParams

__all__ = [
    "AdaptationGains",
    "AdaptiveComputedTorque",
    "ESTIMATE_OUTPUTS",
    "THETA_NAMES",
    "regressor",
    "theta_of",
    "params_of",
    "project",
]

#: the linear parameters theta, in the order of the regressor's columns: (name, unit, doc)
THETA = (
    ("theta_ms", "kg.m2", "(m_s + m_b) r_s^2, the ball's translational inertia"),
    ("theta_js", "kg.m2", "j_s, the sphere's moment of inertia"),
    ("theta_ml", "kg.m", "m_b l, the body's first mass moment"),
    ("theta_ml2", "kg.m2", "m_b l^2, the body's second mass moment about the ball centre"),
    ("theta_jx", "kg.m2", "j_b,x, body inertia about its CoM"),
    ("theta_jy", "kg.m2", "j_b,y, body inertia about its CoM"),
    ("theta_jz", "kg.m2", "j_b,z, body inertia about its CoM"),
)
THETA_NAMES = tuple(n for n, _, _ in THETA)
#: where the body inertia j_b (theta_jx, theta_jy, theta_jz) lies in theta
J_B = slice(THETA_NAMES.index("theta_jx"), THETA_NAMES.index("theta_jz") + 1)

#: outputs after the geometric controller's: the linear estimates, the physical ones, and the
#: residual that gates the update
ESTIMATE_OUTPUTS = Layout(
    *(Signal(f"{n}_hat", (), u, f"estimate of {d}") for n, u, d in THETA),
    Signal("m_s_hat", (), "kg", "estimated sphere mass"),
    Signal("m_b_hat", (), "kg", "estimated body mass"),
    Signal("l_hat", (), "m", "estimated CoM height above the ball centre"),
    Signal("residual", (), "rad/s2", "body-acceleration residual |r| over the last sample (0 at the first)"),
)


@dataclass(frozen=True)
class AdaptationGains:
    """Adaptation gains Gamma (diagonal) and the bounds of the parameter set Theta.

    The box is ``[theta_0 / theta_spread, theta_0 * theta_spread]`` about the initial (model) estimate
    theta_0; ``m_s_min`` keeps the estimated sphere mass positive (the rotated cone)."""

    Gamma: tuple = param(
        (1.0, 1.0, 50.0, 50.0, 10.0, 10.0, 10.0),
        "1",
        "adaptation gain per parameter, in the order of THETA (units: theta's squared per rad2.s)",
    )
    theta_spread: float = param(30.0, "1", "box bound factor about the initial estimate (> 1)")
    m_s_min: float = param(0.1, "kg", "smallest sphere mass in Theta")
    c_adapt: float = param(
        3.0, "1/s", "weight c of the attitude error in the adaptation signal e_w + c R e_R (e_w + c e_b3)"
    )
    deadzone: float = param(
        0.01,
        "rad/s2",
        "dead zone delta: the estimate moves only while the measured body-acceleration residual exceeds it (0: always)",
    )

    def validate(self) -> AdaptationGains:
        """Raise ``ValueError`` naming the first invalid adaptation gain; return ``self``."""
        check_finite(self)
        check_length(self, "Gamma", 7)
        check_positive(self, "Gamma", "m_s_min", "c_adapt")
        if not self.theta_spread > 1.0:
            raise ValueError(f"parameter 'theta_spread' must be > 1, got {self.theta_spread!r}")
        if not self.deadzone >= 0.0:
            raise ValueError(f"parameter 'deadzone' must be >= 0, got {self.deadzone!r}")
        return self


def theta_of(p: BallbotParams) -> np.ndarray:
    """The linear parameters theta (THETA order) of a parameter set."""
    return np.array([(p.m_s + p.m_b) * p.r_s**2, p.j_s, p.m_b * p.l, p.m_b * p.l**2, *p.j_b])


def params_of(theta, base: BallbotParams) -> BallbotParams:
    """The parameter set of ``theta``: ``base`` with its masses, inertias and l replaced
    (m_b = theta_ml^2 / theta_ml2, l = theta_ml2 / theta_ml, m_s = theta_ms / r_s^2 - m_b)."""
    m_b = theta[2] ** 2 / theta[3]
    return replace(
        base,
        m_b=float(m_b),
        l=float(theta[3] / theta[2]),
        m_s=float(theta[0] / base.r_s**2 - m_b),
        j_s=float(theta[1]),
        j_b=tuple(float(v) for v in theta[J_B]),
    )


def estimate_outputs(theta, params, residual):
    """ESTIMATE_OUTPUTS: ``theta`` itself, then m_s, m_b, l of its parameter set ``params``
    (:func:`params_of`), and the residual |r|."""
    return np.concatenate((theta, (params.m_s, params.m_b, params.l, residual)))


def regressor(R_b, omega_s, omega_b, omega_s_dot, omega_b_dot, r_s, g) -> np.ndarray:
    r"""The 6 x 7 regressor Y of (4-55): rows sphere (3), body (3); columns THETA.

    .. math::
        Y\theta = \begin{bmatrix} M_{11}\dot\omega_s + M_{12}\dot\omega_b + h_1 \\
                  M_{21}\dot\omega_s + M_{22}\dot\omega_b + h_2 + G_2 \end{bmatrix}

    with :math:`M_{11} = \operatorname{diag}(a, a, j_s)`, :math:`a = (m_s+m_b)r_s^2 + j_s`,
    :math:`M_{12} = M_{21}^T = m_b l r_s (b_{3,z} I - b_3 e_3^T)`,
    :math:`M_{22} = R J_b R^T + m_b l^2 (I - b_3 b_3^T)`,
    :math:`h_1 = m_b l r_s\, e_3\times q`, :math:`q = \omega_b(\omega_b\cdot b_3) - b_3|\omega_b|^2`,
    :math:`h_2 = \omega_b\times R J_b R^T\omega_b + m_b l^2 (\omega_b\cdot b_3)\, b_3\times\omega_b`,
    :math:`G_2 = m_b g l\, b_3\times e_3`; all vectors inertial.
    """
    R = np.asarray(R_b, dtype=float)
    ws_dot, wb, wb_dot = (np.asarray(v, dtype=float) for v in (omega_s_dot, omega_b, omega_b_dot))
    del omega_s  # the equations do not depend on the sphere rate (no friction)
    b3, e3 = R[:, 2], np.array([0.0, 0.0, 1.0])
    Y = np.zeros((6, 7))
    Y[0:2, 0] = ws_dot[0:2]  # M11 (a)
    Y[0:3, 1] = ws_dot  # M11 (j_s, in a and in the z entry)
    q = wb * (wb @ b3) - b3 * (wb @ wb)
    Y[0:3, 2] = r_s * (b3[2] * wb_dot - b3 * wb_dot[2] + (-q[1], q[0], 0.0))  # M12 wb_dot + h1
    Y[3:6, 2] = r_s * (b3[2] * ws_dot - e3 * (b3 @ ws_dot)) + g * np.array((b3[1], -b3[0], 0.0))  # M21, G2
    Y[3:6, 3] = wb_dot - b3 * (b3 @ wb_dot) + (wb @ b3) * (hat(b3) @ wb)  # M22, h2 (m_b l^2)
    W = hat(wb)
    for k in range(3):
        r = R[:, k]
        Y[3:6, 4 + k] = r * (r @ wb_dot) + (W @ r) * (r @ wb)  # M22, h2 (J_b)
    return Y


# --- projection onto Theta, in the Gamma^-1 metric ------------------------------------------
TRIANGLE_MARGIN = 1e-9  # kg.m2


def _project_box(theta, lo, hi):
    return np.clip(theta, lo, hi)


def _project_cone(theta, gamma, c0, r2):
    """Onto {x y >= r2 z^2}, x = theta_ms - c0, y = theta_ml2, z = theta_ml (m_s >= m_s_min):
    theta* = theta - mu Gamma grad g(theta*), mu > 0 by bisection on g(theta*(mu)) = 0."""
    x0, y0, z0 = theta[0] - c0, theta[3], theta[2]
    if x0 > 0 and y0 > 0 and x0 * y0 >= r2 * z0 * z0:
        return theta
    gx, gy, gz = gamma[0], gamma[3], gamma[2]

    def point(mu):
        det = 1.0 - mu * mu * gx * gy
        return (x0 + mu * gx * y0) / det, (y0 + mu * gy * x0) / det, z0 / (1.0 + 2.0 * mu * gz * r2)

    lo, hi = 0.0, 1.0 / math.sqrt(gx * gy)
    for _ in range(60):
        mu = 0.5 * (lo + hi)
        x, y, z = point(mu)
        lo, hi = (mu, hi) if (x <= 0 or y <= 0 or x * y < r2 * z * z) else (lo, mu)
    x, y, z = point(hi)
    out = theta.copy()
    out[0], out[3], out[2] = x + c0, y, z
    return out


def _project_triangle(theta, gamma):
    """Onto the half-spaces j_i + j_k - j_m >= TRIANGLE_MARGIN (principal inertias of a rigid
    body; the margin keeps the C core's strict check clear of rounding)."""
    out = theta.copy()
    for m in range(3):
        i, k = [n for n in range(3) if n != m]
        a = np.zeros(7)
        a[4 + i], a[4 + k], a[4 + m] = 1.0, 1.0, -1.0
        s = a @ out - 2.0 * TRIANGLE_MARGIN
        if s < 0:
            out = out - s * gamma * a / (a @ (gamma * a))
    return out


def _feasible(theta, lo, hi, c0, r2, tol=1e-12):
    j = theta[J_B]
    return (
        np.all(theta >= lo * (1 - tol))
        and np.all(theta <= hi * (1 + tol))
        and (theta[0] - c0) * theta[3] >= r2 * theta[2] ** 2 * (1 - 1e-9)
        and all(j[i] + j[k] - j[m] >= TRIANGLE_MARGIN for i, k, m in ((0, 1, 2), (0, 2, 1), (1, 2, 0)))
    )


def project(theta, gamma, lo, hi, m_s_min, r_s) -> np.ndarray:
    r"""A point of Theta (box, cone m_s >= m_s_min, inertia triangle) from ``theta``.

    Alternating projections (each in the :math:`\Gamma^{-1}` metric, onto a convex set that
    contains the true parameters), so :math:`\|\hat\theta - \theta\|_{\Gamma^{-1}}` never grows;
    a ``RuntimeError`` if 100 rounds leave it outside (an empty Theta: bounds inconsistent).
    """
    theta = np.asarray(theta, dtype=float)
    gamma = np.asarray(gamma, dtype=float)
    c0, r2 = m_s_min * r_s**2, r_s**2
    for _ in range(100):
        if _feasible(theta, lo, hi, c0, r2):
            return theta
        theta = _project_triangle(_project_cone(_project_box(theta, lo, hi), gamma, c0, r2), gamma)
    raise RuntimeError(f"projection onto the parameter set did not converge: theta = {theta.tolist()}")


#: defaults of :class:`AdaptiveComputedTorque`: the computed-torque gains of section 5-5-1, no planner
CT_GAINS, NO_PLANNER = AttitudeGains(law="computed-torque"), PlannerParams()


class AdaptiveComputedTorque:
    """Computed torque (5-11) with (5-12) or (5-19) whose model parameters adapt online.

    Composition: a :class:`GeometricController` with ``law = computed-torque`` whose model is
    :class:`plant.BallbotModel` of the current estimate, rebuilt at every sample.

    Parameters
    ----------
    gains : AttitudeGains
        ``law`` must be computed-torque.
    planner : PlannerParams
    model : BallbotParams
        Initial estimate theta_0 (and the known r_s, r_w, g, wheels).
    adaptation : AdaptationGains
    warn : callable, optional
    """

    def __init__(
        self,
        gains=CT_GAINS,
        planner=NO_PLANNER,
        model=BallbotParams(),
        adaptation=AdaptationGains(),
        warn=None,
    ):
        if gains.law != "computed-torque":
            raise ValueError(f"parameter 'law' of the adaptive controller must be computed-torque, got {gains.law!r}")
        self.adaptation = adaptation.validate()
        self.base = model.validate()
        self.theta0 = theta_of(self.base)
        self.lo, self.hi = self.theta0 / adaptation.theta_spread, self.theta0 * adaptation.theta_spread
        self.gamma = np.asarray(adaptation.Gamma, dtype=float)
        self.inner = GeometricController(gains, planner, model, warn=warn)
        #: the estimates (ESTIMATE_OUTPUTS)
        self.estimates = np.zeros(ESTIMATE_OUTPUTS.size)
        self.reset()

    def reset(self) -> None:
        """Back to the initial estimate; clears the inner controller and the last sample."""
        self.theta = self.theta0.copy()
        self.inner.reset()
        self._use(self.theta)
        self._last: tuple | None = None  # (R_b, omega_s, omega_b, tau, dt) of the previous sample
        self.estimates[:] = estimate_outputs(self.theta, self.inner.model.params, 0.0)

    def _use(self, theta):
        """The inner controller's model becomes that of ``theta``: its C struct is rewritten in
        place (the kernel's bound address stays valid), checked by the C core."""
        m = self.inner.model
        m.params = params_of(theta, self.base)
        new = _core.model_struct(m.params, m.W)
        ctypes.memmove(m.ref, ctypes.addressof(new), ctypes.sizeof(new))

    @property
    def y(self) -> np.ndarray:
        """The geometric controller's outputs (CONTROLLER_OUTPUTS): the inner controller's array."""
        return self.inner.y

    @property
    def _warn(self):
        """The inner controller's warning callback (the FMU detaches and re-attaches it around a
        copy of its state)."""
        return self.inner._warn

    @_warn.setter
    def _warn(self, warn):
        self.inner._warn = warn

    @property
    def saturated(self) -> bool:
        """The inner controller's torque was clipped at tau_sat this sample."""
        return self.inner.saturated

    @property
    def out_of_domain(self) -> bool:
        """The inner controller is outside the domain of Lemma 1 this sample."""
        return self.inner.out_of_domain

    def signal(self, R_b, e_att, e_omega) -> np.ndarray:
        r"""The adaptation signal :math:`s = e_\omega + c R_b e_R` (SO(3)) or
        :math:`e_\omega + c e_{b_3}` (S^2)."""
        e = R_b @ e_att if self.inner.gains.manifold == "SO3" else e_att
        return e_omega + self.adaptation.c_adapt * e

    def residual(self, R_b, omega_s, omega_b) -> float:
        r"""The body-acceleration residual of the last sample under the current estimate,

        .. math::
            |r|,\quad r = \frac{\omega_b - \omega_b^-}{h}
            - \tfrac12\big(\hat{\dot\omega}_b(x^-, \tau^-) + \hat{\dot\omega}_b(x, \tau^-)\big)

        (rad/s2, inertial): the measured mean acceleration over the last sample (h the step over
        which tau^- was held) minus the estimated model's for tau^- (trapezoid). It is
        :math:`\Phi\tilde\theta` of the error equation up to O(h): zero for a correct model, to
        O(h^2). 0 at the first sample after a reset.
        """
        if self._last is None:
            return 0.0
        R0, ws0, wb0, tau0, h = self._last
        m = self.inner.model
        a0, a1 = (m.accelerations(R, ws, wb, tau0)[1] for R, ws, wb in ((R0, ws0, wb0), (R_b, omega_s, omega_b)))
        return float(np.linalg.norm((np.asarray(omega_b, dtype=float) - wb0) / h - 0.5 * (a0 + a1)))

    def update_direction(self, R_b, omega_s, omega_b, tau, s) -> np.ndarray:
        r"""The unprojected :math:`\dot{\hat\theta} = -\Gamma\hat\Phi^T s` at one sample."""
        m = self.inner.model
        p = m.params
        a_s, u = m.accelerations(R_b, omega_s, omega_b, tau)
        Y = regressor(R_b, omega_s, omega_b, a_s, u, p.r_s, p.g)
        Phi = np.linalg.solve(m.mass_matrix(R_b), Y)[OMEGA_B_DOT]
        return -self.gamma * (Phi.T @ s)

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
        """One sample: torque from the current estimate, then the estimate's step (explicit
        Euler over ``dt``, projected onto Theta). Arguments as :meth:`GeometricController.update`.
        The estimate is frozen outside the domain of Lemma 1 and, for a dead zone delta > 0, while
        the :meth:`residual` is within it (at the first sample too)."""
        R_b = np.asarray(R_b, dtype=float)
        r = self.residual(R_b, omega_s, omega_b)
        delta = self.adaptation.deadzone
        tau = self.inner.update(R_b, omega_b, omega_s, p, v, p_ref, v_ref, a_ref, dt)
        y = self.inner.outputs.split(self.inner.y)
        if not self.inner.out_of_domain and (delta == 0.0 or r > delta):
            s = self.signal(R_b, y["e_att"], y["e_omega"])
            step = self.update_direction(R_b, omega_s, omega_b, y["tau"], s)
            self.theta = project(
                self.theta + dt * step, self.gamma, self.lo, self.hi, self.adaptation.m_s_min, self.base.r_s
            )
            self._use(self.theta)
        self._last = (R_b.copy(), np.array(omega_s, dtype=float), np.array(omega_b, dtype=float), y["tau"].copy(), dt)
        self.estimates[:] = estimate_outputs(self.theta, self.inner.model.params, r)
        return tau
