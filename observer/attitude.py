r"""Attitude from the accelerometer and magnetometer (section 6-1-4), with the errata's transposes.

The readings are body-frame vectors, so the triad

.. math:: a_1 = \frac{v_a}{\|v_a\|}, \quad a_2 = \frac{v_a\times v_m}{\|v_a\times v_m\|}, \quad
          a_3 = \frac{a_1\times a_2}{\|a_1\times a_2\|}, \qquad M(t) = [a_1\ a_2\ a_3]
          \quad (6\text{-}12)\text{-}(6\text{-}15)

equals :math:`R_b(t)^T M_0` for the inertial triad :math:`M_0`. With the one-time calibration
:math:`M(0)` taken at :math:`R_b = I`, the measured attitude is :math:`R_y = M(0)\,M(t)^T`, and
the measured inertial body rate is :math:`\omega_y = R_y\,\text{gyro}` (6-17).
"""

import numpy as np

from plant._core import as_c

from ._core import lib

__all__ = ["triad", "calibration_triad", "measured_attitude", "PARALLEL_TOL"]

#: readings whose normalised cross product is shorter than this are treated as parallel (C kernel)
PARALLEL_TOL = 1e-6


def triad(v_a, v_m) -> tuple[np.ndarray, bool]:
    """``(M, ok)``: the frame [a1 a2 a3] of (6-12)-(6-15) (observer/csrc); ``ok`` is False for a
    zero, non-finite or parallel pair of readings (then M is the identity and must not be used)."""
    M = np.empty((3, 3))
    ok = lib.bb_triad(as_c(v_a).ctypes, as_c(v_m).ctypes, M.ctypes)
    return M, bool(ok)


def calibration_triad(acc_cal, mag_cal) -> np.ndarray:
    """The calibration triad M(0) of the readings at R_b = I, or ``ValueError`` naming the
    parameters ``acc_cal`` and ``mag_cal`` when they are zero or parallel."""
    M0, ok = triad(np.asarray(acc_cal, float), np.asarray(mag_cal, float))
    if not ok:
        raise ValueError("parameters 'acc_cal' and 'mag_cal' must be non-zero and not parallel")
    return M0


def measured_attitude(M0, acc, mag) -> tuple[np.ndarray, bool]:
    """``(R_y, ok)`` with R_y = M(0) M(t)^T (errata to (6-16)); ``M0`` is the calibration triad."""
    R = np.empty((3, 3))
    ok = lib.bb_measured_attitude(as_c(M0).ctypes, as_c(acc).ctypes, as_c(mag).ctypes, R.ctypes)
    return R, bool(ok)
