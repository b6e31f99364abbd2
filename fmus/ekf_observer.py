"""Observer FMU: the error-state EKF (thesis section 8-1; adapter over observer.ekf)."""

from pythonfmu import Fmi2Causality, Fmi2Variability

from fmus._slave import Slave
from observer.ekf import COVARIANCE_OUTPUTS, EkfNoise, EkfStart, ErrorStateEkf
from plant import BallbotParams
from plant.params import ACTUATOR_FIELDS
from plant.signals import Layout, Signal
from plant.system import DEFAULT_H_INT, INPUTS, STATE_SIGNALS, sensor_layout

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter
SENSORS = sensor_layout()
#: the true state, for the consistency check only (a simulation connects the plant's state)
TRUTH = Layout(
    Signal("R_b_true", (3, 3), "1", "true body attitude, for the NEES only"),
    Signal("omega_b_true", (3,), "rad/s", "true body angular velocity, inertial, for the NEES only"),
    Signal("omega_s_true", (3,), "rad/s", "true sphere angular velocity, inertial, for the NEES only"),
)


class EkfObserver(Slave):
    """Sensors and applied torques in; the standard state estimate, the covariance diagonal and
    the consistency statistics out."""

    author = "ballbot-fmi"
    description = "Error-state extended Kalman filter on the ballbot's configuration space (thesis 8-1)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.dataclass_parameters(EkfNoise())
        self.dataclass_parameters(EkfStart())
        self.dataclass_parameters(BallbotParams(), exclude=ACTUATOR_FIELDS)
        self.boolean("use_friction", PAR, "keep the model's friction in the prediction")
        self.real("h_int", PAR, "s", "internal step of the prediction", DEFAULT_H_INT)
        self.boolean("evaluate_nees", PAR, "compute nees from the inputs *_true (else nees = 0)")
        self._s = self.signals(SENSORS, IN)
        self._u = self.signals(INPUTS, IN)
        self._t = self.signals(TRUTH, IN)
        self._x = self.signals(STATE_SIGNALS, OUT)
        self._P = self.signals(COVARIANCE_OUTPUTS, OUT)
        self._nis = self.real("nis", OUT, "1", "normalised innovation squared of the last correction")
        self._dof = self.real(
            "nis_dof",
            OUT,
            "1",
            "degrees of freedom of nis (chi-square for a consistent filter)",
            0.0,
            Fmi2Variability.discrete,
        )
        self._nees = self.real("nees", OUT, "1", "normalised estimation error squared of attitude and rates (9 dof)")
        self._fb = self.boolean("attitude_fallback", OUT, "acc or mag reading zero this sample: its rows left out")

    def initialize(self):
        self.component = ErrorStateEkf(
            self.dataclass_value(EkfNoise),
            self.dataclass_value(EkfStart),
            self.dataclass_value(BallbotParams),
            bool(self.value("use_friction")),
            float(self.value("h_int")),
            warn=self.warning,
        )
        self._publish(0.0)

    def step(self, current_time, step_size):
        self.component.update(**self.inputs(self._s, SENSORS), **self.inputs(self._u, INPUTS), h=step_size)
        truth = self.inputs(self._t, TRUTH) if self.value("evaluate_nees") else None
        self._publish(0.0 if truth is None else self.component.nees(*truth.values()))

    def _publish(self, nees):
        c = self.component
        self.set_outputs(self._x, c.state_outputs().tolist())
        self.set_outputs(self._P, c.P.diagonal().tolist())
        self._vals[self._nis] = c.nis
        self._vals[self._dof] = float(c.nis_dof)
        self._vals[self._nees] = nees
        self._vals[self._fb] = c.fallback
