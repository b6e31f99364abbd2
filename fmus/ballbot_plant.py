"""Plant FMU: the coordinate-free 3D ballbot with its sensors (adapter over plant.BallbotPlant)."""
from pythonfmu import Fmi2Causality

from fmus._slave import Fmi2Status, Slave
from plant import BallbotParams, InitialState, SensorParams
from plant import BallbotPlant as PlantSystem
from plant.system import DEFAULT_H_INT, INPUTS, OUTPUTS

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter


class BallbotPlant(Slave):
    """Ballbot plant (thesis ch. 4, sec. 6-1): inputs tau, tau_dist; standard state and sensor outputs."""

    author = "ballbot-fmi"
    description = "Coordinate-free 3D ballbot plant with gyroscope, accelerometer, magnetometer and encoders"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.dataclass_parameters(BallbotParams())
        self.dataclass_parameters(SensorParams())
        self.dataclass_parameters(InitialState())
        self.real("h_int", PAR, "s", "maximum internal integration step (RKMK4)", DEFAULT_H_INT)
        self._in = [self.real(n, IN, u, d) for n, u, d in INPUTS][0]
        self._out = [self.real(n, OUT, u, d) for n, u, d in OUTPUTS][0]
        self._fallen = self.boolean("fallen", OUT, "body below horizontal (b3z < 0)")
        self.system = None

    def initialize(self):
        self.system = PlantSystem(self.dataclass_value(BallbotParams), self.dataclass_value(SensorParams),
                                  self.dataclass_value(InitialState), float(self.value("h_int")),
                                  warn=lambda m: self.log(m, Fmi2Status.warning))
        self._publish()

    def step(self, current_time, step_size):
        v, i = self._vals, self._in
        self.system.advance(step_size, v[i:i + 3], v[i + 3:i + 6])
        self._publish()

    def _publish(self):
        self.set_outputs(self._out, self.system.y.tolist())
        self._vals[self._fallen] = self.system.fallen
