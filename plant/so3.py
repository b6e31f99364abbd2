r"""Geometry on SO(3) and S^2 used by every component: the floor the controllers, observers and
metrics build on.

The exponential map, the inverse of its derivative, the initial attitude and the error functions
are the C core's (``plant/csrc/ballbot_model.c``, the plant integrator's own); the rest is small
numpy.

Errors on SO(3), with :math:`R_e = R_d^T R` (3-34):

.. math::
    \phi(R_e) = \tfrac12\operatorname{tr}(I - R_e), \quad
    e_R = \tfrac12 (R_d^T R - R^T R_d)^\vee, \quad
    e_\omega = \omega - \omega_d, \quad
    \dot e_R = \tfrac12\big(\operatorname{tr}(R_e) I - R_e^T\big) R^T e_\omega

and on S^2, with :math:`b_3 = R e_3`:

.. math::
    \phi(b_3, b_d) = 1 - b_d^T b_3, \quad e_{b_3} = b_d \times b_3, \quad
    \dot e_{b_3} = \tilde b_3 \tilde b_d\,\omega_d - \tilde b_d \tilde b_3\,\omega

((5-5) and the last line of the derivation in 5-3-3, as corrected in the errata; all angular
velocities inertial).
Conventions: ``hat(a) @ b == np.cross(a, b)`` (thesis (3-1), (3-2)); rotation matrices map the
moving frame into the inertial frame.
"""

import ctypes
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
    "euler_from_rotation",
    "so3_errors",
    "so3_error_rate",
    "s2_errors",
    "s2_error_rate",
]


def hat(a) -> np.ndarray:
    r"""Skew-symmetric (tilde) matrix of a 3-vector, thesis (3-1).

    .. math:: \tilde a b = a \times b
    """
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]], dtype=float)


def vee(A) -> np.ndarray:
    r"""Inverse of :func:`hat`, thesis (3-3): :math:`\tilde a^\vee = a`.

    Uses the antisymmetric part, so ``vee(A)`` of a non-skew ``A`` equals ``vee((A - A.T) / 2)``.
    """
    return np.array([0.5 * (A[2, 1] - A[1, 2]), 0.5 * (A[0, 2] - A[2, 0]), 0.5 * (A[1, 0] - A[0, 1])], dtype=float)


def exp_so3(w) -> np.ndarray:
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


def dexpinv_so3(w, v) -> np.ndarray:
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


def rot_x(t) -> np.ndarray:
    """Elementary rotation about x by ``t`` rad (section 5-5-1)."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(t) -> np.ndarray:
    """Elementary rotation about y by ``t`` rad (section 5-5-1)."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(t) -> np.ndarray:
    """Elementary rotation about z by ``t`` rad (section 5-5-1)."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_from_theta(theta) -> np.ndarray:
    r"""Initial attitude of sections 5-5-1, 6-2-3, 6-3-1 and (7-9), as the product written there.

    .. math:: R = R_z(\theta_3)\, R_y(\theta_2)\, R_x(\theta_1)

    (see the errata: the label "x-y'-z''" describes this product loosely).
    """
    R = np.empty((3, 3))
    lib.bb_rot_from_theta(as_c(theta).ctypes, R.ctypes.data)
    return R


def rotation_angle(R) -> float | np.ndarray:
    r"""Rotation angle of ``R`` in [0, pi], robust near 0 and pi; ``R`` of shape (3, 3) gives a
    float, a stack (..., 3, 3) an array of angles.

    .. math:: \theta = \operatorname{atan2}(\|\tfrac12(R - R^T)^\vee\|, (\operatorname{tr} R - 1)/2)
    """
    R = np.asarray(R, dtype=float)
    skew = 0.5 * np.stack((R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]), -1)
    angle = np.arctan2(np.linalg.norm(skew, axis=-1), 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0))
    return float(angle) if angle.ndim == 0 else angle


def orthogonality_error(R) -> float:
    r"""Frobenius norm of :math:`R^T R - I` (zero for an exact rotation)."""
    R = np.asarray(R, dtype=float)
    return float(np.linalg.norm(R.T @ R - np.eye(3)))


def euler_from_rotation(R) -> np.ndarray:
    r"""Angles of :math:`R = R_z(\theta_3)R_y(\theta_2)R_x(\theta_1)` with atan2 (errata to 7-2-3),
    the inverse of :func:`rot_from_theta` for :math:`|\theta_2| < \pi/2`.

    .. math:: \theta_1 = \operatorname{atan2}(R_{32}, R_{33}), \quad
              \theta_2 = \operatorname{atan2}(-R_{31}, \sqrt{R_{32}^2 + R_{33}^2}), \quad
              \theta_3 = \operatorname{atan2}(R_{21}, R_{11})

    Parameters
    ----------
    R : (3, 3) array_like
        Rotation matrix.

    Returns
    -------
    (3,) ndarray
        :math:`(\theta_1, \theta_2, \theta_3)` in rad.
    """
    return np.array(
        [math.atan2(R[2][1], R[2][2]), math.atan2(-R[2][0], math.hypot(R[2][1], R[2][2])), math.atan2(R[1][0], R[0][0])]
    )


def so3_errors(R, Rd) -> tuple[float, np.ndarray]:
    """Return ``(phi, e_R)`` of (3-35), (3-36) for (3, 3) rotations ``R`` and ``Rd`` (C kernel)."""
    phi, e_R = ctypes.c_double(), np.empty(3)
    lib.bb_so3_errors(as_c(R).ctypes, as_c(Rd).ctypes, ctypes.byref(phi), e_R.ctypes)
    return phi.value, e_R


def so3_error_rate(R, Rd, e_w) -> np.ndarray:
    r"""Time derivative of e_R for the inertial rate error ``e_w`` (errata to 5-3-3):
    :math:`\dot e_R = \tfrac12(\operatorname{tr}(R_e) I - R_e^T) R^T e_\omega`, shape (3,)."""
    out = np.empty(3)
    lib.bb_so3_error_rate(as_c(R).ctypes, as_c(Rd).ctypes, as_c(e_w).ctypes, out.ctypes)
    return out


def s2_errors(b3, bd) -> tuple[float, np.ndarray]:
    """Return ``(phi, e_b3)`` of (5-2) and (5-5) (errata: e_b3 = b_d x b3) for unit (3,) axes."""
    phi, e = ctypes.c_double(), np.empty(3)
    lib.bb_s2_errors(as_c(b3).ctypes, as_c(bd).ctypes, ctypes.byref(phi), e.ctypes)
    return phi.value, e


def s2_error_rate(b3, bd, w, wd) -> np.ndarray:
    """Time derivative of e_b3, shape (3,), for body rate ``w`` and desired rate ``wd`` (both
    inertial)."""
    out = np.empty(3)
    lib.bb_s2_error_rate(as_c(b3).ctypes, as_c(bd).ctypes, as_c(w).ctypes, as_c(wd).ctypes, out.ctypes)
    return out
