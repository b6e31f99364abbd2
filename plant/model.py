r"""Model API of the ballbot for simulation and for model-based controllers and observers.

The equations are implemented once, in C (``plant/csrc/ballbot_model.c``, thesis chapter 4);
this class is their Python face over :mod:`plant._core`. A controller or observer builds its
own :class:`BallbotModel` from its own parameter set; model mismatch is a different
:class:`~plant.params.BallbotParams`, never a copy of this code.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from . import _core
from ._core import as_c, lib
from .params import BallbotParams

__all__ = ["BallbotModel", "wheel_matrix", "static_tilt_acceleration", "solve3", "OMEGA_S_DOT", "OMEGA_B_DOT"]

#: the blocks of the generalised acceleration [omega_s_dot; omega_b_dot] (and of the 6-row
#: matrices acting on it: the mass matrix, B, the bias and friction vectors)
OMEGA_S_DOT, OMEGA_B_DOT = slice(0, 3), slice(3, 6)


def solve3(A, b) -> np.ndarray:
    """Solve the 3x3 system ``A x = b`` by cofactors (the C core's); a singular ``A`` gives
    inf/nan, never an exception (a controller's g2 can be singular, Lemma 1)."""
    x = np.empty(3)
    lib.bb_solve3(as_c(A).ctypes, as_c(b).ctypes, x.ctypes.data)
    return x


def wheel_matrix(r_hat, u_hat) -> np.ndarray:
    r"""Wheel matrix :math:`W = [\hat r_1\times\hat u_1, \dots, \hat r_n\times\hat u_n]` (4-43), shape (3, n).

    Parameters
    ----------
    r_hat, u_hat : (n, 3) array_like
        Unit vectors (body frame) from the ball centre to each contact point and along each
        wheel's force on the ball; 3 to 8 wheels in any layout whose W has rank 3.

    Raises
    ------
    ValueError
        Naming the vectors at fault (not unit, wrong shape, rank of W below 3).
    """
    r_hat, u_hat = as_c(r_hat), as_c(u_hat)
    if r_hat.shape != u_hat.shape or r_hat.ndim != 2 or r_hat.shape[1] != 3:
        raise ValueError("wheel vectors r_hat and u_hat must both have shape (n, 3)")
    n = r_hat.shape[0]
    W = np.zeros((3, n))
    msg = ctypes.create_string_buffer(256)
    _core.check(lib.bb_wheel_matrix(r_hat.ctypes.data, u_hat.ctypes.data, n, W.ctypes.data, msg, 256), msg)
    return W


def static_tilt_acceleration(p: BallbotParams, tilt) -> float:
    r"""Sphere acceleration that holds the body still at a tilt, closed form of (5-70).

    .. math:: |f(b_3)| = \frac{m_b g l \sin\theta}{a + m_b r_s l\cos\theta},
              \quad a = j_s + (m_s + m_b) r_s^2

    This is the thesis' maximum sphere acceleration (5-76) when ``tilt`` is the maximum tilt
    (rad); an independent check of the C core's :meth:`BallbotModel.static_acceleration`.
    """
    a = p.j_s + (p.m_s + p.m_b) * p.r_s**2
    return p.m_b * p.g * p.l * math.sin(tilt) / (a + p.m_b * p.r_s * p.l * math.cos(tilt))


class BallbotModel:
    r"""The reduced dynamics (4-55) of the ballbot for one parameter set.

    All vectors are inertial-frame; ``R_b`` maps body to inertial coordinates.

    Parameters
    ----------
    params : BallbotParams
        Validated on construction.
    r_hat, u_hat : (n, 3) array_like, optional
        A general wheel geometry (body frame); default: three omni-wheels at ``params.alpha``.
    fixed_ball : bool
        Hold the ball fixed: the body becomes the 3D pendulum of (6-31) about the ball centre
        (used for the SO(3) observer demonstration of section 6-2-3).
    """

    def __init__(self, params: BallbotParams = BallbotParams(), r_hat=None, u_hat=None, fixed_ball=False):
        self.params = params.validate()
        self.fixed_ball = bool(fixed_ball)
        if r_hat is None and u_hat is None:
            r_hat, u_hat = params.wheels()
        self.W = wheel_matrix(r_hat, u_hat)
        #: the C core's model struct (``bb_model``); pass ``ctypes.byref(model.c)`` or :attr:`ref`
        self.c = _core.model_struct(params, self.W, fixed_ball)
        self.ref = ctypes.addressof(self.c)
        #: constant c of Lemma 1, (5-9)
        p = params
        self.lemma1_c = p.l * p.m_b * p.r_s / (p.j_s + (p.m_b + p.m_s) * p.r_s**2)

    @property
    def n_wheels(self) -> int:
        """Number of wheels n (columns of the wheel map W)."""
        return self.W.shape[1]

    @property
    def encoder_map(self) -> np.ndarray:
        r"""(n, 3) map :math:`C = (r_s/r_w) W^T` of the wheel angle rates,
        :math:`\dot\varphi = C R_b^T(\omega_s - \omega_b)` (errata to (6-9))."""
        return (self.params.r_s / self.params.r_w) * self.W.T

    def ball_velocity(self, omega_s) -> np.ndarray:
        r"""Ball-centre velocity :math:`v_k = \tilde r\,\omega_s` (4-32, errata), shape (2,), for
        the sphere's inertial angular velocity ``omega_s`` (3,) (the C core's)."""
        v = np.empty(2)
        lib.bb_ball_velocity(self.ref, as_c(omega_s).ctypes, v.ctypes.data)
        return v

    @property
    def ball_velocity_map(self) -> np.ndarray:
        """(2, 3) matrix of :meth:`ball_velocity` (it is linear in omega_s)."""
        return np.column_stack([self.ball_velocity(e) for e in np.eye(3)])

    def __getstate__(self):
        return {"params": self.params, "W": self.W, "fixed_ball": self.fixed_ball, "lemma1_c": self.lemma1_c}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.c = _core.model_struct(self.params, self.W, self.fixed_ball)
        self.ref = ctypes.addressof(self.c)

    # --- blocks of the equations of motion -------------------------------------------------
    def mass_blocks(self, R_b) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return ``M11, M12, M21, M22`` (each 3x3) of :math:`\\bar M`."""
        m11, M12, M21, M22 = np.empty(3), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        lib.bb_mass_blocks(
            self.ref, as_c(R_b).ctypes, m11.ctypes.data, M12.ctypes.data, M21.ctypes.data, M22.ctypes.data
        )
        return np.diag(m11), M12, M21, M22

    def mass_matrix(self, R_b) -> np.ndarray:
        r"""The full 6x6 :math:`\bar M` (for analysis; the integrator never forms it)."""
        M11, M12, M21, M22 = self.mass_blocks(R_b)
        return np.block([[M11, M12], [M21, M22]])

    def bias(self, R_b, omega_s, omega_b) -> np.ndarray:
        r"""Coriolis/centrifugal vector :math:`\bar C\dot q_r`, shape (6,)."""
        h = np.empty(6)
        lib.bb_bias(
            self.ref, as_c(R_b).ctypes, as_c(omega_s).ctypes, as_c(omega_b).ctypes, h.ctypes.data, h[3:].ctypes.data
        )
        return h

    def friction(self, omega_s, omega_b) -> np.ndarray:
        """Friction vector :math:`D = [D^{0,s}; D^{0,b}]`, shape (6,)."""
        D = np.empty(6)
        lib.bb_friction(self.ref, as_c(omega_s).ctypes, as_c(omega_b).ctypes, D.ctypes.data, D[3:].ctypes.data)
        return D

    def input_matrix(self, R_b) -> np.ndarray:
        r""":math:`B = (r_s/r_w)[I; -I] R_b W`, shape (6, n)."""
        B = np.empty((6, self.n_wheels))
        lib.bb_input_matrix(self.ref, as_c(R_b).ctypes, B.ctypes.data)
        return B

    def partition(
        self, R_b, omega_s, omega_b, with_friction=False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        r"""The split (5-6) of the dynamics: ``f1, f2, g1, g2``.

        .. math:: \begin{bmatrix} f_1 \\ f_2 \end{bmatrix} = -\bar M^{-1}(\bar C\dot q_r + \bar G [+ D]),
                  \qquad \begin{bmatrix} g_1 \\ g_2 \end{bmatrix} = \bar M^{-1} B

        so that :math:`\dot\omega_s = f_1 + g_1\tau`, :math:`\dot\omega_b = f_2 + g_2\tau`;
        f1, f2 have shape (3,), g1, g2 shape (3, n).
        """
        n = self.n_wheels
        f, g = np.empty(6), np.empty((2, 3, n))
        lib.bb_partition(
            self.ref,
            as_c(R_b).ctypes,
            as_c(omega_s).ctypes,
            as_c(omega_b).ctypes,
            int(bool(with_friction)),
            f.ctypes.data,
            f[3:].ctypes.data,
            g.ctypes.data,
            g[1].ctypes.data,
        )
        return f[:3], f[3:], g[0], g[1]

    def static_acceleration(self, b3) -> np.ndarray:
        r"""Sphere acceleration holding the body still at axis ``b3``, :math:`f(b_3)` of (5-70)."""
        out = np.empty(3)
        lib.bb_static_acceleration(self.ref, as_c(b3).ctypes, out.ctypes.data)
        return out

    def invert_static_relation(self, omega_s_dot_d, n_iter) -> np.ndarray:
        r"""The upper-half-sphere :math:`b_3` with :math:`f(b_3)_{xy} = \dot\omega_{s,d}`, (5-73)-(5-75).

        Repeated first-order Taylor steps from upright, re-linearised at each estimate (Jacobian
        by central differences of f); at most ``n_iter`` steps, fewer once a step is below 1e-12.
        """
        b3 = np.empty(3)
        lib.bb_invert_static_relation(self.ref, as_c(omega_s_dot_d).ctypes, int(n_iter), b3.ctypes.data)
        return b3

    def accelerations(
        self, R_b, omega_s, omega_b, tau, tau_dist=(0.0, 0.0, 0.0), phi=None
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""Angular accelerations :math:`(\dot\omega_s, \dot\omega_b)` including friction and ripple."""
        phi = np.zeros(self.n_wheels) if phi is None else as_c(phi)
        out = np.empty(6)
        lib.bb_accelerations(
            self.ref,
            as_c(R_b).ctypes,
            as_c(omega_s).ctypes,
            as_c(omega_b).ctypes,
            phi.ctypes.data,
            as_c(tau).ctypes,
            as_c(tau_dist).ctypes,
            out.ctypes.data,
            out[3:].ctypes.data,
        )
        return out[:3], out[3:]

    def pendulum_acceleration(self, R_b, omega_b, tau_dist) -> np.ndarray:
        r"""The body on the held ball, the 3D pendulum of (6-31)/(6-32):
        :math:`M_{22}\dot\omega_b + h_2 + G_2 = \tau_{dist}`; returns :math:`\dot\omega_b`."""
        out = np.empty(3)
        lib.bb_pendulum_acceleration(
            self.ref, as_c(R_b).ctypes, as_c(omega_b).ctypes, as_c(tau_dist).ctypes, out.ctypes.data
        )
        return out

    def energy(self, R_b, omega_s, omega_b) -> float:
        """Total energy (J): kinetic energy of both bodies plus :math:`m_b g l b_{3,z}`."""
        return lib.bb_energy(self.ref, as_c(R_b).ctypes, as_c(omega_s).ctypes, as_c(omega_b).ctypes)

    def power(self, R_b, omega_s, omega_b, tau, tau_dist=(0.0, 0.0, 0.0)) -> float:
        r"""Power of inputs and friction, :math:`\dot q_r^T(B\tau - D) + \tau_{dist}\cdot\omega_b` (W)."""
        q = np.concatenate((as_c(omega_s), as_c(omega_b)))
        return float(
            q @ (self.input_matrix(R_b) @ as_c(tau) - self.friction(omega_s, omega_b)) + as_c(tau_dist) @ q[3:]
        )

    # --- state and integration -------------------------------------------------------------
    def initial_state(self, theta0, omega_b0, omega_s0, p0) -> np.ndarray:
        """State array ``[R_s, R_b, p, omega_s, omega_b, phi]`` with R_s = I, R_b = Rz Ry Rx (theta0)."""
        x = np.empty(_core.state_layout(self.n_wheels).size)
        lib.bb_initial_state(
            self.ref, as_c(theta0).ctypes, as_c(omega_b0).ctypes, as_c(omega_s0).ctypes, as_c(p0).ctypes, x.ctypes.data
        )
        return x

    def advance(self, x, tau, tau_dist, T, h_max, max_substeps) -> int:
        """Advance the state array ``x`` in place by ``T`` s in equal RKMK4 steps <= ``h_max``.

        Motor torques beyond ``tau_max`` (> 0) are saturated. Returns the C core's status bits
        (:data:`plant._core.ST_SATURATED` ...); ``x`` is unchanged when an error bit is set.
        """
        return lib.bb_advance(
            self.ref, x.ctypes.data, as_c(tau).ctypes, as_c(tau_dist).ctypes, float(T), float(h_max), int(max_substeps)
        )
