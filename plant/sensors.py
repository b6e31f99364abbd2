r"""Sensor models of section 6-1 (with the encoder correction of the errata), from the C core.

.. math::
    \text{gyro} &= R_b^T\omega_b + b_g + n_g \quad\text{(body frame, (6-3))} \\
    \text{acc} &= \frac{R_b^T e_3 + b_a + n_a}{\|\cdot\|} \quad\text{(6-5)}, \qquad
    \text{mag} = \frac{R_b^T \hat m + b_m + n_m}{\|\cdot\|} \quad\text{(6-6)} \\
    \text{enc} &= q\,\mathrm{round}\big((\varphi + b_e + n_e)/q\big)

with white noise ``n`` drawn per communication point (``plant/csrc/ballbot_sensors.c``) and
``q`` the encoder resolution (no rounding when q = 0).
"""

import ctypes

import numpy as np

from . import _core

__all__ = ["sensor_readings"]


def sensor_readings(
    Rb, wb, phi, m_hat, bias, sigma, quantum, z
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Readings ``(gyro, acc, mag, enc)`` for given standard-normal draws ``z``.

    Parameters
    ----------
    Rb : (3, 3) array_like
        Body attitude (body to inertial).
    wb : (3,) array_like
        Body angular velocity, inertial frame (rad/s).
    phi : (n,) array_like
        Wheel angles relative to the body (rad).
    m_hat : (3,) array_like
        Magnetic-field direction, inertial frame (normalised here).
    bias : (9 + n,) array_like
        Constant biases of gyro, acc, mag, enc.
    sigma : (4,) array_like
        Noise standard deviations of gyro, acc, mag, enc.
    quantum : float
        Encoder resolution (rad), 0 = continuous.
    z : (9 + n,) array_like
        Standard-normal draws (zeros for noise-free readings).
    """
    a = _core.as_c
    phi, bias, sigma, z = a(phi), a(bias), a(sigma), a(z)
    n = phi.shape[0]
    s = _core.CSensors()
    _core.lib.bb_sensors_init(ctypes.byref(s), n, bias.ctypes.data, sigma.ctypes.data, float(quantum), a(m_hat).ctypes)
    gyro, acc, mag, enc = np.empty(3), np.empty(3), np.empty(3), np.empty(n)
    _core.lib.bb_sensor_readings(
        ctypes.byref(s),
        n,
        a(Rb).ctypes,
        a(wb).ctypes,
        phi.ctypes.data,
        z.ctypes.data,
        gyro.ctypes.data,
        acc.ctypes.data,
        mag.ctypes.data,
        enc.ctypes.data,
    )
    return gyro, acc, mag, enc
