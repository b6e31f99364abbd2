"""ctypes binding of the geometric control kernels (``controller/csrc``), compiled into the model
library of :mod:`plant._core` by ``pip install``; the maths and its thesis references are in C."""

from __future__ import annotations

import ctypes
from ctypes import c_double, c_int32, c_void_p

from plant._core import lib

__all__ = [
    "lib",
    "CGeometricParams",
    "CReference",
    "GC_INPUT_NONFINITE",
    "GC_NOT_ROTATION",
    "GC_OVERFLOW",
    "GC_OUT_OF_DOMAIN",
    "GC_ZEROED",
    "GC_SATURATED",
]

#: what bb_geometric_sample found (bits of geometric_control.h)
GC_INPUT_NONFINITE, GC_NOT_ROTATION, GC_OVERFLOW, GC_OUT_OF_DOMAIN, GC_ZEROED, GC_SATURATED = 1, 2, 4, 8, 16, 32
#: the most vertices of a segments reference (``BB_REF_MAX_VERTICES`` of reference.h)
REF_MAX_VERTICES = 8


class CGeometricParams(ctypes.Structure):
    """``bb_geometric_params`` of ``geometric_control.h``."""

    _fields_ = [
        ("law", c_int32),
        ("manifold", c_int32),
        ("switching", c_int32),
        ("use_friction", c_int32),
        ("position_control", c_int32),
        ("n_iter", c_int32),
        ("k_p", c_double),
        ("K_d", c_double * 3),
        ("alpha", c_double),
        ("k", c_double),
        ("eta", c_double),
        ("Delta", c_double),
        ("C_p", c_double),
        ("C_d", c_double),
        ("C_i", c_double),
        ("omega_s_dot_max", c_double),
        ("heading", c_double * 3),
    ]


class CReference(ctypes.Structure):
    """``bb_reference`` of ``reference.h``."""

    _fields_ = [
        ("kind", c_int32),
        ("n_vertices", c_int32),
        ("p_d", c_double * 2),
        ("center", c_double * 2),
        ("radius", c_double),
        ("rate", c_double),
        ("vertices", c_double * (2 * REF_MAX_VERTICES)),
        ("t_delta", c_double),
    ]


P = c_void_p
lib.bb_attitude_from_axis.restype, lib.bb_attitude_from_axis.argtypes = None, [P, P, P]
lib.bb_geometric_update.restype, lib.bb_geometric_update.argtypes = ctypes.c_int, [P, P, P, P, P]
lib.bb_geometric_prepare.restype, lib.bb_geometric_prepare.argtypes = None, [P, c_double, P]
lib.bb_geometric_sample.restype = ctypes.c_int
lib.bb_geometric_sample.argtypes = [P, P, c_double, P, P, P]
lib.bb_reference_value.restype, lib.bb_reference_value.argtypes = None, [P, c_double, P]
lib.bb_sgn.restype, lib.bb_sgn.argtypes = c_double, [c_double]
lib.bb_sat.restype, lib.bb_sat.argtypes = c_double, [c_double, c_double]
