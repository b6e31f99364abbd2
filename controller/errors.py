r"""Error functions on SO(3) (section 3-3) and S^2 (section 5-2), all angular velocities inertial.

SO(3), with :math:`R_e = R_d^T R` (3-34):

.. math::
    \phi(R_e) = \tfrac12\operatorname{tr}(I - R_e), \quad
    e_R = \tfrac12 (R_d^T R - R^T R_d)^\vee, \quad
    e_\omega = \omega - \omega_d, \quad
    \dot e_R = \tfrac12\big(\operatorname{tr}(R_e) I - R_e^T\big) R^T e_\omega

S^2, with :math:`b_3 = R e_3`:

.. math::
    \phi(b_3, b_d) = 1 - b_d^T b_3, \quad e_{b_3} = b_d \times b_3, \quad
    \dot e_{b_3} = \tilde b_3 \tilde b_d\,\omega_d - \tilde b_d \tilde b_3\,\omega

(5-5) and the last line of the derivation in 5-3-3, as corrected in the errata.
"""

import numpy as np
from numba import njit

from plant.so3 import cross, mat_mul, mat_t_vec, vee

__all__ = ["so3_errors", "so3_error_rate", "s2_errors", "s2_error_rate", "sgn", "sat"]


@njit(cache=True)
def so3_errors(R, Rd):
    """Return ``(phi, e_R)`` of (3-35), (3-36)."""
    Re = mat_mul(Rd.T.copy(), R)                       # (3-34)
    phi = 0.5 * (3.0 - (Re[0, 0] + Re[1, 1] + Re[2, 2]))  # (3-35)
    e_R = 0.5 * vee(Re - Re.T)                          # (3-36)
    return phi, e_R


@njit(cache=True)
def so3_error_rate(R, Rd, e_w):
    """Time derivative of e_R for the inertial rate error ``e_w`` (errata to 5-3-3)."""
    Re = mat_mul(Rd.T.copy(), R)
    tr = Re[0, 0] + Re[1, 1] + Re[2, 2]
    ew_b = mat_t_vec(R, e_w)                            # body-frame rate error R^T e_w
    out = np.empty(3)
    for i in range(3):
        s = tr * ew_b[i]
        for j in range(3):
            s -= Re[j, i] * ew_b[j]
        out[i] = 0.5 * s
    return out


@njit(cache=True)
def s2_errors(b3, bd):
    """Return ``(phi, e_b3)`` of (5-2) and (5-5) (errata: e_b3 = b_d x b3)."""
    return 1.0 - (bd[0] * b3[0] + bd[1] * b3[1] + bd[2] * b3[2]), cross(bd, b3)


@njit(cache=True)
def s2_error_rate(b3, bd, w, wd):
    """Time derivative of e_b3 for body rate ``w`` and desired rate ``wd`` (both inertial)."""
    return cross(b3, cross(bd, wd)) - cross(bd, cross(b3, w))


@njit(cache=True)
def sgn(x):
    """Standard sign, elementwise: +1 for x > 0 (errata: (5-41) prints it inverted)."""
    return np.sign(x)


@njit(cache=True)
def sat(x, delta):
    """Boundary-layer saturation, elementwise: x/delta inside |x| <= delta, sgn(x) outside (5-58)."""
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        y = x[i] / delta
        out[i] = 1.0 if y > 1.0 else (-1.0 if y < -1.0 else y)
    return out
