"""ctypes binding of the geometric observer kernels (``observer/csrc``), compiled into the model
library of :mod:`plant._core` by ``pip install``; the maths and its thesis references are in C."""

from __future__ import annotations

import ctypes
from ctypes import c_double, c_int, c_int32, c_void_p

from plant._core import lib

__all__ = ["lib", "CObserverParams", "OBS_DIAG"]

OBS_DIAG = 11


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
    ]


P = c_void_p
lib.bb_triad.restype, lib.bb_triad.argtypes = c_int, [P, P, P]
lib.bb_measured_attitude.restype, lib.bb_measured_attitude.argtypes = c_int, [P, P, P, P]
lib.bb_observer_correct.restype, lib.bb_observer_correct.argtypes = None, [P, P, P, P, P, c_double, P]
