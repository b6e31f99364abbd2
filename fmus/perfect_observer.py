"""Observer FMU: the perfect-state observer, a sampled pass-through of the plant's true state."""

from pythonfmu import Fmi2Causality

from fmus._slave import Slave
from plant.system import STATE_SIGNALS


class PerfectObserver(Slave):
    """Inputs true.R_b, true.omega_b, ... (the plant's state); outputs the standard state names."""

    author = "ballbot-fmi"
    description = "Perfect-state observer: passes the plant's true state on under the standard names"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._in = self.signals(STATE_SIGNALS, Fmi2Causality.input, prefix="true.")
        self._out = self.signals(STATE_SIGNALS, Fmi2Causality.output)

    def initialize(self):
        self.step(0.0, 0.0)

    def step(self, current_time, step_size):
        self.set_outputs(self._out, self.finite_inputs(self._in, STATE_SIGNALS.size))
