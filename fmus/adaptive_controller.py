"""Controller FMU: adaptive geometric computed torque on SO(3) or S^2 (adapter over
controller.adaptive.AdaptiveComputedTorque); the geometric controller's variables (those of the
native GeometricController, fmus/native/components.py) with the adaptation gains as parameters and
the parameter estimates as outputs."""

from pythonfmu import Fmi2Causality

from controller.adaptive import ESTIMATE_OUTPUTS, AdaptationGains, AdaptiveComputedTorque
from controller.geometric import AttitudeGains, PlannerParams, controller_outputs
from controller.reference import REFERENCE
from fmus._slave import Slave
from plant import BallbotParams
from plant.params import ACTUATOR_FIELDS
from plant.system import CONTROLLER_STATE

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter
#: plant parameters that are not part of the controller's model


class AdaptiveController(Slave):
    """Sampled adaptive computed torque (thesis section 8-1): state and reference in, motor
    torques and the estimates of the inertial parameters out."""

    author = "ballbot-fmi"
    description = "Adaptive geometric computed torque (SO(3) / S2) with online inertial-parameter estimates"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.dataclass_parameters(AttitudeGains())
        self.dataclass_parameters(PlannerParams())
        self.dataclass_parameters(BallbotParams(), exclude=ACTUATOR_FIELDS)
        self.boolean("use_friction", PAR, "include the model's friction in f2 (known friction)")
        self._max = self.real(
            "omega_s_dot_max",
            Fmi2Causality.calculatedParameter,
            "rad/s2",
            "maximum sphere acceleration |f(b3_max)| at max_tilt (5-76)",
        )
        self._x = self.signals(CONTROLLER_STATE, IN)
        self._r = self.signals(REFERENCE, IN)
        self._y = self.signals(controller_outputs(), OUT)
        self._sat = self.boolean("saturated", OUT, "torque clipped at tau_sat this sample")
        self._dom = self.boolean("out_of_domain", OUT, "b3z <= 0 or g2 singular this sample (Lemma 1)")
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
        v = self._vals  # the law checks its inputs (ValueError)
        x = CONTROLLER_STATE.split(v[self._x : self._x + CONTROLLER_STATE.size])
        r = REFERENCE.split(v[self._r : self._r + REFERENCE.size])
        self.component.update(**x, **r, dt=step_size)
        self.set_outputs(self._y, self.component.y.tolist())
        self._vals[self._sat], self._vals[self._dom] = self.component.saturated, self.component.out_of_domain
        self.set_outputs(self._e, self.component.estimates.tolist())
