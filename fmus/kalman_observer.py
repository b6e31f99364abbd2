"""Observer FMU: the steady-state Kalman filter of chapter 7 (adapter over observer.kalman)."""

from pythonfmu import Fmi2Causality

from fmus._slave import Slave
from observer.kalman import KalmanDesign, KalmanNoise
from observer.kalman import KalmanObserver as Filter
from plant import BallbotParams
from plant.params import ACTUATOR_FIELDS
from plant.system import INPUTS, STATE_SIGNALS, sensor_layout

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter
SENSORS = sensor_layout()
#: the motor torques applied since the last sample (the plant's input)
TORQUES = INPUTS.select("tau")


class KalmanObserver(Slave):
    """Sensors and the held torque in; the standard state estimate out (position dead-reckoned)."""

    author = "ballbot-fmi"
    description = "Steady-state Kalman filter on the linearised ballbot (thesis 7-2-3, 7-2-5)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.dataclass_parameters(KalmanNoise())
        self.dataclass_parameters(BallbotParams(), exclude=ACTUATOR_FIELDS)
        self.real("period", PAR, "s", "sampling period of the design (the scenario's period for this FMU)", 0.005)
        self.vector("acc_cal", 3, PAR, "1", "accelerometer reading at R_b = I (calibration)", (0.0, 0.0, 1.0))
        self.vector("mag_cal", 3, PAR, "1", "magnetometer reading at R_b = I (calibration)", (0.39, 0.0, -0.92))
        self.boolean(
            "bias_from_first_sample", PAR, "subtract the first gyroscope sample as its bias (the robot's calibration)"
        )
        self._s = self.signals(SENSORS, IN)
        self._u = self.signals(TORQUES, IN)
        self._x = self.signals(STATE_SIGNALS, OUT)
        self._fb = self.boolean("attitude_fallback", OUT, "acc/mag unusable this sample: last good attitude kept")

    def initialize(self):
        design = KalmanDesign(
            self.dataclass_value(BallbotParams), float(self.value("period")), self.dataclass_value(KalmanNoise)
        )
        acc_cal, mag_cal = ([float(self.value(f"{n}[{i}]")) for i in (1, 2, 3)] for n in ("acc_cal", "mag_cal"))
        self.component = Filter(design, acc_cal, mag_cal, bool(self.value("bias_from_first_sample")), warn=self.warning)
        self.set_outputs(self._x, self.component.state_outputs().tolist())

    def step(self, current_time, step_size):
        self.component.update(**self.inputs(self._s, SENSORS), **self.inputs(self._u, TORQUES), h=step_size)
        self.set_outputs(self._x, self.component.state_outputs().tolist())
        self._vals[self._fb] = self.component.fallback
