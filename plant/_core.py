"""ctypes binding of the C model core (``plant/csrc``): the one implementation of the plant.

``pip install -e .`` compiles ``plant/csrc/*.c`` into the plain shared library next to this file
(``libballbot.so``, ``.dylib`` or ``.dll``, see ``setup.py``); it has no Python inside, and the
native plant FMUs are built from the same sources. Arrays are float64, C-contiguous, row-major
(a rotation matrix is 9 numbers, ``R[3*i + j]``). Functions here are thin: they allocate the
result arrays and pass pointers; the maths and its thesis references live in the C files.
"""

from __future__ import annotations

import ctypes
import sys
from ctypes import c_char_p, c_double, c_int, c_int32, c_long, c_size_t, c_uint64, c_void_p
from pathlib import Path

import numpy as np

from .signals import Layout, Signal

__all__ = [
    "lib",
    "CModel",
    "CSensors",
    "CRng",
    "CDisturbance",
    "MAX_WHEELS",
    "state_layout",
    "ST_TAU_NONFINITE",
    "ST_DIST_NONFINITE",
    "ST_STATE_NONFINITE",
    "ST_SATURATED",
    "ST_TOO_MANY_SUBSTEPS",
    "library_path",
    "check",
    "model_struct",
    "as_c",
]

MAX_WHEELS = 8
ST_TAU_NONFINITE, ST_DIST_NONFINITE, ST_STATE_NONFINITE, ST_SATURATED, ST_TOO_MANY_SUBSTEPS = 1, 2, 4, 8, 16
_D3 = c_double * 3


def state_layout(n_wheels: int = 3) -> Layout:
    """The C core's state array ``x`` (``BB_X_*`` of ``ballbot.h``), for ``n_wheels`` wheels."""
    return Layout(
        Signal("R_s", (3, 3), "1", "sphere attitude (sphere to inertial)"),
        Signal("R_b", (3, 3), "1", "body attitude (body to inertial)"),
        Signal("p", (2,), "m", "ball-centre position, inertial frame"),
        Signal("omega_s", (3,), "rad/s", "sphere angular velocity, inertial frame"),
        Signal("omega_b", (3,), "rad/s", "body angular velocity, inertial frame"),
        Signal("phi", (n_wheels,), "rad", "wheel angle relative to the body"),
    )


class CModel(ctypes.Structure):
    """``bb_model`` of ``ballbot.h``: physical parameters and the wheel map W (3 x n, row-major)."""

    _fields_ = [
        ("m_s", c_double),
        ("m_b", c_double),
        ("j_s", c_double),
        ("j_b", _D3),
        ("l", c_double),
        ("r_s", c_double),
        ("r_w", c_double),
        ("g", c_double),
        ("D_c1", _D3),
        ("D_v1", _D3),
        ("D_c2", _D3),
        ("D_v2", _D3),
        ("coulomb_width", c_double),
        ("ripple_amplitude", c_double),
        ("ripple_switches", c_double),
        ("ripple_phase", c_double * MAX_WHEELS),
        ("ripple_amplitude2", c_double),
        ("ripple_phase2", c_double * MAX_WHEELS),
        ("tau_max", c_double),
        ("fixed_ball", c_int32),
        ("n_wheels", c_int32),
        ("W", c_double * (3 * MAX_WHEELS)),
    ]


class CSensors(ctypes.Structure):
    """``bb_sensors``: biases, noise standard deviations, encoder resolution, field direction."""

    _fields_ = [
        ("bias", c_double * (9 + MAX_WHEELS)),
        ("sigma", c_double * 4),
        ("enc_quantum", c_double),
        ("m_hat", _D3),
        ("noisy", c_int32),
    ]


class CRng(ctypes.Structure):
    """``bb_rng``: the xoshiro256** state of the sensor-noise generator."""

    _fields_ = [("s", c_uint64 * 4)]


class CDisturbance(ctypes.Structure):
    """``bb_disturbance`` of ``disturbance.h``."""

    _fields_ = [
        ("shape", c_int32),
        ("pad", c_int32),
        ("start", c_double),
        ("duration", c_double),
        ("amplitude", _D3),
        ("period", c_double),
        ("seed", c_uint64),
    ]


def library_path() -> Path:
    """Path of the compiled model library of this platform."""
    name = {"win32": "ballbot.dll", "darwin": "libballbot.dylib"}.get(sys.platform, "libballbot.so")
    return Path(__file__).with_name(name)


def _load():
    path = library_path()
    if not path.exists():
        raise ImportError(
            f"the compiled model library {path} is missing: install the project with "
            f"'pip install -e .' (it compiles plant/csrc with the C compiler)"
        )
    lib = ctypes.CDLL(str(path))
    P = c_void_p
    sigs = {
        "bb_version": (c_int, []),
        "bb_model_size": (c_size_t, []),
        "bb_model_check": (c_int, [P, c_char_p, c_size_t]),
        "bb_omni_layout": (c_int, [c_double, c_int, P, P, c_char_p, c_size_t]),
        "bb_wheel_matrix": (c_int, [P, P, c_int, P, c_char_p, c_size_t]),
        "bb_exp_so3": (None, [P, P]),
        "bb_dexpinv_so3": (None, [P, P, P]),
        "bb_rot_from_theta": (None, [P, P]),
        "bb_solve3": (c_int, [P, P, P]),
        "bb_rotation_problem": (c_int, [P]),
        "bb_so3_errors": (None, [P, P, P, P]),
        "bb_so3_error_rate": (None, [P, P, P, P]),
        "bb_s2_errors": (None, [P, P, P, P]),
        "bb_s2_error_rate": (None, [P, P, P, P, P]),
        "bb_mass_blocks": (None, [P, P, P, P, P, P]),
        "bb_bias": (None, [P, P, P, P, P, P]),
        "bb_friction": (None, [P, P, P, P, P]),
        "bb_input_matrix": (None, [P, P, P]),
        "bb_ball_velocity": (None, [P, P, P]),
        "bb_static_acceleration": (None, [P, P, P]),
        "bb_invert_static_relation": (None, [P, P, c_int, P]),
        "bb_ripple_torque": (None, [P, P, P]),
        "bb_accelerations": (None, [P, P, P, P, P, P, P, P, P]),
        "bb_pendulum_acceleration": (None, [P, P, P, P, P]),
        "bb_partition": (None, [P, P, P, P, c_int, P, P, P, P]),
        "bb_encoder_rates": (None, [P, P, P, P, P]),
        "bb_energy": (c_double, [P, P, P, P]),
        "bb_rkmk4_step": (None, [P, P, P, P, c_double, P]),
        "bb_advance": (c_int, [P, P, P, P, c_double, c_double, c_long]),
        "bb_initial_state": (None, [P, P, P, P, P, P]),
        "bb_rng_seed": (None, [P, c_uint64]),
        "bb_rng_normal": (c_double, [P]),
        "bb_sensors_check": (c_int, [c_int, P, P, c_double, P, c_char_p, c_size_t]),
        "bb_sensors_init": (None, [P, c_int, P, P, c_double, P]),
        "bb_sensor_readings": (None, [P, c_int, P, P, P, P, P, P, P, P]),
        "bb_fill_outputs": (None, [P, P, P, P, P]),
        "bb_disturbance_value": (None, [P, c_double, P]),
    }
    for name, (res, args) in sigs.items():
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
    if lib.bb_model_size() != ctypes.sizeof(CModel):
        raise ImportError(
            f"{path} does not match plant/_core.py (bb_model size {lib.bb_model_size()} != "
            f"{ctypes.sizeof(CModel)}): rebuild with 'pip install -e .'"
        )
    return lib


lib = _load()
#: most internal steps of one bb_advance (``BB_MAX_SUBSTEPS`` of ballbot.h, its one definition)
MAX_SUBSTEPS = c_long.in_dll(lib, "bb_max_substeps").value


def as_c(x):
    """``x`` as a C-contiguous float64 array (no copy when it already is one), to pass by pointer."""
    return np.ascontiguousarray(x, dtype=float)


def check(ok, buf):
    """Raise ``ValueError`` with the C core's message when a check function returned 0."""
    if not ok:
        raise ValueError(buf.value.decode())


def model_struct(p, W=None, fixed_ball=False) -> CModel:
    """The C core's ``bb_model`` for a :class:`~plant.params.BallbotParams` and a wheel map W
    (3 x n; default: zeros for three wheels, enough for the parameter checks).

    Raises ``ValueError`` naming the first non-physical parameter.
    """
    given = W is not None
    W = np.zeros((3, 3)) if W is None else np.ascontiguousarray(W, dtype=float)
    m = CModel(
        m_s=p.m_s,
        m_b=p.m_b,
        j_s=p.j_s,
        l=p.l,
        r_s=p.r_s,
        r_w=p.r_w,
        g=p.g,
        coulomb_width=p.coulomb_width,
        ripple_amplitude=p.ripple_amplitude,
        ripple_switches=p.ripple_switches,
        ripple_amplitude2=p.ripple_amplitude2,
        tau_max=p.tau_max,
        fixed_ball=int(fixed_ball),
        n_wheels=W.shape[1],
    )
    for name in ("j_b", "D_c1", "D_v1", "D_c2", "D_v2"):
        getattr(m, name)[:] = [float(v) for v in getattr(p, name)]
    if given:  # the per-wheel ripple phases for these wheels (without W: as many as there are)
        p = p.for_wheels(W.shape[1])
    for name in ("ripple_phase", "ripple_phase2"):
        getattr(m, name)[: len(getattr(p, name))] = [float(v) for v in getattr(p, name)]
    m.W[: W.size] = W.ravel().tolist()
    msg = ctypes.create_string_buffer(256)
    check(lib.bb_model_check(ctypes.byref(m), msg, 256), msg)
    return m
