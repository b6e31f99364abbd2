"""Observer FMU: the geometric observers of chapter 6 (adapter over observer.geometric)."""

from pythonfmu import Fmi2Causality

from fmus._slave import Slave
from observer.geometric import OBSERVER_DIAGNOSTICS, ObserverGains
from observer.geometric import GeometricObserver as Observer
from plant import BallbotParams
from plant.system import DEFAULT_H_INT, INPUTS, STATE_SIGNALS, sensor_layout

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter
SENSORS = sensor_layout()
#: the torques applied since the last sample (the plant's inputs)
TORQUES = INPUTS
NOT_MODEL = ("tau_max", "ripple_amplitude", "ripple_switches")


class GeometricObserver(Slave):
    """Sensors and applied torques in; the standard state estimate and diagnostics out."""

    author = "ballbot-fmi"
    description = "Geometric observers of thesis chapter 6: SO(3) (6-25) and the ballbot observer"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.dataclass_parameters(ObserverGains())
        self.dataclass_parameters(BallbotParams(), exclude=NOT_MODEL)
        self.boolean("use_friction", PAR, "keep the model's friction in the prediction")
        self.real("h_int", PAR, "s", "internal step of the prediction", DEFAULT_H_INT)
        self._s = self.signals(SENSORS, IN)
        self._u = self.signals(TORQUES, IN)
        self._x = self.signals(STATE_SIGNALS, OUT)
        self._d = self.signals(OBSERVER_DIAGNOSTICS, OUT)
        self._fb = self.boolean("attitude_fallback", OUT, "acc/mag unusable this sample: last good attitude kept")

    def initialize(self):
        self.component = Observer(
            self.dataclass_value(ObserverGains),
            self.dataclass_value(BallbotParams),
            bool(self.value("use_friction")),
            float(self.value("h_int")),
            warn=self.warning,
        )
        self._publish()

    def step(self, current_time, step_size):
        self.component.update(**self.inputs(self._s, SENSORS), **self.inputs(self._u, TORQUES), h=step_size)
        self._publish()

    def _publish(self):
        self.set_outputs(self._x, self.component.state_outputs().tolist())
        self.set_outputs(self._d, self.component.diag.tolist())
        self._vals[self._fb] = self.component.fallback
