"""Source FMU: a disturbance-torque schedule (step, pulse or white noise) for the plant's tau_dist input."""

from pythonfmu import Fmi2Causality

from fmus._slave import Slave
from plant.disturbance import DisturbanceSchedule as Schedule
from plant.system import INPUTS

OUTPUT = INPUTS.select("tau_dist")


class DisturbanceSchedule(Slave):
    """Step, pulse or random torque on the body (inertial frame), output tau_dist[1..3] (N.m)."""

    author = "ballbot-fmi"
    description = "Disturbance torque schedule (step, pulse, white noise) on the ballbot body, thesis 5-5-5"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.dataclass_parameters(Schedule())
        self._out = self.signals(OUTPUT, Fmi2Causality.output)

    def initialize(self):
        self.component = self.dataclass_value(Schedule)
        self.set_outputs(self._out, list(self.component.value(self.start_time)))

    def step(self, current_time, step_size):
        # sampled source: hold the value at the start of the step (see README, master semantics)
        self.set_outputs(self._out, list(self.component.value(current_time)))
