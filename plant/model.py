r"""Model API of the ballbot for simulation and for model-based controllers and observers.

A controller or observer builds its own :class:`BallbotModel` from its own parameter set; model
mismatch is a different :class:`~plant.params.BallbotParams`, never a copy of this code.
"""
from __future__ import annotations

import math

import numpy as np

from . import dynamics as dyn
from .params import BallbotParams

__all__ = ["BallbotModel", "pack_params", "wheel_matrix", "static_tilt_acceleration"]


def wheel_matrix(r_hat, u_hat):
    r"""Wheel matrix :math:`W = [\hat r_1\times\hat u_1, \dots, \hat r_n\times\hat u_n]` (4-43), shape (3, n).

    Parameters
    ----------
    r_hat, u_hat : (n, 3) array_like
        Unit vectors (body frame) from the ball centre to each contact point and along each
        wheel's force on the ball. Any number and layout of wheels is allowed.
    """
    r_hat = np.asarray(r_hat, dtype=float)
    u_hat = np.asarray(u_hat, dtype=float)
    if r_hat.shape != u_hat.shape or r_hat.ndim != 2 or r_hat.shape[1] != 3:
        raise ValueError("wheel vectors r_hat and u_hat must both have shape (n, 3)")
    for name, v in (("r_hat", r_hat), ("u_hat", u_hat)):
        if not np.all(np.isfinite(v)) or not np.allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-9):
            raise ValueError(f"wheel vectors '{name}' must be unit vectors, got {v.tolist()}")
    W = np.ascontiguousarray(np.cross(r_hat, u_hat).T)
    if np.linalg.matrix_rank(W, tol=1e-9) < 3:
        raise ValueError("wheel vectors 'r_hat', 'u_hat' give an input map W of rank < 3: "
                         "the wheels cannot torque the sphere about every axis")
    return W


def pack_params(p: BallbotParams):
    """Flat float64 parameter array for the compiled kernels (layout in :mod:`plant.dynamics`)."""
    P = np.zeros(dyn.N_PARAMS)
    P[dyn.I_MS], P[dyn.I_MB], P[dyn.I_JS] = p.m_s, p.m_b, p.j_s
    P[dyn.I_JB:dyn.I_JB + 3] = p.j_b
    P[dyn.I_L], P[dyn.I_RS], P[dyn.I_RW], P[dyn.I_G] = p.l, p.r_s, p.r_w, p.g
    P[dyn.I_DC1:dyn.I_DC1 + 3] = p.D_c1
    P[dyn.I_DV1:dyn.I_DV1 + 3] = p.D_v1
    P[dyn.I_DC2:dyn.I_DC2 + 3] = p.D_c2
    P[dyn.I_DV2:dyn.I_DV2 + 3] = p.D_v2
    P[dyn.I_CW] = p.coulomb_width
    P[dyn.I_RIPPLE_A], P[dyn.I_RIPPLE_N] = p.ripple_amplitude, p.ripple_switches
    return P


def static_tilt_acceleration(p: BallbotParams, tilt):
    r"""Sphere acceleration that holds the body still at a tilt, closed form of (5-70).

    .. math:: |f(b_3)| = \frac{m_b g l \sin\theta}{a + m_b r_s l\cos\theta},
              \quad a = j_s + (m_s + m_b) r_s^2

    This is the thesis' maximum sphere acceleration (5-76) when ``tilt`` is the maximum tilt.
    """
    a = p.j_s + (p.m_s + p.m_b) * p.r_s ** 2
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
        self.P = pack_params(params)
        self.P[dyn.I_FIXED_BALL] = float(self.fixed_ball)
        #: constant c of Lemma 1, (5-9)
        p = params
        self.lemma1_c = p.l * p.m_b * p.r_s / (p.j_s + (p.m_b + p.m_s) * p.r_s ** 2)

    @property
    def n_wheels(self):
        return self.W.shape[1]

    # --- blocks of the equations of motion -------------------------------------------------
    def mass_blocks(self, R_b):
        """Return ``M11, M12, M21, M22`` (each 3x3) of :math:`\\bar M`."""
        m11, M12, M21, M22 = dyn.mass_blocks(self.P, np.ascontiguousarray(R_b, dtype=float))
        return np.diag(m11), M12, M21, M22

    def mass_matrix(self, R_b):
        r"""The full 6x6 :math:`\bar M` (for analysis; the integrator never forms it)."""
        M11, M12, M21, M22 = self.mass_blocks(R_b)
        return np.block([[M11, M12], [M21, M22]])

    def bias(self, R_b, omega_s, omega_b):
        r"""Coriolis/centrifugal vector :math:`\bar C\dot q_r`, shape (6,)."""
        h1, h2 = dyn.bias_terms(self.P, _m(R_b), _v(omega_s), _v(omega_b))
        return np.concatenate((h1, h2))

    def gravity(self, R_b):
        r"""Gravity vector :math:`\bar G = [0; m_b g\,\rho\times e_3]`, shape (6,)."""
        return np.concatenate((np.zeros(3), dyn.gravity_body(self.P, _m(R_b)[:, 2].copy())))

    def friction(self, omega_s, omega_b):
        """Friction vector :math:`D = [D^{0,s}; D^{0,b}]`, shape (6,)."""
        return np.concatenate(dyn.friction(self.P, _v(omega_s), _v(omega_b)))

    def input_matrix(self, R_b):
        r""":math:`B = (r_s/r_w)[I; -I] R_b W`, shape (6, n)."""
        top = (self.params.r_s / self.params.r_w) * (_m(R_b) @ self.W)
        return np.vstack((top, -top))

    def partition(self, R_b, omega_s, omega_b, with_friction=False):
        r"""The split (5-6) of the dynamics: ``f1, f2, g1, g2``.

        .. math:: \begin{bmatrix} f_1 \\ f_2 \end{bmatrix} = -\bar M^{-1}(\bar C\dot q_r + \bar G [+ D]),
                  \qquad \begin{bmatrix} g_1 \\ g_2 \end{bmatrix} = \bar M^{-1} B

        so that :math:`\dot\omega_s = f_1 + g_1\tau`, :math:`\dot\omega_b = f_2 + g_2\tau`.
        """
        return dyn.partition(self.P, self.W, _m(R_b), _v(omega_s), _v(omega_b), bool(with_friction))

    def static_acceleration(self, b3):
        r"""Sphere acceleration holding the body still at axis ``b3``, :math:`f(b_3)` of (5-70)."""
        return dyn.static_acceleration(self.P, _v(b3))

    def accelerations(self, R_b, omega_s, omega_b, tau, tau_dist=np.zeros(3), phi=None):
        r"""Angular accelerations :math:`(\dot\omega_s, \dot\omega_b)` including friction and ripple."""
        phi = np.zeros(self.n_wheels) if phi is None else _v(phi)
        return dyn.accelerations(self.P, self.W, _m(R_b), _v(omega_s), _v(omega_b), phi,
                                 _v(tau), _v(tau_dist))

    def energy(self, R_b, omega_s, omega_b):
        """Total energy (J): kinetic energy of both bodies plus :math:`m_b g l b_{3,z}`."""
        return dyn.energy(self.P, _m(R_b), _v(omega_s), _v(omega_b))

    def power(self, R_b, omega_s, omega_b, tau, tau_dist=np.zeros(3)):
        r"""Power of inputs and friction, :math:`\dot q_r^T(B\tau - D) + \tau_{dist}\cdot\omega_b` (W)."""
        q = np.concatenate((_v(omega_s), _v(omega_b)))
        return float(q @ (self.input_matrix(R_b) @ _v(tau) - self.friction(omega_s, omega_b))
                     + _v(tau_dist) @ q[3:])

    def ball_velocity(self, omega_s):
        r"""Ball-centre velocity :math:`v_k = \tilde r\omega_s` (x, y), (4-32)."""
        return np.array([self.params.r_s * omega_s[1], -self.params.r_s * omega_s[0]])


def _m(R):
    return np.ascontiguousarray(R, dtype=float)


def _v(x):
    return np.ascontiguousarray(x, dtype=float)
