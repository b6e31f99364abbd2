"""Coordinate-free 3D ballbot plant (thesis chapter 4) with its sensors (section 6-1)."""

from .model import BallbotModel, static_tilt_acceleration, wheel_matrix
from .params import PARAMETER_SETS, BallbotParams, InitialState, SensorParams, omni_wheel_layout
from .system import DEFAULT_H_INT, INPUTS, OUTPUTS, BallbotPlant

__all__ = [
    "BallbotModel",
    "BallbotPlant",
    "BallbotParams",
    "SensorParams",
    "InitialState",
    "PARAMETER_SETS",
    "omni_wheel_layout",
    "wheel_matrix",
    "static_tilt_acceleration",
    "INPUTS",
    "OUTPUTS",
    "DEFAULT_H_INT",
]
