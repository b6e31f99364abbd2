r"""Attitude from the accelerometer and magnetometer (section 6-1-4), with the errata's transposes.

The readings are body-frame vectors, so the triad

.. math:: a_1 = \frac{v_a}{\|v_a\|}, \quad a_2 = \frac{v_a\times v_m}{\|v_a\times v_m\|}, \quad
          a_3 = \frac{a_1\times a_2}{\|a_1\times a_2\|}, \qquad M(t) = [a_1\ a_2\ a_3] \quad (6\text{-}12)\text{-}(6\text{-}15)

equals :math:`R_b(t)^T M_0` for the inertial triad :math:`M_0`. With the one-time calibration
:math:`M(0)` taken at :math:`R_b = I`, the measured attitude is :math:`R_y = M(0)\,M(t)^T`, and
the measured inertial body rate is :math:`\omega_y = R_y\,\text{gyro}` (6-17).
"""
import math

import numpy as np

from plant.so3 import cross

__all__ = ["triad", "measured_attitude", "PARALLEL_TOL"]

#: readings whose normalised cross product is shorter than this are treated as parallel
PARALLEL_TOL = 1e-6


def triad(v_a, v_m):
    """``(M, ok)``: the frame [a1 a2 a3] of (6-12)-(6-15); ``ok`` is False for a zero reading or
    parallel readings (then M is the identity and must not be used)."""
    na = math.sqrt(np.sum(v_a * v_a))
    nm = math.sqrt(np.sum(v_m * v_m))
    if not (na > 0.0 and nm > 0.0) or not (math.isfinite(na) and math.isfinite(nm)):
        return np.eye(3), False
    a1 = v_a / na
    c = cross(v_a, v_m)
    nc = math.sqrt(np.sum(c * c))
    if nc < PARALLEL_TOL * na * nm:
        return np.eye(3), False
    a2 = c / nc
    a3 = cross(a1, a2)
    a3 = a3 / math.sqrt(np.sum(a3 * a3))
    M = np.empty((3, 3))
    M[:, 0], M[:, 1], M[:, 2] = a1, a2, a3
    return M, True


def measured_attitude(M0, acc, mag):
    """``(R_y, ok)`` with R_y = M(0) M(t)^T (errata to (6-16)); ``M0`` is the calibration triad."""
    M, ok = triad(acc, mag)
    if not ok:
        return np.eye(3), False
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = M0[i, 0] * M[j, 0] + M0[i, 1] * M[j, 1] + M0[i, 2] * M[j, 2]
    return R, True
