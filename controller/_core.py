"""ctypes binding of the control kernels (``controller/csrc``: geometric laws, references, trajectory
planner and tracker, ripple canceller), compiled into the model library of :mod:`plant._core` by
``pip install``; the maths and its thesis references are in C."""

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


class CTrajParams(ctypes.Structure):
    """``bb_traj_params`` of ``trajectory.h``."""

    _fields_ = [
        ("path", CReference),
        ("lead_in", c_double),
        ("h", c_double),
        ("h_int", c_double),
        ("n", c_int32),
        ("jacobian_stride", c_int32),
        ("max_iter", c_int32),
        ("use_friction", c_int32),
        ("tol", c_double),
        ("q_p", c_double),
        ("q_v", c_double),
        ("q_w", c_double),
        ("r", c_double),
        ("max_tilt", c_double),
        ("max_torque", c_double),
        ("w_limit", c_double),
        ("k_theta", c_double),
        ("k_omega_b", c_double),
        ("k_omega_s", c_double),
        ("k_p", c_double),
        ("k_i", c_double),
        ("k_u", c_double),
        ("v_min", c_double),
        ("tau_sat", c_double),
    ]


#: sizes of trajectory.h: error state, with the integral, one planned sample, the plan's diagnostics
TRAJ_ND, TRAJ_NA, TRAJ_NS, TRAJ_INFO = 11, 13, 17, 7
#: status bits of bb_traj_plan
PLAN_NOT_CONVERGED, PLAN_TILT, PLAN_FAILED = 1, 2, 8
#: bits of bb_traj_track: beyond the horizon, torque clipped at tau_sat, torque not finite
TRACK_BEYOND, TRACK_CLIPPED, TRACK_NONFINITE = 1, 2, 4
lib.bb_traj_workspace.restype, lib.bb_traj_workspace.argtypes = ctypes.c_size_t, [ctypes.c_int, ctypes.c_int]
lib.bb_traj_params_size.restype, lib.bb_traj_params_size.argtypes = ctypes.c_size_t, []
lib.bb_traj_check.restype, lib.bb_traj_check.argtypes = (
    ctypes.c_int,
    [P, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t],
)
lib.bb_traj_reference.restype, lib.bb_traj_reference.argtypes = None, [P, P, c_double, P]
lib.bb_traj_plan.restype, lib.bb_traj_plan.argtypes = ctypes.c_int, [P, P, P, P, P, P, P, P, P]
lib.bb_traj_track.restype = ctypes.c_int
lib.bb_traj_track.argtypes = [P, ctypes.c_int, P, P, P, P, c_double, P, P, P]


class CRippleParams(ctypes.Structure):
    """``bb_ripple_params`` of ``ripple.h``."""

    _fields_ = [
        ("switches", c_double),
        ("harmonics", c_int32),
        ("span", c_int32),
        ("amplitude_prior", c_double),
        ("memory", c_double),
        ("highpass", c_double),
        ("residual_noise", c_double),
        ("threshold", c_double),
        ("tau_max", c_double),
        ("cancel", c_int32),
        ("use_friction", c_int32),
    ]


#: the limits of ripple.h (BB_RIP_MAX_HARMONICS, BB_RIP_MAX_SPAN), read from the library
RIP_MAX_HARMONICS = ctypes.c_int.in_dll(lib, "bb_ripple_max_harmonics").value
RIP_MAX_SPAN = ctypes.c_int.in_dll(lib, "bb_ripple_max_span").value
#: sizes and status bits of ripple.h
RIP_OUT_PER_WHEEL = 5
RIP_INPUT_NONFINITE, RIP_NOT_ROTATION, RIP_NONFINITE = 1, 2, 4
lib.bb_ripple_check.restype = ctypes.c_int
lib.bb_ripple_check.argtypes = [P, ctypes.c_char_p, ctypes.c_size_t]
lib.bb_ripple_coefficients.restype, lib.bb_ripple_coefficients.argtypes = ctypes.c_int, [P, ctypes.c_int]
lib.bb_ripple_state_size.restype, lib.bb_ripple_state_size.argtypes = ctypes.c_size_t, [P, ctypes.c_int]
lib.bb_ripple_reset.restype, lib.bb_ripple_reset.argtypes = None, [P, ctypes.c_int, P]
lib.bb_ripple_update.restype = ctypes.c_int
lib.bb_ripple_update.argtypes = [P, P, P, P, P, P, P, P, c_double, P, P]
