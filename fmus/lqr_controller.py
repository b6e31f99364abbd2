"""Controller FMU: the discrete LQR of chapter 7 (adapter over controller.linear.LqrController)."""

from pythonfmu import Fmi2Causality

from controller.linear import LqrController as Law
from controller.linear import LqrDesign, LqrOutput, LqrWeights
from controller.reference import REFERENCE
from fmus._slave import Slave
from plant import BallbotParams
from plant.params import ACTUATOR_FIELDS
from plant.system import CONTROLLER_STATE, INPUTS

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter
#: the LQR tracks position and velocity; it has no acceleration feedforward
POSITION_REFERENCE = REFERENCE.select("p_ref", "v_ref")
OUTPUT = INPUTS.select("tau")


class LqrController(Slave):
    """u = -K x_c at its own period (ZOH design, dlqr); inputs the standard state and reference."""

    author = "ballbot-fmi"
    description = "Discrete LQR about upright (thesis 7-2-2, 7-2-4), ZOH design at the FMU's period"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.dataclass_parameters(LqrWeights())
        self.dataclass_parameters(BallbotParams(), exclude=ACTUATOR_FIELDS)
        self.real("period", PAR, "s", "sampling period of the design (the scenario's period for this FMU)", 0.005)
        self.dataclass_parameters(LqrOutput())
        self._x = self.signals(CONTROLLER_STATE, IN)
        self._r = self.signals(POSITION_REFERENCE, IN)
        self._y = self.signals(OUTPUT, OUT)
        self._sat = self.boolean("saturated", OUT, "torque clipped at tau_sat this sample")

    def initialize(self):
        design = LqrDesign(
            self.dataclass_value(BallbotParams), float(self.value("period")), self.dataclass_value(LqrWeights)
        )
        self.component = Law(design, self.dataclass_value(LqrOutput), warn=self.warning)

    def step(self, current_time, step_size):
        if abs(step_size - self.component.design.h) > 1e-9:
            raise ValueError(
                f"the LQR was designed for a period of {self.component.design.h} s but is stepped with {step_size} s"
            )
        x, r = self.inputs(self._x, CONTROLLER_STATE), self.inputs(self._r, POSITION_REFERENCE)
        tau = self.component.update(**x, **r)
        self.set_outputs(self._y, tau.tolist())
        self._vals[self._sat] = self.component.saturated
