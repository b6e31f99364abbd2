"""Plant FMU: the 3D pendulum of (6-31)/(6-32), the ballbot's body on a held ball (section 6-2-3)."""
from pythonfmu import Fmi2Causality

from fmus._slave import Slave
from plant import BallbotParams, InitialState, SensorParams
from plant import BallbotPlant as PlantSystem
from plant.system import DEFAULT_H_INT, INPUTS, OUTPUTS

PAR = Fmi2Causality.parameter
PENDULUM_OUTPUTS = [o for o in OUTPUTS if o[0].split("[")[0] in ("R_b", "omega_b", "b3", "gyro", "acc", "mag", "energy")]


class Pendulum3D(Slave):
    """Body of the ballbot swinging about the held ball centre: input tau_dist, state and sensors out."""

    author = "ballbot-fmi"
    sampled = False
    description = "3D pendulum (thesis 6-31/6-32): the ballbot body about a fixed pivot, with its sensors"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.dataclass_parameters(BallbotParams(), exclude=("tau_max", "ripple_amplitude", "ripple_switches", "alpha"))
        self.dataclass_parameters(SensorParams())
        self.dataclass_parameters(InitialState(), exclude=("omega_s0", "p0"))
        self.real("h_int", PAR, "s", "maximum internal integration step (RKMK4)", DEFAULT_H_INT)
        self._in = self.signals([i for i in INPUTS if i[0].startswith("tau_dist")], Fmi2Causality.input)
        self._names = [n for n, _, _ in PENDULUM_OUTPUTS]
        self._out = self.signals(PENDULUM_OUTPUTS, Fmi2Causality.output)

    def initialize(self):
        self.component = PlantSystem(self.dataclass_value(BallbotParams), self.dataclass_value(SensorParams),
                                  self.dataclass_value(InitialState), float(self.value("h_int")),
                                  warn=self.warning, fixed_ball=True)
        self._index = [self.component.output_names.index(n) for n in self._names]
        self._publish()

    def step(self, current_time, step_size):
        i = self._in
        self.component.advance(step_size, (0.0, 0.0, 0.0), self._vals[i:i + 3])
        self._publish()

    def _publish(self):
        y = self.component.y
        self.set_outputs(self._out, [float(y[j]) for j in self._index])
