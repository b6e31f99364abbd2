"""Disturbance-torque schedules for the plant's ``tau_dist`` input (the thesis' "push", 5-5-5)."""

from __future__ import annotations

from dataclasses import dataclass

from .params import ZERO3, check_finite, check_length, check_one_of, param

__all__ = ["DisturbanceSchedule", "SHAPES"]

SHAPES = ("none", "step", "pulse")


@dataclass(frozen=True)
class DisturbanceSchedule:
    r"""A torque on the body (inertial frame) as a function of time.

    .. math:: \tau_{dist}(t) = \begin{cases} A & \text{step: } t \ge t_0, \quad
              \text{pulse: } t_0 \le t < t_0 + \Delta t \\ 0 & \text{otherwise} \end{cases}
    """

    shape: str = param("none", "-", "none, step or pulse")
    start: float = param(1.0, "s", "time the torque starts")
    duration: float = param(0.2, "s", "length of a pulse")
    amplitude: tuple = param(ZERO3, "N.m", "torque on the body, inertial frame")

    def validate(self) -> DisturbanceSchedule:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        check_one_of(self, "shape", SHAPES)
        check_finite(self)
        check_length(self, "amplitude", 3)
        if self.shape == "pulse" and not self.duration > 0:
            raise ValueError(f"parameter 'duration' must be > 0 for a pulse, got {self.duration!r}")
        return self

    def value(self, t) -> tuple[float, float, float]:
        """The torque (N m, inertial) at time ``t`` (s).

        Switching times are compared with a tolerance of 1e-9 s (relative above 1 s), so that a
        pulse of duration 0.2 s on a 1 ms grid lasts exactly 200 samples despite rounding.
        """
        eps = 1e-9 * max(1.0, abs(t))
        started = t >= self.start - eps
        on = (self.shape == "step" and started) or (
            self.shape == "pulse" and started and t < self.start + self.duration - eps
        )
        return tuple(self.amplitude) if on else ZERO3
