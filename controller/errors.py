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

import ctypes

import numpy as np

from plant._core import as_c

from ._core import lib

__all__ = ["so3_errors", "so3_error_rate", "s2_errors", "s2_error_rate", "sgn", "sat"]


def so3_errors(R, Rd):
    """Return ``(phi, e_R)`` of (3-35), (3-36) for (3, 3) rotations ``R`` and ``Rd`` (C kernel)."""
    phi, e_R = ctypes.c_double(), np.empty(3)
    lib.bb_so3_errors(as_c(R).ctypes, as_c(Rd).ctypes, ctypes.byref(phi), e_R.ctypes)
    return phi.value, e_R


def so3_error_rate(R, Rd, e_w):
    r"""Time derivative of e_R for the inertial rate error ``e_w`` (errata to 5-3-3):
    :math:`\dot e_R = \tfrac12(\operatorname{tr}(R_e) I - R_e^T) R^T e_\omega`."""
    out = np.empty(3)
    lib.bb_so3_error_rate(as_c(R).ctypes, as_c(Rd).ctypes, as_c(e_w).ctypes, out.ctypes)
    return out


def s2_errors(b3, bd):
    """Return ``(phi, e_b3)`` of (5-2) and (5-5) (errata: e_b3 = b_d x b3)."""
    phi, e = ctypes.c_double(), np.empty(3)
    lib.bb_s2_errors(as_c(b3).ctypes, as_c(bd).ctypes, ctypes.byref(phi), e.ctypes)
    return phi.value, e


def s2_error_rate(b3, bd, w, wd):
    """Time derivative of e_b3 for body rate ``w`` and desired rate ``wd`` (both inertial)."""
    out = np.empty(3)
    lib.bb_s2_error_rate(as_c(b3).ctypes, as_c(bd).ctypes, as_c(w).ctypes, as_c(wd).ctypes, out.ctypes)
    return out


def sgn(x):
    """Standard sign, elementwise: +1 for x > 0 (errata: (5-41) prints it inverted); the C kernel's."""
    return np.array([lib.bb_sgn(float(v)) for v in np.ravel(x)])


def sat(x, delta):
    """Boundary-layer saturation, elementwise: x/delta inside |x| <= delta, sgn(x) outside (5-58);
    the C kernel's."""
    return np.array([lib.bb_sat(float(v), float(delta)) for v in np.ravel(x)])
