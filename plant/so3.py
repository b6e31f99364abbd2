"""Pure SO(3) math used by every component.

All functions are compiled with numba (``cache=True``) so that the plant's integrator, the
controllers and the observers can call them in their hot loops; they are equally callable from
Python. Conventions: ``hat(a) @ b == np.cross(a, b)`` (thesis (3-1), (3-2)); rotation matrices map
the moving frame into the inertial frame.
"""
import math

import numpy as np
from numba import njit

__all__ = ["hat", "vee", "exp_so3", "dexpinv_so3", "rot_x", "rot_y", "rot_z", "rot_from_theta",
           "rotation_angle", "orthogonality_error", "mat_vec", "mat_t_vec", "mat_mul", "cross"]


# Small dense products as loops: numba would send ``@`` on 3x3 arrays to BLAS, whose call
# overhead is larger than the arithmetic.
@njit(cache=True)
def mat_vec(A, v):
    """``A @ v`` for a (m, k) matrix and a (k,) vector."""
    m, k = A.shape
    out = np.zeros(m)
    for i in range(m):
        s = 0.0
        for j in range(k):
            s += A[i, j] * v[j]
        out[i] = s
    return out


@njit(cache=True)
def mat_t_vec(A, v):
    """``A.T @ v`` for a (k, m) matrix and a (k,) vector."""
    k, m = A.shape
    out = np.zeros(m)
    for j in range(k):
        for i in range(m):
            out[i] += A[j, i] * v[j]
    return out


@njit(cache=True)
def mat_mul(A, B):
    """``A @ B`` for small dense matrices."""
    m, k = A.shape
    n = B.shape[1]
    out = np.zeros((m, n))
    for i in range(m):
        for j in range(n):
            s = 0.0
            for q in range(k):
                s += A[i, q] * B[q, j]
            out[i, j] = s
    return out


@njit(cache=True)
def cross(a, b):
    """``a x b`` for 3-vectors."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def hat(a):
    r"""Skew-symmetric (tilde) matrix of a 3-vector, thesis (3-1).

    .. math:: \tilde a b = a \times b
    """
    return np.array([[0.0, -a[2], a[1]],
                     [a[2], 0.0, -a[0]],
                     [-a[1], a[0], 0.0]])


@njit(cache=True)
def vee(A):
    r"""Inverse of :func:`hat`, thesis (3-3): :math:`\tilde a^\vee = a`.

    Uses the antisymmetric part, so ``vee(A)`` of a non-skew ``A`` equals ``vee((A - A.T) / 2)``.
    """
    return np.array([0.5 * (A[2, 1] - A[1, 2]),
                     0.5 * (A[0, 2] - A[2, 0]),
                     0.5 * (A[1, 0] - A[0, 1])])


@njit(cache=True)
def _exp_coefficients(theta2):
    """Return sin(t)/t and (1 - cos t)/t^2 for t^2 = theta2, with series near zero."""
    if theta2 < 1e-8:
        return 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    t = math.sqrt(theta2)
    return math.sin(t) / t, (1.0 - math.cos(t)) / theta2


@njit(cache=True)
def exp_so3(w):
    r"""Exponential map so(3) -> SO(3) (Rodrigues' formula).

    .. math:: \exp(\tilde w) = I + \frac{\sin\theta}{\theta}\tilde w
              + \frac{1-\cos\theta}{\theta^2}\tilde w^2, \quad \theta = \|w\|

    Parameters
    ----------
    w : (3,) ndarray
        Rotation vector (rad).
    """
    x, y, z = w[0], w[1], w[2]
    a, b = _exp_coefficients(x * x + y * y + z * z)
    R = np.empty((3, 3))
    R[0, 0] = 1.0 - b * (y * y + z * z)
    R[1, 1] = 1.0 - b * (x * x + z * z)
    R[2, 2] = 1.0 - b * (x * x + y * y)
    R[0, 1] = b * x * y - a * z
    R[1, 0] = b * x * y + a * z
    R[0, 2] = b * x * z + a * y
    R[2, 0] = b * x * z - a * y
    R[1, 2] = b * y * z - a * x
    R[2, 1] = b * y * z + a * x
    return R


@njit(cache=True)
def dexpinv_so3(w, v):
    r"""Inverse of the (right-trivialised) derivative of :func:`exp_so3`, applied to ``v``.

    If :math:`R(t) = \exp(\tilde\Theta(t)) R_0` and :math:`\dot R R^T = \tilde\omega` (inertial
    angular velocity), then :math:`\dot\Theta = \mathrm{dexp}^{-1}_{\Theta}\,\omega` with

    .. math:: \mathrm{dexp}^{-1}_{\Theta} = I - \tfrac12\tilde\Theta
              + \frac{1}{\theta^2}\Big(1 - \frac{\theta}{2}\cot\frac{\theta}{2}\Big)\tilde\Theta^2 .

    This is exact (no truncated commutator series), valid for :math:`\theta < 2\pi`.
    """
    th2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    if th2 < 1e-6:
        c = 1.0 / 12.0 + th2 / 720.0
    else:
        t = math.sqrt(th2)
        c = (1.0 - 0.5 * t / math.tan(0.5 * t)) / th2
    # w x v and w x (w x v)
    cx = w[1] * v[2] - w[2] * v[1]
    cy = w[2] * v[0] - w[0] * v[2]
    cz = w[0] * v[1] - w[1] * v[0]
    ccx = w[1] * cz - w[2] * cy
    ccy = w[2] * cx - w[0] * cz
    ccz = w[0] * cy - w[1] * cx
    return np.array([v[0] - 0.5 * cx + c * ccx,
                     v[1] - 0.5 * cy + c * ccy,
                     v[2] - 0.5 * cz + c * ccz])


@njit(cache=True)
def rot_x(t):
    """Elementary rotation about x by ``t`` rad (section 5-5-1)."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@njit(cache=True)
def rot_y(t):
    """Elementary rotation about y by ``t`` rad (section 5-5-1)."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@njit(cache=True)
def rot_z(t):
    """Elementary rotation about z by ``t`` rad (section 5-5-1)."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@njit(cache=True)
def rot_from_theta(theta):
    r"""Initial attitude of sections 5-5-1, 6-2-3, 6-3-1 and (7-9), as the product written there.

    .. math:: R = R_z(\theta_3)\, R_y(\theta_2)\, R_x(\theta_1)

    (see the errata: the label "x-y'-z''" describes this product loosely).
    """
    return mat_mul(rot_z(theta[2]), mat_mul(rot_y(theta[1]), rot_x(theta[0])))


def rotation_angle(R):
    r"""Rotation angle of ``R`` in [0, pi], robust near 0 and pi.

    .. math:: \theta = \operatorname{atan2}(\|(R - R^T)^\vee\|, (\operatorname{tr} R - 1)/2)
    """
    s = np.linalg.norm(vee(np.asarray(R, dtype=float)))
    c = 0.5 * (np.trace(R) - 1.0)
    return math.atan2(s, c)


def orthogonality_error(R):
    r"""Frobenius norm of :math:`R^T R - I` (zero for an exact rotation)."""
    R = np.asarray(R, dtype=float)
    return float(np.linalg.norm(R.T @ R - np.eye(3)))
