"""Source FMU: position reference (set point, circle (5-78), sinusoidal segments) for the planner."""

from pythonfmu import Fmi2Causality

from controller.reference import MAX_VERTICES, REFERENCE, Reference
from fmus._slave import Slave

OUT, PAR = Fmi2Causality.output, Fmi2Causality.parameter


class ReferenceGenerator(Slave):
    """Desired ball position p_d, velocity v_d and acceleration a_d (inertial x-y)."""

    author = "ballbot-fmi"
    description = "Position reference for the ballbot: set point, circle (5-78) or segments (5-5-6)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        default = Reference()
        self.dataclass_parameters(default, exclude=("vertices",))  # vertices: Reference.from_parameters
        self.integer("n_vertices", f"number of vertices used (2..{MAX_VERTICES})", len(default.vertices))
        for i in range(MAX_VERTICES):
            xy = default.vertices[i] if i < len(default.vertices) else (0.0, 0.0)
            for j in range(2):
                self.real(f"vertices[{i + 1},{j + 1}]", PAR, "m", f"vertex {i + 1}, {'xy'[j]}", xy[j])
        self._out = self.signals(REFERENCE, OUT)

    def initialize(self):
        self.component = self.dataclass_value(Reference)
        self._publish(self.start_time)

    def step(self, current_time, step_size):
        # sampled source: hold the value at the start of the step (see README, master semantics)
        self._publish(current_time)

    def _publish(self, t):
        p, v, a = self.component.value(t)
        self.set_outputs(self._out, REFERENCE.pack(p_ref=p, v_ref=v, a_ref=a).tolist())
