"""Plant FMU: the coordinate-free 3D ballbot with its sensors (adapter over plant.BallbotPlant)."""
from pythonfmu import Fmi2Causality

from fmus._slave import Slave
from plant import BallbotParams, InitialState, SensorParams, omni_wheel_layout
from plant import BallbotPlant as PlantSystem
from plant.system import DEFAULT_H_INT, INPUTS, OUTPUTS

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter


class BallbotPlant(Slave):
    """Ballbot plant (thesis ch. 4, sec. 6-1): inputs tau, tau_dist; standard state and sensor outputs."""

    author = "ballbot-fmi"
    sampled = False
    description = "Coordinate-free 3D ballbot plant with gyroscope, accelerometer, magnetometer and encoders"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.dataclass_parameters(BallbotParams())
        self.dataclass_parameters(SensorParams())
        self.dataclass_parameters(InitialState())
        self.real("h_int", PAR, "s", "maximum internal integration step (RKMK4)", DEFAULT_H_INT)
        self.string("wheel_layout", "omni3: three omni-wheels at alpha; custom: the vectors r_hat, u_hat", "omni3")
        for name, vectors, doc in zip(("r_hat", "u_hat"), omni_wheel_layout(BallbotParams().alpha),
                                      ("ball centre to contact point", "force direction on the ball")):
            for j in range(3):
                for i in range(3):
                    self.real(f"{name}[{j + 1},{i + 1}]", PAR, "1",
                              f"custom layout: wheel {j + 1} unit vector, {doc} (body frame), component {i + 1}",
                              vectors[j][i])
        self._in = [self.real(n, IN, u, d) for n, u, d in INPUTS][0]
        self._out = [self.real(n, OUT, u, d) for n, u, d in OUTPUTS][0]
        self._fallen = self.boolean("fallen", OUT, "body below horizontal (b3z < 0)")

    def initialize(self):
        layout = self.value("wheel_layout")
        if layout not in ("omni3", "custom"):
            raise ValueError(f"parameter 'wheel_layout' must be omni3 or custom, got {layout!r}")
        wheels = None if layout == "omni3" else tuple(
            [[float(self.value(f"{n}[{j},{i}]")) for i in (1, 2, 3)] for j in (1, 2, 3)] for n in ("r_hat", "u_hat"))
        self.component = PlantSystem(self.dataclass_value(BallbotParams), self.dataclass_value(SensorParams),
                                  self.dataclass_value(InitialState), float(self.value("h_int")),
                                  warn=self.warning, wheels=wheels)
        self._publish()

    def step(self, current_time, step_size):
        v, i = self._vals, self._in
        self.component.advance(step_size, v[i:i + 3], v[i + 3:i + 6])
        self._publish()

    def _publish(self):
        self.set_outputs(self._out, self.component.y.tolist())
        self._vals[self._fallen] = self.component.fallen
