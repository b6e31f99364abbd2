"""Observer FMU: the geometric observers of chapter 6 (adapter over observer.geometric)."""

from pythonfmu import Fmi2Causality

from fmus._slave import Slave
from observer.geometric import OBSERVER_DIAGNOSTICS, ObserverGains
from observer.geometric import GeometricObserver as Observer
from plant import BallbotParams
from plant.system import DEFAULT_H_INT, OUTPUTS, STATE_SIGNALS

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter
SENSORS = [o for o in OUTPUTS if o[0].split("[")[0] in ("gyro", "acc", "mag", "enc")]
TORQUES = [(f"tau[{i}]", "N.m", f"applied motor torque {i} (held since the last sample)") for i in (1, 2, 3)] + [
    (f"tau_dist[{i}]", "N.m", f"known torque on the body, inertial, component {i}") for i in (1, 2, 3)
]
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
        y, u = self.finite_inputs(self._s, 12), self.finite_inputs(self._u, 6)
        self.component.update(y[0:3], y[3:6], y[6:9], y[9:12], u[0:3], u[3:6], step_size)
        self._publish()

    def _publish(self):
        self.set_outputs(self._x, self.component.state_outputs().tolist())
        self.set_outputs(self._d, self.component.diag.tolist())
        self._vals[self._fb] = self.component.fallback
