"""Controller FMU: adaptive geometric computed torque on SO(3) or S^2 (adapter over
controller.adaptive.AdaptiveComputedTorque); the geometric controller's FMU with the adaptation
gains as parameters and the parameter estimates as outputs."""

from pythonfmu import Fmi2Causality

from controller.adaptive import ESTIMATE_OUTPUTS, AdaptationGains, AdaptiveComputedTorque
from controller.geometric import AttitudeGains, PlannerParams
from fmus._geometric_controller import GeometricControllerAdapter
from fmus._slave import Slave
from plant import BallbotParams


class AdaptiveController(GeometricControllerAdapter, Slave):
    """Sampled adaptive computed torque (thesis section 8-1): state and reference in, motor
    torques and the estimates of the inertial parameters out."""

    description = "Adaptive geometric computed torque (SO(3) / S2) with online inertial-parameter estimates"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._vals[self._by_name["law"]] = "computed-torque"  # the only law it adapts
        self.dataclass_parameters(AdaptationGains())
        self._e = self.signals(ESTIMATE_OUTPUTS, Fmi2Causality.output)

    def initialize(self):
        if self.value("use_friction"):
            raise ValueError("parameter 'use_friction' must be false: the adaptive model has no friction")
        self.component = AdaptiveComputedTorque(
            self.dataclass_value(AttitudeGains),
            self.dataclass_value(PlannerParams),
            self.dataclass_value(BallbotParams),
            self.dataclass_value(AdaptationGains),
            warn=self.warning,
        )
        self._vals[self._max] = self.component.inner.omega_s_dot_max
        self.set_outputs(self._y, self.component.y.tolist())
        self.set_outputs(self._e, self.component.estimates.tolist())

    def step(self, current_time, step_size):
        super().step(current_time, step_size)
        self.set_outputs(self._e, self.component.estimates.tolist())
