"""ctypes binding of the geometric control kernels (``controller/csrc``), compiled into the model
library of :mod:`plant._core` by ``pip install``; the maths and its thesis references are in C."""

from __future__ import annotations

import ctypes
from ctypes import c_double, c_int32, c_void_p

from plant._core import lib

__all__ = ["lib", "CGeometricParams"]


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


P = c_void_p
for _name, _args in {
    "bb_attitude_from_axis": [P, P, P],
    "bb_geometric_update": [P, P, P, P, P],
}.items():
    _f = getattr(lib, _name)
    _f.restype, _f.argtypes = (ctypes.c_int if _name == "bb_geometric_update" else None), _args
lib.bb_sgn.restype, lib.bb_sgn.argtypes = c_double, [c_double]
lib.bb_sat.restype, lib.bb_sat.argtypes = c_double, [c_double, c_double]
