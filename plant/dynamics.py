r"""Compiled kernels of the coordinate-free ballbot model (thesis chapter 4).

Reduced velocities :math:`\dot q_r = [\omega_s; \omega_b]`, both inertial (errata: this order).
With :math:`\rho = R_b p_b^r = l\, b_3` (ball centre to body CoM) and
:math:`r = [0, 0, -r_s]` (ball centre to contact point), the reduced equations (4-55) are

.. math::
    \begin{bmatrix} M_{11} & M_{12} \\ M_{21} & M_{22} \end{bmatrix}
    \begin{bmatrix} \dot\omega_s \\ \dot\omega_b \end{bmatrix}
    + \begin{bmatrix} h_1 \\ h_2 \end{bmatrix} + \begin{bmatrix} 0 \\ G_2 \end{bmatrix}
    = B\tau - D + \begin{bmatrix} 0 \\ \tau_{dist} \end{bmatrix}

with

.. math::
    M_{11} &= j_s I + (m_s + m_b)\tilde r^T \tilde r = \mathrm{diag}(a, a, j_s),
        \quad a = j_s + (m_s + m_b) r_s^2 \\
    M_{12} &= m_b \tilde r \tilde\rho = M_{21}^T, \qquad
    M_{22} = R_b J_b R_b^T + m_b \tilde\rho^T\tilde\rho \\
    h_1 &= -m_b\, r \times \big(\omega_b(\omega_b\cdot\rho) - \rho\|\omega_b\|^2\big), \qquad
    h_2 = \omega_b \times (R_b J_b R_b^T \omega_b) + m_b (\omega_b\cdot\rho)\, \rho\times\omega_b \\
    G_2 &= m_b g\, \rho \times e_3, \qquad
    B = \frac{r_s}{r_w}\begin{bmatrix} I \\ -I \end{bmatrix} R_b W, \quad
    W = [\hat r_1 \times \hat u_1, \dots, \hat r_n \times \hat u_n].

:math:`h = \bar C \dot q_r` is written as a vector, never as a matrix product. The mass matrix is
solved by its structure: :math:`M_{11}` is diagonal, so only the 3x3 Schur complement
:math:`S = M_{22} - M_{21} M_{11}^{-1} M_{12}` is inverted (closed-form cofactors).

Parameters travel as one flat array ``P`` (layout: the ``I_*`` constants below, built by
:func:`plant.model.pack_params`); the state as one flat array ``x``::

    x = [R_s (9, row-major), R_b (9), p (2), omega_s (3), omega_b (3), phi (n wheels)]
"""
import math

import numpy as np
from numba import njit

from .so3 import cross, dexpinv_so3, exp_so3, mat_mul, mat_t_vec, mat_vec

# parameter array layout
I_MS, I_MB, I_JS, I_JB, I_L, I_RS, I_RW, I_G = 0, 1, 2, 3, 6, 7, 8, 9
I_DC1, I_DV1, I_DC2, I_DV2, I_CW = 10, 13, 16, 19, 22
I_RIPPLE_A, I_RIPPLE_N = 23, 24
I_FIXED_BALL = 25           # 1: the ball is held fixed, the body is the 3D pendulum of (6-31)
N_PARAMS = 26
# state array layout
X_RS, X_RB, X_P, X_WS, X_WB, X_PHI = 0, 9, 18, 20, 23, 26


@njit(cache=True, error_model="numpy")
def solve3(A, b):
    """Solve the 3x3 system ``A x = b`` by cofactors; a singular A gives inf/nan, never an exception.

    (The mass matrix's Schur complement is SPD; a controller's g2 can be singular, Lemma 1.)
    """
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    c10 = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    c11 = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    c12 = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    c20 = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    c21 = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    c22 = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    return np.array([(c00 * b[0] + c10 * b[1] + c20 * b[2]) / det,
                     (c01 * b[0] + c11 * b[1] + c21 * b[2]) / det,
                     (c02 * b[0] + c12 * b[1] + c22 * b[2]) / det])


@njit(cache=True)
def sphere_inertia(P):
    r"""Diagonal of :math:`M_{11} = \mathrm{diag}(a, a, j_s)`, :math:`a = j_s + (m_s + m_b) r_s^2`."""
    a = P[I_JS] + (P[I_MS] + P[I_MB]) * P[I_RS] * P[I_RS]
    return np.array([a, a, P[I_JS]])


@njit(cache=True)
def coupling_block(P, b3):
    r""":math:`M_{12} = m_b\tilde r\tilde\rho = m_b(\rho r^T - (r\cdot\rho) I)`, with :math:`\rho = l b_3`, :math:`r = -r_s e_3`."""
    mb, l, rs = P[I_MB], P[I_L], P[I_RS]
    M12 = np.zeros((3, 3))
    for i in range(3):
        M12[i, 2] = -mb * rs * l * b3[i]
        M12[i, i] += mb * rs * l * b3[2]
    return M12


@njit(cache=True)
def mass_blocks(P, Rb):
    r"""Blocks of :math:`\bar M`: returns ``(m11, M12, M21, M22)`` with ``m11`` the diagonal of M11."""
    mb, l = P[I_MB], P[I_L]
    rho = l * Rb[:, 2]
    M12 = coupling_block(P, Rb[:, 2])
    M21 = M12.T.copy()
    # M22 = Rb Jb Rb^T + mb (|rho|^2 I - rho rho^T)
    M22 = np.empty((3, 3))
    rr = rho[0] * rho[0] + rho[1] * rho[1] + rho[2] * rho[2]
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += Rb[i, k] * P[I_JB + k] * Rb[j, k]
            M22[i, j] = s - mb * rho[i] * rho[j]
        M22[i, i] += mb * rr
    return sphere_inertia(P), M12, M21, M22


@njit(cache=True)
def bias_terms(P, Rb, ws, wb):
    r"""Coriolis and centrifugal vector :math:`h = \bar C \dot q_r`, returns ``(h1, h2)``."""
    mb, l, rs = P[I_MB], P[I_L], P[I_RS]
    rho = l * Rb[:, 2]
    wr = wb[0] * rho[0] + wb[1] * rho[1] + wb[2] * rho[2]
    ww = wb[0] * wb[0] + wb[1] * wb[1] + wb[2] * wb[2]
    q = wb * wr - rho * ww                      # w x (w x rho)
    # h1 = -mb r x q with r = (0, 0, -rs): r x q = (rs q_y, -rs q_x, 0)
    h1 = np.array([-mb * rs * q[1], mb * rs * q[0], 0.0])
    Lb = mat_vec(Rb, P[I_JB:I_JB + 3] * mat_t_vec(Rb, wb))  # body angular momentum about its CoM
    h2 = cross(wb, Lb) + mb * wr * cross(rho, wb)
    return h1, h2


@njit(cache=True)
def gravity_body(P, b3):
    r""":math:`G_2 = m_b g\,\rho\times e_3` for the body axis ``b3``; the sphere's :math:`G_1` is zero."""
    c = P[I_MB] * P[I_G] * P[I_L]
    return np.array([c * b3[1], -c * b3[0], 0.0])


@njit(cache=True)
def static_acceleration(P, b3):
    r"""Sphere acceleration that holds the body still at axis ``b3`` (5-70).

    .. math:: f(b_3) = -(M_{11} + M_{21})^{-1}(G_1 + G_2)

    the dynamic constraint (5-68) with :math:`\omega_b = \dot\omega_b = 0`.
    """
    A = coupling_block(P, b3).T.copy()
    m11 = sphere_inertia(P)
    for i in range(3):
        A[i, i] += m11[i]
    return solve3(A, -gravity_body(P, b3))


@njit(cache=True)
def _sat(x, width):
    """Saturation replacing sgn in Coulomb friction (section 5-5-3): x/width inside, sgn outside."""
    y = x / width
    if y > 1.0:
        return 1.0
    if y < -1.0:
        return -1.0
    return y


@njit(cache=True)
def friction(P, ws, wb):
    r"""Friction torques :math:`D = [D^{0,s}; D^{0,b}]` of (4-52)-(4-54) as corrected in the errata.

    .. math::
        D^{0,b} &= D_{c,1}\,\mathrm{sat}(\omega_b - \omega_s) + D_{v,1}(\omega_b - \omega_s) \\
        D^{0,s} &= D_{c,1}\,\mathrm{sat}(\omega_s - \omega_b) + D_{v,1}(\omega_s - \omega_b)
                  + D_{c,2}\,\mathrm{sat}(\omega_s) + D_{v,2}\,\omega_s
    """
    w = P[I_CW]
    Ds = np.empty(3)
    Db = np.empty(3)
    for i in range(3):
        rel = ws[i] - wb[i]
        f1 = P[I_DC1 + i] * _sat(rel, w) + P[I_DV1 + i] * rel
        Ds[i] = f1 + P[I_DC2 + i] * _sat(ws[i], w) + P[I_DV2 + i] * ws[i]
        Db[i] = -f1
    return Ds, Db


@njit(cache=True)
def solve_mass(P, Rb, rhs_s, rhs_b):
    r"""Solve :math:`\bar M [\dot\omega_s; \dot\omega_b] = [rhs_s; rhs_b]` via the Schur complement.

    .. math:: S\dot\omega_b = rhs_b - M_{21}M_{11}^{-1}rhs_s, \qquad
              \dot\omega_s = M_{11}^{-1}(rhs_s - M_{12}\dot\omega_b)
    """
    m11, M12, M21, M22 = mass_blocks(P, Rb)
    inv = 1.0 / m11
    S = M22 - mat_mul(M21, inv.reshape(3, 1) * M12)
    wb_dot = solve3(S, rhs_b - mat_vec(M21, inv * rhs_s))
    ws_dot = inv * (rhs_s - mat_vec(M12, wb_dot))
    return ws_dot, wb_dot


@njit(cache=True)
def wheel_torque_on_sphere(P, W, Rb, tau):
    r"""Inertial torque of the wheels on the sphere, :math:`(r_s/r_w) R_b W \tau` (4-48)."""
    return (P[I_RS] / P[I_RW]) * mat_vec(Rb, mat_vec(W, tau))


@njit(cache=True)
def encoder_rates(P, W, Rb, ws, wb):
    r"""Wheel angle rates relative to the body (errata): :math:`\dot\varphi = (r_s/r_w) W^T R_b^T(\omega_s - \omega_b)`."""
    return (P[I_RS] / P[I_RW]) * mat_t_vec(W, mat_t_vec(Rb, ws - wb))


@njit(cache=True)
def ripple_torque(P, phi):
    r"""Double-row omni-wheel ripple per wheel: :math:`A \sin(n_{sw}\varphi_j)`.

    The contact switches rows ``n_sw`` times per wheel revolution, so the ripple frequency is
    :math:`n_{sw}|\dot\varphi_j|/2\pi` and follows each wheel's own speed (section 8-1).
    """
    return P[I_RIPPLE_A] * np.sin(P[I_RIPPLE_N] * phi)


@njit(cache=True)
def accelerations(P, W, Rb, ws, wb, phi, tau, tau_dist):
    r"""Angular accelerations :math:`(\dot\omega_s, \dot\omega_b)` of (4-55).

    ``tau`` are the motor torques after any saturation (N m); the ripple is added here.
    """
    tau_w = wheel_torque_on_sphere(P, W, Rb, tau + ripple_torque(P, phi))
    h1, h2 = bias_terms(P, Rb, ws, wb)
    Ds, Db = friction(P, ws, wb)
    return solve_mass(P, Rb, tau_w - h1 - Ds, tau_dist - tau_w - h2 - gravity_body(P, Rb[:, 2]) - Db)


@njit(cache=True)
def partition(P, W, Rb, ws, wb, with_friction):
    r"""The split (5-6): :math:`\dot\omega_s = f_1 + g_1\tau`, :math:`\dot\omega_b = f_2 + g_2\tau`.

    .. math:: [f_1; f_2] = -\bar M^{-1}(\bar C\dot q_r + \bar G\,[+ D]), \qquad
              [g_1; g_2] = \bar M^{-1} B
    """
    h1, h2 = bias_terms(P, Rb, ws, wb)
    d1 = -h1
    d2 = -h2 - gravity_body(P, Rb[:, 2])
    if with_friction:
        Ds, Db = friction(P, ws, wb)
        d1 = d1 - Ds
        d2 = d2 - Db
    f1, f2 = solve_mass(P, Rb, d1, d2)
    n = W.shape[1]
    g1 = np.empty((3, n))
    g2 = np.empty((3, n))
    e = np.zeros(n)
    for j in range(n):
        e[:] = 0.0
        e[j] = 1.0
        tw = wheel_torque_on_sphere(P, W, Rb, e)
        a1, a2 = solve_mass(P, Rb, tw, -tw)
        g1[:, j] = a1
        g2[:, j] = a2
    return f1, f2, g1, g2


@njit(cache=True)
def pendulum_acceleration(P, Rb, wb, tau_dist):
    r"""The body alone on a fixed ball: the 3D pendulum of (6-31)/(6-32) in the inertial frame.

    .. math:: M_{22}\dot\omega_b + h_2 + G_2 = \tau_{dist}, \qquad
              M_{22} = R_b(J_b + m_b(l^2 I - l^2 e_3 e_3^T))R_b^T

    i.e. (6-32) with the pendulum's inertia about the pivot (the ball centre) and p = (0, 0, l).
    """
    m11, M12, M21, M22 = mass_blocks(P, Rb)
    h1, h2 = bias_terms(P, Rb, np.zeros(3), wb)
    return solve3(M22, tau_dist - h2 - gravity_body(P, Rb[:, 2]))


@njit(cache=True)
def _stage(P, W, Rs0, Rb0, ths, thb, ws, wb, phi, tau, tau_dist):
    """Derivatives of the RKMK stage variables (Theta_s, Theta_b, p, omega_s, omega_b, phi)."""
    Rb = mat_mul(exp_so3(thb), Rb0)
    if P[I_FIXED_BALL] > 0.0:
        ws_dot, wb_dot = np.zeros(3), pendulum_acceleration(P, Rb, wb, tau_dist)
    else:
        ws_dot, wb_dot = accelerations(P, W, Rb, ws, wb, phi, tau, tau_dist)
    rs = P[I_RS]
    p_dot = np.array([rs * ws[1], -rs * ws[0]])     # v_k = r~ omega_s (errata)
    return (dexpinv_so3(ths, ws), dexpinv_so3(thb, wb), p_dot, ws_dot, wb_dot,
            encoder_rates(P, W, Rb, ws, wb))


@njit(cache=True)
def rkmk4_step(P, W, x, tau, tau_dist, h):
    r"""One Runge–Kutta–Munthe-Kaas step of order 4 on SO(3) x SO(3) x R^2 x R^6 x R^n.

    The rotations are advanced as :math:`R = \exp(\tilde\Theta) R_0` with :math:`\Theta` integrated
    by classical RK4 from :math:`\dot\Theta = \mathrm{dexp}^{-1}_\Theta\,\omega`; ``R_s`` and
    ``R_b`` stay in SO(3) to rounding, with no re-projection. Inputs are held over the step.
    """
    n = W.shape[1]
    Rs0 = x[X_RS:X_RS + 9].copy().reshape(3, 3)
    Rb0 = x[X_RB:X_RB + 9].copy().reshape(3, 3)
    p0 = x[X_P:X_P + 2]
    ws0 = x[X_WS:X_WS + 3]
    wb0 = x[X_WB:X_WB + 3]
    phi0 = x[X_PHI:X_PHI + n]
    z = np.zeros(3)
    k1 = _stage(P, W, Rs0, Rb0, z, z, ws0, wb0, phi0, tau, tau_dist)
    a = 0.5 * h
    k2 = _stage(P, W, Rs0, Rb0, a * k1[0], a * k1[1], ws0 + a * k1[3], wb0 + a * k1[4],
                phi0 + a * k1[5], tau, tau_dist)
    k3 = _stage(P, W, Rs0, Rb0, a * k2[0], a * k2[1], ws0 + a * k2[3], wb0 + a * k2[4],
                phi0 + a * k2[5], tau, tau_dist)
    k4 = _stage(P, W, Rs0, Rb0, h * k3[0], h * k3[1], ws0 + h * k3[3], wb0 + h * k3[4],
                phi0 + h * k3[5], tau, tau_dist)
    c = h / 6.0
    out = np.empty_like(x)
    ths = c * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
    thb = c * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
    out[X_RS:X_RS + 9] = mat_mul(exp_so3(ths), Rs0).ravel()
    out[X_RB:X_RB + 9] = mat_mul(exp_so3(thb), Rb0).ravel()
    out[X_P:X_P + 2] = p0 + c * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
    out[X_WS:X_WS + 3] = ws0 + c * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
    out[X_WB:X_WB + 3] = wb0 + c * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
    out[X_PHI:X_PHI + n] = phi0 + c * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5])
    return out


#: status bits of :func:`advance`
ST_TAU_NONFINITE, ST_DIST_NONFINITE, ST_STATE_NONFINITE, ST_SATURATED = 1, 2, 4, 8


@njit(cache=True)
def advance(P, W, x, tau, tau_dist, T, h_max, tau_max):
    """Advance ``x`` by ``T`` seconds in equal RKMK4 steps no longer than ``h_max``.

    Motor torques beyond ``tau_max`` (if > 0) are saturated. Returns ``(status, x_new)``;
    ``status`` has the ``ST_*`` bits, and ``x_new`` is ``x`` unchanged when an error bit is set.
    """
    status = 0
    for i in range(tau.shape[0]):
        if not math.isfinite(tau[i]):
            status |= ST_TAU_NONFINITE
    for i in range(3):
        if not math.isfinite(tau_dist[i]):
            status |= ST_DIST_NONFINITE
    if status:
        return status, x
    u = tau.copy()
    if tau_max > 0.0:
        for i in range(u.shape[0]):
            if abs(u[i]) > tau_max:
                u[i] = math.copysign(tau_max, u[i])
                status |= ST_SATURATED
    n = max(1, int(math.ceil(T / h_max - 1e-9)))
    h = T / n
    xn = x
    for _ in range(n):
        xn = rkmk4_step(P, W, xn, u, tau_dist, h)
    for i in range(xn.shape[0]):
        if not math.isfinite(xn[i]):
            return status | ST_STATE_NONFINITE, x
    return status, xn


@njit(cache=True)
def energy(P, Rb, ws, wb):
    r"""Total energy :math:`\tfrac12\dot q_r^T\bar M\dot q_r + m_b g l\, b_{3,z}` (J), sphere centre at height 0."""
    m11, M12, M21, M22 = mass_blocks(P, Rb)
    T = 0.5 * np.sum(ws * m11 * ws) + np.sum(ws * mat_vec(M12, wb)) + 0.5 * np.sum(wb * mat_vec(M22, wb))
    return T + P[I_MB] * P[I_G] * P[I_L] * Rb[2, 2]
