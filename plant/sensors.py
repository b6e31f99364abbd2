r"""Sensor models of section 6-1 (with the encoder correction of the errata).

.. math::
    \text{gyro} &= R_b^T\omega_b + b_g + n_g \quad\text{(body frame, (6-3))} \\
    \text{acc} &= \frac{R_b^T e_3 + b_a + n_a}{\|\cdot\|} \quad\text{(6-5)}, \qquad
    \text{mag} = \frac{R_b^T \hat m + b_m + n_m}{\|\cdot\|} \quad\text{(6-6)} \\
    \text{enc} &= q\,\mathrm{round}\big((\varphi + b_e + n_e)/q\big), \quad
    \dot\varphi = \frac{r_s}{r_w} W^T R_b^T(\omega_s - \omega_b)

with white noise ``n`` drawn per communication point and ``q`` the encoder resolution (no
rounding when q = 0).
"""
import numpy as np
from numba import njit

from . import dynamics as dyn
from .so3 import mat_t_vec

__all__ = ["sensor_readings", "fill_outputs", "N_NOISE"]

#: number of standard-normal draws per sample: gyro (3), acc (3), mag (3), enc (3)
N_NOISE = 12


@njit(cache=True)
def _unit(v):
    n = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n == 0.0:
        return v.copy()
    return v / n


@njit(cache=True)
def sensor_readings(Rb, wb, phi, m_hat, bias, sigma, quantum, z):
    """Readings ``(gyro, acc, mag, enc)``.

    Parameters
    ----------
    Rb : (3, 3) ndarray
        Body attitude (body to inertial).
    wb : (3,) ndarray
        Body angular velocity, inertial frame (rad/s).
    phi : (3,) ndarray
        Wheel angles relative to the body (rad).
    m_hat : (3,) ndarray
        Unit magnetic-field direction, inertial frame.
    bias : (12,) ndarray
        Constant biases of gyro, acc, mag, enc.
    sigma : (4,) ndarray
        Noise standard deviations of gyro, acc, mag, enc.
    quantum : float
        Encoder resolution (rad), 0 = continuous.
    z : (12,) ndarray
        Standard-normal draws (zeros when noise is off).
    """
    gyro = mat_t_vec(Rb, wb) + bias[0:3] + sigma[0] * z[0:3]
    acc = _unit(Rb[2, :] + bias[3:6] + sigma[1] * z[3:6])
    mag = _unit(mat_t_vec(Rb, m_hat) + bias[6:9] + sigma[2] * z[6:9])
    enc = phi + bias[9:12] + sigma[3] * z[9:12]
    if quantum > 0.0:
        enc = quantum * np.round(enc / quantum)
    return gyro, acc, mag, enc


@njit(cache=True)
def fill_outputs(P, x, m_hat, bias, sigma, quantum, z, y):
    """Write the plant's real outputs (order of :data:`plant.system.OUTPUTS`) into ``y``."""
    Rb = x[dyn.X_RB:dyn.X_RB + 9].copy().reshape(3, 3)
    ws = x[dyn.X_WS:dyn.X_WS + 3]
    wb = x[dyn.X_WB:dyn.X_WB + 3]
    y[0:9] = x[dyn.X_RB:dyn.X_RB + 9]
    y[9:18] = x[dyn.X_RS:dyn.X_RS + 9]
    y[18:21] = wb
    y[21:24] = ws
    y[24:26] = x[dyn.X_P:dyn.X_P + 2]
    y[26] = P[dyn.I_RS] * ws[1]
    y[27] = -P[dyn.I_RS] * ws[0]
    y[28:31] = Rb[:, 2]
    gyro, acc, mag, enc = sensor_readings(Rb, wb, x[dyn.X_PHI:], m_hat, bias, sigma, quantum, z)
    y[31:34] = gyro
    y[34:37] = acc
    y[37:40] = mag
    y[40:43] = enc
    y[43] = dyn.energy(P, Rb, ws, wb)
