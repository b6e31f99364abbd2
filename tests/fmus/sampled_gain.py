"""Test FMU: a sampled diagonal gain y = K u (a minimal discrete controller for master tests)."""

from pythonfmu import Fmi2Causality

from fmus._slave import Slave


class SampledGain(Slave):
    """y[i] = k[i] * u[i], sampled at the start of each doStep and held over it."""

    description = "Sampled diagonal gain (test component)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._k = self.vector("k", 3, Fmi2Causality.parameter, "1", "gain")
        self._u = self.vector("u", 3, Fmi2Causality.input, "1", "input")
        self._y = self.vector("y", 3, Fmi2Causality.output, "1", "output")

    def initialize(self):
        self.step(0.0, 0.0)

    def step(self, current_time, step_size):
        v = self._vals
        self.set_outputs(self._y, [v[self._k + i] * v[self._u + i] for i in range(3)])
