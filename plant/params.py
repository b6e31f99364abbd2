"""Named, validated parameter sets of the ballbot plant (thesis Tables 5-1 and 7-1).

Every field carries its unit and meaning in ``dataclasses.field(metadata=...)``; the FMU adapter
reads them from there, so units are written once. ``validate()`` raises a ``ValueError`` whose
message names the offending parameter; the FMU passes the same message to its log.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from . import _core

__all__ = [
    "BallbotParams",
    "SensorParams",
    "InitialState",
    "PARAMETER_SETS",
    "omni_wheel_layout",
    "ZERO3",
    "param",
    "check_finite",
    "check_one_of",
    "check_positive",
    "check_length",
    "check_squares_representable",
    "dataclass_from_values",
    "parameters_from_values",
]

ZERO3 = (0.0, 0.0, 0.0)


def param(default, unit, doc) -> Any:
    """A parameter-dataclass field with its default, unit and meaning: the one place units are
    written (the FMU adapters, validation and docs read them from ``field.metadata``)."""
    return field(default=default, metadata={"unit": unit, "doc": doc})


def omni_wheel_layout(alpha, n=3) -> tuple[np.ndarray, np.ndarray]:
    r"""Contact and drive directions of ``n`` omni-wheels evenly spaced in azimuth (section 4-4-1,
    Figure 4-3 for the thesis' three).

    .. math:: \hat r_j = [\sin\alpha\cos\psi_j,\ \sin\alpha\sin\psi_j,\ \cos\alpha], \quad
              \hat u_j = [-\sin\psi_j,\ \cos\psi_j,\ 0], \quad \psi_j = 2\pi j / n

    Parameters
    ----------
    alpha : float
        Zenith angle of the contact points (rad), in (0, pi/2); the thesis uses :math:`\pi/4`.
    n : int
        Number of wheels, 3 to 8.

    Returns
    -------
    r_hat, u_hat : (n, 3) ndarray
        Row ``j`` is :math:`\hat r_j^r` (ball centre to contact point) and :math:`\hat u_j^r`
        (direction of the wheel's force on the ball), in the body frame (from the C core).
    """
    n = int(n)
    r_hat, u_hat, msg = np.empty((max(n, 0), 3)), np.empty((max(n, 0), 3)), ctypes.create_string_buffer(128)
    ok = _core.lib.bb_omni_layout(float(alpha), n, r_hat.ctypes.data, u_hat.ctypes.data, msg, 128)
    _core.check(ok, msg)
    return r_hat, u_hat


def dataclass_from_values(cls, values) -> Any:
    """A ``cls`` parameter dataclass from flat values by variable name.

    A field ``x`` takes ``values["x"]``, a vector field ``values["x[1]"], values["x[2]"], ...``;
    a field with neither keeps its default.
    """
    kw = {}
    for f in fields(cls):
        if f.name in values:
            kw[f.name] = values[f.name]
        elif f"{f.name}[1]" in values:
            n = 1
            while f"{f.name}[{n + 1}]" in values:
                n += 1
            kw[f.name] = tuple(float(values[f"{f.name}[{i}]"]) for i in range(1, n + 1))
    return cls(**kw)


def parameters_from_values(cls, values) -> Any:
    """The validated ``cls`` of an FMU's parameter values (``{variable name: value}``).

    A class that an FMU declares through other variables than its fields assembles itself with
    its ``from_parameters(values)``; any other is built by :func:`dataclass_from_values`. The FMU
    at initialisation and the scenario validation before a run both come here, so a value is
    accepted or refused the same way in both.
    """
    build = getattr(cls, "from_parameters", None)
    return (build(values) if build else dataclass_from_values(cls, values)).validate()


def check_finite(obj) -> None:
    """``ValueError`` naming the first numeric field of ``obj`` that is not finite."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        if v is None or isinstance(v, str):
            continue
        arr = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"parameter '{f.name}' must be finite, got {v!r}")


def check_one_of(obj, name, allowed) -> None:
    """``ValueError`` unless field ``name`` of ``obj`` is one of ``allowed``."""
    if getattr(obj, name) not in allowed:
        raise ValueError(f"parameter '{name}' must be one of {', '.join(allowed)}, got {getattr(obj, name)!r}")


def check_positive(obj, *names) -> None:
    """``ValueError`` naming the first of the fields ``names`` (scalar or vector) not > 0."""
    for n in names:
        v = np.asarray(getattr(obj, n), dtype=float)
        if np.any(v <= 0):
            raise ValueError(f"parameter '{n}' must be > 0, got {getattr(obj, n)!r}")


def check_length(obj, name, n) -> None:
    """``ValueError`` unless field ``name`` of ``obj`` has ``n`` elements."""
    if np.shape(getattr(obj, name)) != (n,):
        raise ValueError(f"parameter '{name}' must have {n} elements, got {getattr(obj, name)!r}")


def check_squares_representable(obj, names, what) -> None:
    """``ValueError`` naming the first field whose square (a weight or a variance) is zero or
    overflows in floating point, which a Riccati solver would turn into a division by zero;
    ``what`` describes the square, with ``{}`` for the field's name."""
    for n in names:
        v = float(getattr(obj, n))
        if not 1e-150 < v < 1e150:
            raise ValueError(
                f"parameter '{n}' = {v!r}: the {what.format(n)} is not a representable positive "
                "number (keep it within 1e-150..1e150)"
            )


#: the fields of :class:`BallbotParams` with one entry per wheel
PER_WHEEL = ("ripple_phase", "ripple_phase2")
#: the fields of :class:`BallbotParams` that describe the actuators, not the model a controller or
#: an observer designs with (their FMUs do not declare them)
ACTUATOR_FIELDS = ("tau_max", "ripple_amplitude", "ripple_switches", *PER_WHEEL, "ripple_amplitude2")


@dataclass(frozen=True)
class BallbotParams:
    """Physical parameters of the ballbot and its actuators.

    Defaults are the Table 5-1 nominal set used by the thesis' simulations (m_b = 12.93 kg, see
    the errata), with r_s, r_w and g from Table 7-1, no friction and ideal actuators.
    """

    m_s: float = param(3.07, "kg", "mass of the sphere")
    m_b: float = param(12.93, "kg", "mass of the body")
    j_s: float = param(0.0255, "kg.m2", "moment of inertia of the (homogeneous) sphere")
    j_b: tuple = param((1.400, 1.406, 0.183), "kg.m2", "principal inertia of the body about its CoM (body frame)")
    l: float = param(0.4, "m", "height of the body CoM above the ball centre, p_b^r = [0, 0, l]")
    r_s: float = param(0.115, "m", "radius of the sphere")
    r_w: float = param(0.050, "m", "radius of the omni-wheels")
    g: float = param(9.81, "m/s2", "gravitational acceleration")
    alpha: float = param(math.pi / 4, "rad", "zenith angle of the wheel contact points")
    D_c1: tuple = param(ZERO3, "N.m", "Coulomb friction sphere-body, diagonal (4-52)")
    D_v1: tuple = param(ZERO3, "N.m.s/rad", "viscous friction sphere-body, diagonal (4-52)")
    D_c2: tuple = param(ZERO3, "N.m", "Coulomb friction sphere-floor, diagonal (4-53)")
    D_v2: tuple = param(ZERO3, "N.m.s/rad", "viscous friction sphere-floor, diagonal (4-53)")
    coulomb_width: float = param(0.01, "rad/s", "width of the saturation that replaces sgn in Coulomb friction")
    tau_max: float = param(0.0, "N.m", "motor torque limit per wheel; 0 disables the limit")
    ripple_amplitude: float = param(0.0, "N.m", "amplitude of the double-row omni-wheel torque ripple; 0 = off")
    ripple_switches: float = param(10.0, "1", "contact-row switches per wheel revolution (2 x rollers per row)")
    ripple_phase: tuple = param(ZERO3, "rad", "phase psi_j of each wheel's ripple A sin(n phi_j + psi_j)")
    ripple_amplitude2: float = param(0.0, "N.m", "amplitude of the ripple's second harmonic A2 sin(2 n phi_j + psi2_j)")
    ripple_phase2: tuple = param(ZERO3, "rad", "phase psi2_j of each wheel's second ripple harmonic")

    def validate(self) -> BallbotParams:
        """Raise ``ValueError`` naming the first non-physical parameter; return ``self``.

        Shapes and finiteness are checked here, the physical rules (positive masses and
        lengths, the inertia triangle inequality, non-negative friction, ...) by the C core,
        which the native FMUs share.
        """
        check_finite(self)
        for n in ("j_b", "D_c1", "D_v1", "D_c2", "D_v2"):
            check_length(self, n, 3)
        for n in PER_WHEEL:
            if np.ndim(getattr(self, n)) != 1 or not 3 <= len(getattr(self, n)) <= _core.MAX_WHEELS:
                raise ValueError(
                    f"parameter '{n}' must have one entry per wheel (3 to {_core.MAX_WHEELS}), got {getattr(self, n)!r}"
                )
        _core.model_struct(self)
        omni_wheel_layout(self.alpha)
        return self

    def wheels(self) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(r_hat, u_hat)`` of the three-omni-wheel layout at ``alpha``."""
        return omni_wheel_layout(self.alpha)

    def for_wheels(self, n: int) -> BallbotParams:
        """These parameters on a robot with ``n`` wheels: the per-wheel ripple phases, left at
        their default (zero), sized to ``n``; ``ValueError`` if they were set for another number."""
        changes: dict[str, Any] = {}
        for name in PER_WHEEL:
            v = getattr(self, name)
            if len(v) != n:
                if any(v):
                    raise ValueError(f"parameter '{name}' has {len(v)} entries but the robot has {n} wheels")
                changes[name] = (0.0,) * n
        return replace(self, **changes) if changes else self

    def with_(self, **changes) -> BallbotParams:
        """Copy with changes, validated (``params.with_(m_b=20.0)``)."""
        return replace(self, **changes).validate()


@dataclass(frozen=True)
class SensorParams:
    """Sensor models of section 6-1: noise standard deviations, constant biases, quantisation.

    All noise is white, drawn once per communication point from a seeded generator; all default
    to off. The accelerometer and magnetometer readings are normalised after bias and noise.
    """

    gyro_noise: float = param(0.0, "rad/s", "gyroscope noise standard deviation, per axis")
    acc_noise: float = param(0.0, "1", "accelerometer noise std (normalised units), per axis")
    mag_noise: float = param(0.0, "1", "magnetometer noise std (normalised units), per axis")
    enc_noise: float = param(0.0, "rad", "encoder noise standard deviation, per wheel")
    gyro_bias: tuple = param(ZERO3, "rad/s", "constant gyroscope bias (body frame)")
    acc_bias: tuple = param(ZERO3, "1", "constant accelerometer bias (normalised units, body frame)")
    mag_bias: tuple = param(ZERO3, "1", "constant magnetometer bias (normalised units, body frame)")
    enc_bias: tuple = param(ZERO3, "rad", "constant encoder offset per wheel")
    enc_quantum: float = param(0.0, "rad", "encoder resolution (quantisation step); 0 = continuous")
    mag_field: tuple = param(
        (0.39, 0.0, -0.92), "1", "direction of the magnetic field m (inertial), normalised internally"
    )
    seed: int = param(0, "1", "seed of the sensor-noise generator")

    def validate(self) -> SensorParams:
        """Raise ``ValueError`` naming the first invalid sensor parameter; return ``self``
        (shapes and the seed here, the value rules in the C core)."""
        check_finite(self)
        for n in ("gyro_bias", "acc_bias", "mag_bias", "mag_field"):
            check_length(self, n, 3)
        if np.ndim(self.enc_bias) != 1 or not 3 <= len(self.enc_bias) <= _core.MAX_WHEELS:
            raise ValueError(
                f"parameter 'enc_bias' must have one entry per wheel (3 to {_core.MAX_WHEELS}), got {self.enc_bias!r}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or not 0 <= self.seed < 2**63:
            raise ValueError(f"parameter 'seed' must be an integer in [0, 2**63), got {self.seed!r}")
        msg = ctypes.create_string_buffer(160)
        _core.check(
            _core.lib.bb_sensors_check(
                self.n_wheels,
                self.bias().ctypes,
                self.sigma().ctypes,
                float(self.enc_quantum),
                np.asarray(self.mag_field, float).ctypes,
                msg,
                160,
            ),
            msg,
        )
        return self

    @property
    def n_wheels(self) -> int:
        """Number of encoders (one bias per wheel)."""
        return len(self.enc_bias)

    def for_wheels(self, n: int) -> SensorParams:
        """These sensors on a robot with ``n`` wheels: the default encoder offsets (zero) sized to
        ``n``; ``ValueError`` if offsets were set for another number of wheels."""
        if self.n_wheels == n:
            return self
        if any(self.enc_bias):
            raise ValueError(f"parameter 'enc_bias' has {self.n_wheels} entries but the robot has {n} wheels")
        return replace(self, enc_bias=(0.0,) * n)

    def bias(self) -> np.ndarray:
        """Biases as the C core lays them out: gyro (3), acc (3), mag (3), enc (one per wheel)."""
        return np.concatenate([self.gyro_bias, self.acc_bias, self.mag_bias, self.enc_bias]).astype(float)

    def sigma(self) -> np.ndarray:
        """Noise standard deviations of gyro, acc, mag, enc."""
        return np.array([self.gyro_noise, self.acc_noise, self.mag_noise, self.enc_noise], dtype=float)

    @property
    def noisy(self) -> bool:
        """True if any noise source is on."""
        return max(self.gyro_noise, self.acc_noise, self.mag_noise, self.enc_noise) > 0.0


@dataclass(frozen=True)
class InitialState:
    """Initial state: R_b(0) = Rz(theta3) Ry(theta2) Rx(theta1), R_s(0) = I, encoders at zero."""

    theta0: tuple = param(ZERO3, "rad", "initial attitude angles, used only to build R_b(0)")
    omega_b0: tuple = param(ZERO3, "rad/s", "initial body angular velocity (inertial)")
    omega_s0: tuple = param(ZERO3, "rad/s", "initial sphere angular velocity (inertial)")
    p0: tuple = param((0.0, 0.0), "m", "initial ball-centre position (x, y)")

    def validate(self) -> InitialState:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        check_finite(self)
        for n in ("theta0", "omega_b0", "omega_s0"):
            check_length(self, n, 3)
        check_length(self, "p0", 2)
        return self


#: The thesis' named parameter sets. Table 5-1 lists only masses, inertias and p_b^r; r_s, r_w, g
#: come from Table 7-1 in every set.
PARAMETER_SETS = {
    "table5-1-nominal": BallbotParams(),
    "table5-1-alternative": BallbotParams(m_s=5.0, m_b=20.0, j_s=0.5, j_b=(3.0, 3.0, 1.0), l=1.0),
    "table7-1": BallbotParams(m_b=12.97, j_b=(1.400, 1.406, 0.1831)),
}
