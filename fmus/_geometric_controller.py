"""The pythonfmu adapter of a controller built on the geometric controller's interface (the
AdaptiveController): its gains, planner and model parameters, the state and reference in, the
torques and diagnostics out. The GeometricController FMUs themselves are native
(fmus/native/controller_fmu.c), with the same variables (fmus/native/components.py)."""

from pythonfmu import Fmi2Causality

from controller.geometric import AttitudeGains, PlannerParams, controller_outputs
from controller.reference import REFERENCE
from plant import BallbotParams
from plant.system import CONTROLLER_STATE

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter
#: plant parameters that are not part of the controller's model
NOT_MODEL = ("tau_max", "ripple_amplitude", "ripple_switches")


class GeometricControllerAdapter:
    """Sampled controller on the geometric controller's interface: state and reference in, motor
    torques out; the subclass builds ``self.component`` (with ``y``, ``saturated``,
    ``out_of_domain`` and ``update``) in its ``initialize``.

    A mixin before :class:`fmus._slave.Slave`: each FMU script defines its class from both (a
    Fmi2Slave subclass defined outside the script breaks pythonfmu 0.7's re-instantiation)."""

    author = "ballbot-fmi"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.dataclass_parameters(AttitudeGains())
        self.dataclass_parameters(PlannerParams())
        self.dataclass_parameters(BallbotParams(), exclude=NOT_MODEL)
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

    def step(self, current_time, step_size):
        v = self._vals  # the law checks its inputs (ValueError)
        x = CONTROLLER_STATE.split(v[self._x : self._x + CONTROLLER_STATE.size])
        r = REFERENCE.split(v[self._r : self._r + REFERENCE.size])
        self.component.update(**x, **r, dt=step_size)
        self.set_outputs(self._y, self.component.y.tolist())
        self._vals[self._sat], self._vals[self._dom] = self.component.saturated, self.component.out_of_domain
