"""Disturbance-torque schedules for the plant's ``tau_dist`` input: the thesis' "push" (5-5-5) and a
random torque, the unmodelled process noise a Kalman filter's consistency is tested against."""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from functools import lru_cache

from ._core import CDisturbance, lib
from .params import ZERO3, check_finite, check_length, check_one_of, check_positive, param

__all__ = ["DisturbanceSchedule", "SHAPES"]

SHAPES = ("none", "step", "pulse", "noise")


@dataclass(frozen=True)
class DisturbanceSchedule:
    r"""A torque on the body (inertial frame) as a function of time.

    .. math:: \tau_{dist}(t) = \begin{cases} A & \text{step: } t \ge t_0, \quad
              \text{pulse: } t_0 \le t < t_0 + \Delta t \\
              A \circ z_k, \ z_k \sim \mathcal N(0, I_3), \ k = \lfloor (t - t_0)/T \rfloor
              & \text{noise: } t \ge t_0 \\ 0 & \text{otherwise} \end{cases}

    For ``noise``, A is the standard deviation per axis and each draw is held for the period T:
    white per period, reproducible from ``seed`` and k alone (so the same at any step size that
    divides T, and after an FMU state restore): the model core's xoshiro256** generator seeded
    by splitmix64 of the pair, normals by Box-Muller. The schedule is C (plant/csrc/disturbance.c),
    the same in the DisturbanceSchedule FMU.
    """

    shape: str = param("none", "-", "none, step, pulse or noise")
    start: float = param(1.0, "s", "time the torque starts")
    duration: float = param(0.2, "s", "length of a pulse")
    amplitude: tuple = param(ZERO3, "N.m", "torque on the body, inertial frame (noise: standard deviation per axis)")
    period: float = param(0.001, "s", "noise: time each draw is held")
    seed: int = param(0, "1", "noise: seed of the draws")

    def validate(self) -> DisturbanceSchedule:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        check_one_of(self, "shape", SHAPES)
        check_finite(self)
        check_length(self, "amplitude", 3)
        if self.shape == "pulse" and not self.duration > 0:
            raise ValueError(f"parameter 'duration' must be > 0 for a pulse, got {self.duration!r}")
        check_positive(self, "period")
        if self.seed < 0 or self.seed != int(self.seed):
            raise ValueError(f"parameter 'seed' must be an integer >= 0, got {self.seed!r}")
        if self.shape == "noise" and min(self.amplitude) < 0:
            raise ValueError(f"parameter 'amplitude' is a standard deviation for noise, >= 0, got {self.amplitude!r}")
        return self

    def value(self, t) -> tuple[float, float, float]:
        """The torque (N m, inertial) at time ``t`` (s).

        Switching times are compared with a tolerance of 1e-9 s (relative above 1 s), so that a
        pulse of duration 0.2 s on a 1 ms grid lasts exactly 200 samples despite rounding (and a
        noise draw changes exactly at the multiples of ``period``).
        """
        out = (ctypes.c_double * 3)()
        lib.bb_disturbance_value(ctypes.byref(_c_struct(self)), float(t), out)
        return tuple(out)


@lru_cache(maxsize=256)
def _c_struct(params: DisturbanceSchedule) -> CDisturbance:
    """The validated schedule as the C kernel's ``bb_disturbance``."""
    params.validate()
    return CDisturbance(
        shape=SHAPES.index(params.shape),
        start=params.start,
        duration=params.duration,
        amplitude=tuple(params.amplitude),
        period=params.period,
        seed=int(params.seed),
    )
