"""SO(3) math used by every component.

The exponential map, the inverse of its derivative and the initial attitude are the C core's
(``plant/csrc/ballbot_model.c``, the plant integrator's own); the rest is small numpy.
Conventions: ``hat(a) @ b == np.cross(a, b)`` (thesis (3-1), (3-2)); rotation matrices map the
moving frame into the inertial frame.
"""

import math

import numpy as np

from ._core import as_c, lib

__all__ = [
    "hat",
    "vee",
    "exp_so3",
    "dexpinv_so3",
    "rot_x",
    "rot_y",
    "rot_z",
    "rot_from_theta",
    "rotation_angle",
    "orthogonality_error",
]


def hat(a):
    r"""Skew-symmetric (tilde) matrix of a 3-vector, thesis (3-1).

    .. math:: \tilde a b = a \times b
    """
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]], dtype=float)


def vee(A):
    r"""Inverse of :func:`hat`, thesis (3-3): :math:`\tilde a^\vee = a`.

    Uses the antisymmetric part, so ``vee(A)`` of a non-skew ``A`` equals ``vee((A - A.T) / 2)``.
    """
    return np.array([0.5 * (A[2, 1] - A[1, 2]), 0.5 * (A[0, 2] - A[2, 0]), 0.5 * (A[1, 0] - A[0, 1])], dtype=float)


def exp_so3(w):
    r"""Exponential map so(3) -> SO(3) (Rodrigues' formula), shape (3, 3).

    .. math:: \exp(\tilde w) = I + \frac{\sin\theta}{\theta}\tilde w
              + \frac{1-\cos\theta}{\theta^2}\tilde w^2, \quad \theta = \|w\|

    Parameters
    ----------
    w : (3,) array_like
        Rotation vector (rad).
    """
    R = np.empty((3, 3))
    lib.bb_exp_so3(as_c(w).ctypes, R.ctypes.data)
    return R


def dexpinv_so3(w, v):
    r"""Inverse of the (right-trivialised) derivative of :func:`exp_so3`, applied to ``v``.

    If :math:`R(t) = \exp(\tilde\Theta(t)) R_0` and :math:`\dot R R^T = \tilde\omega` (inertial
    angular velocity), then :math:`\dot\Theta = \mathrm{dexp}^{-1}_{\Theta}\,\omega` with

    .. math:: \mathrm{dexp}^{-1}_{\Theta} = I - \tfrac12\tilde\Theta
              + \frac{1}{\theta^2}\Big(1 - \frac{\theta}{2}\cot\frac{\theta}{2}\Big)\tilde\Theta^2 .

    This is exact (no truncated commutator series), valid for :math:`\theta < 2\pi`.
    """
    out = np.empty(3)
    lib.bb_dexpinv_so3(as_c(w).ctypes, as_c(v).ctypes, out.ctypes.data)
    return out


def rot_x(t):
    """Elementary rotation about x by ``t`` rad (section 5-5-1)."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(t):
    """Elementary rotation about y by ``t`` rad (section 5-5-1)."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(t):
    """Elementary rotation about z by ``t`` rad (section 5-5-1)."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_from_theta(theta):
    r"""Initial attitude of sections 5-5-1, 6-2-3, 6-3-1 and (7-9), as the product written there.

    .. math:: R = R_z(\theta_3)\, R_y(\theta_2)\, R_x(\theta_1)

    (see the errata: the label "x-y'-z''" describes this product loosely).
    """
    R = np.empty((3, 3))
    lib.bb_rot_from_theta(as_c(theta).ctypes, R.ctypes.data)
    return R


def rotation_angle(R):
    r"""Rotation angle of ``R`` in [0, pi], robust near 0 and pi; ``R`` of shape (3, 3) gives a
    float, a stack (..., 3, 3) an array of angles.

    .. math:: \theta = \operatorname{atan2}(\|\tfrac12(R - R^T)^\vee\|, (\operatorname{tr} R - 1)/2)
    """
    R = np.asarray(R, dtype=float)
    skew = 0.5 * np.stack((R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]), -1)
    angle = np.arctan2(np.linalg.norm(skew, axis=-1), 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0))
    return float(angle) if angle.ndim == 0 else angle


def orthogonality_error(R):
    r"""Frobenius norm of :math:`R^T R - I` (zero for an exact rotation)."""
    R = np.asarray(R, dtype=float)
    return float(np.linalg.norm(R.T @ R - np.eye(3)))
