"""ctypes binding of the geometric observer kernels (``observer/csrc``), compiled into the model
library of :mod:`plant._core` by ``pip install``; the maths and its thesis references are in C."""

from __future__ import annotations

import ctypes
from ctypes import c_double, c_int, c_int32, c_long, c_void_p

from plant._core import lib

__all__ = [
    "lib",
    "CObserverParams",
    "OBS_STARTED",
    "OBS_CORRECTING",
    "OBS_FALLBACK",
    "CEkfParams",
    "OBS_DIAG",
    "EKF_NO_ACC",
    "EKF_NO_MAG",
    "EKF_NOT_PD",
]

OBS_DIAG = 11
#: the geometric observer's flags (``BB_OBS_*`` of geometric_observer.h)
OBS_STARTED, OBS_CORRECTING, OBS_FALLBACK = 0, 1, 2
#: the EKF's status bits (``ekf.h``)
EKF_NO_ACC, EKF_NO_MAG, EKF_NOT_PD = 32, 64, 128


class CObserverParams(ctypes.Structure):
    """``bb_observer_params`` of ``geometric_observer.h``."""

    _fields_ = [
        ("kind", c_int32),
        ("form", c_int32),
        ("alpha", c_double),
        ("L1", c_double * 3),
        ("L2", c_double * 3),
        ("L3", c_double * 3),
        ("L4", c_double * 3),
        ("C", c_double * 9),
        ("C_inv", c_double * 9),
        ("M0", c_double * 9),
        ("h_int", c_double),
        ("init_from_measurement", c_int32),
        ("max_substeps", c_int32),
    ]


class CEkfParams(ctypes.Structure):
    """``bb_ekf_params`` of ``ekf.h``."""

    _fields_ = [
        ("var_gyro", c_double),
        ("var_acc", c_double),
        ("var_mag", c_double),
        ("var_enc", c_double),
        ("enc_quantum", c_double),
        ("q_omega_b", c_double),
        ("q_omega_s", c_double),
        ("var_dist", c_double * 3),
        ("v_acc", c_double * 3),
        ("v_mag", c_double * 3),
        ("eps", c_double),
    ]


P = c_void_p
lib.bb_triad.restype, lib.bb_triad.argtypes = c_int, [P, P, P]
lib.bb_measured_attitude.restype, lib.bb_measured_attitude.argtypes = c_int, [P, P, P, P]
lib.bb_observer_correct.restype, lib.bb_observer_correct.argtypes = None, [P, P, P, P, P, c_double, P]
lib.bb_observer_setup.restype, lib.bb_observer_setup.argtypes = c_int, [P, P, P, P]
lib.bb_observer_reset.restype, lib.bb_observer_reset.argtypes = None, [P, P, P, P]
lib.bb_observer_update.restype = c_int
lib.bb_observer_update.argtypes = [P, P, P, P, P, P, P, P, P, P, P, c_double, P]
lib.bb_ekf_predict.restype = c_int
lib.bb_ekf_predict.argtypes = [P, P, P, P, P, P, c_double, c_double, c_long]
lib.bb_ekf_correct.restype = c_int
lib.bb_ekf_correct.argtypes = [P, P, P, P, P, P, P, P, P, c_double, P, P]
lib.bb_ekf_error.restype, lib.bb_ekf_error.argtypes = None, [P, P, P, P, P]
