"""Controller FMU: the discrete LQR of chapter 7 (adapter over controller.linear.LqrController)."""

from pythonfmu import Fmi2Causality

from controller.linear import KalmanNoise, LinearDesign, LqrOutput, LqrWeights
from controller.linear import LqrController as Law
from fmus._slave import Slave
from plant import BallbotParams
from plant.system import STATE_SIGNALS

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter
NOT_MODEL = ("tau_max", "ripple_amplitude", "ripple_switches")
INPUT_STATE = [s for s in STATE_SIGNALS if not s[0].startswith("b3")]
REFERENCE = [(f"p_ref[{i}]", "m", f"reference position {i}") for i in (1, 2)] + [
    (f"v_ref[{i}]", "m/s", f"reference velocity {i}") for i in (1, 2)
]


class LqrController(Slave):
    """u = -K x_c at its own period (ZOH design, dlqr); inputs the standard state and reference."""

    author = "ballbot-fmi"
    description = "Discrete LQR about upright (thesis 7-2-2, 7-2-4), ZOH design at the FMU's period"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.dataclass_parameters(LqrWeights())
        self.dataclass_parameters(BallbotParams(), exclude=NOT_MODEL)
        self.real("period", PAR, "s", "sampling period of the design (the scenario's period for this FMU)", 0.005)
        self.dataclass_parameters(LqrOutput())
        self._x = self.signals(INPUT_STATE, IN)
        self._r = self.signals(REFERENCE, IN)
        self._y = self.vector("tau", 3, OUT, "N.m", "motor torque")
        self._sat = self.boolean("saturated", OUT, "torque clipped at tau_sat this sample")

    def initialize(self):
        design = LinearDesign(
            self.dataclass_value(BallbotParams),
            float(self.value("period")),
            self.dataclass_value(LqrWeights),
            KalmanNoise(),
        )
        self.component = Law(design, self.dataclass_value(LqrOutput), warn=self.warning)

    def step(self, current_time, step_size):
        if abs(step_size - self.component.design.h) > 1e-9:
            raise ValueError(
                f"the LQR was designed for a period of {self.component.design.h} s but is stepped with {step_size} s"
            )
        x, r = self.finite_inputs(self._x, 19), self.finite_inputs(self._r, 4)
        tau = self.component.update(x[0:9], x[9:12], x[12:15], x[15:17], x[17:19], r[0:2], r[2:4])
        self.set_outputs(self._y, tau.tolist())
        self._vals[self._sat] = self.component.saturated
