"""FMU state: get/set and serialise capture everything, bit for bit, for every FMU (noise on)."""

import math

import pytest
from fmpy import read_model_description

from fmus.build import FMUS
from fmus.native.build import MODELS
from plant.so3 import rot_from_theta
from scenarios.engine.fmu import FmuInstance

ENC_QUANTUM = 2 * math.pi / 2048
NOISY = {"gyro_noise": 0.01, "acc_noise": 0.01, "mag_noise": 0.01, "enc_noise": 0.001, "seed": 3}
PARAMETERS = {
    "BallbotPlant": {
        **NOISY,
        "theta0[1]": 0.2,
        "omega_b0[2]": 0.3,
        "ripple_amplitude": 0.1,
        "ripple_phase[2]": 1.0,
        "ripple_amplitude2": 0.05,
        "tau_max": 0.15,
    },
    "Pendulum3D": {**NOISY, "theta0[1]": 1.0},
    "BallbotPlant4": {**NOISY, "theta0[1]": 0.2, "omega_b0[2]": 0.3, "ripple_amplitude": 0.1, "tau_max": 0.15},
    "DisturbanceSchedule": {"shape": "noise", "start": 0.003, "amplitude[1]": 1.0, "amplitude[2]": 0.5, "seed": 5},
    "ReferenceGenerator": {"kind": "circle"},
    "GeometricController": {"position_control": True, "C_i": 1.0},
    "GeometricController4": {"position_control": True, "C_i": 1.0},
    "AdaptiveController": {"manifold": "SO3"},
    "TrajectoryController": {"kind": "circle", "horizon": 0.05, "max_iter": 2},
    "RippleCanceller": {"harmonics": 2, "span": 2, "tau_max": 3.0},
    "RippleCanceller4": {"harmonics": 2},
    "GeometricObserver": {"init_from_measurement": True},
    "EkfObserver": {"init_from_measurement": True},
}
PERIOD = {"LqrController": 0.005, "KalmanObserver": 0.005, "TrajectoryController": 1e-3}  # their one step
#: the model identifiers of the FMUs built from fmus/build.py's FMUS (checked below)
NAMES = [
    "BallbotPlant",
    "BallbotPlant4",
    "GeometricController4",
    "DisturbanceSchedule",
    "ReferenceGenerator",
    "GeometricController",
    "AdaptiveController",
    "PerfectObserver",
    "GeometricObserver",
    "EkfObserver",
    "Pendulum3D",
    "LqrController",
    "KalmanObserver",
    "TrajectoryController",
    "RippleCanceller",
    "RippleCanceller4",
]


def _inputs(f, k):
    """Deterministic, plausible inputs: rotations near identity, small smooth signals otherwise."""
    values = {}
    for j, (name, v) in enumerate(f.variables.items()):
        if v.causality != "input" or v.type != "Real":
            continue
        base = name.split(".")[-1]
        if base.startswith("R_b["):  # a rotation near identity
            i, jj = (int(c) for c in base[4:-1].split(","))
            values[name] = float(rot_from_theta([0.01 * math.sin(0.3 * k + a) for a in range(3)])[i - 1, jj - 1])
        elif base.startswith("acc[3]"):
            values[name] = 1.0
        elif base.startswith("mag["):
            values[name] = (0.39, 0.0, -0.92)[int(base[4]) - 1]
        elif base.startswith("enc["):  # whole counts of a 2048-count encoder, changing now and then
            values[name] = ENC_QUANTUM * round(0.1 * math.sin(0.7 * k + j) / ENC_QUANTUM)
        else:
            values[name] = 0.1 * math.sin(0.7 * k + j)
    return values


def _outputs(f):
    names = [n for n, v in f.variables.items() if v.causality == "output"]
    return f.get(names)


def _steps(f, k0, n, h):
    out = []
    for k in range(k0, k0 + n):
        f.set(_inputs(f, k))
        f.slave.doStep(k * h, h)
        out.append(_outputs(f))
    return out


def test_every_fmu_declares_state_support(fmu_dir):
    for name in NAMES:
        cs = read_model_description(str(fmu_dir / f"{name}.fmu")).coSimulation
        assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate, name
        assert cs.canHandleVariableCommunicationStepSize == (name not in PERIOD), name
    assert len(NAMES) == len(FMUS) + len(MODELS)


@pytest.mark.parametrize("name", NAMES)
def test_get_step_set_step_is_bit_identical(fmu_dir, name):
    f = FmuInstance(fmu_dir / f"{name}.fmu", name.lower())
    f.initialize(parameters=PARAMETERS.get(name))
    h = PERIOD.get(name, 1e-3)
    _steps(f, 0, 7, h)
    state = f.slave.getFMUstate()
    first = _steps(f, 7, 9, h)
    f.slave.setFMUstate(state)
    again = _steps(f, 7, 9, h)
    assert first == again  # bit for bit, noise included
    # the serialised state restores the same, also after more steps
    blob = f.slave.serializeFMUstate(state)
    _steps(f, 16, 3, h)
    restored = f.slave.deSerializeFMUstate(blob)
    f.slave.setFMUstate(restored)
    assert _steps(f, 7, 9, h) == first
    f.slave.freeFMUstate(state)
    f.slave.freeFMUstate(restored)
    if name in MODELS:
        assert len({tuple(o) for o in first}) == len(first)  # the outputs (and the noise) really move
    f.free()


def _rss_kib():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4


@pytest.mark.parametrize("name", NAMES)
def test_100_instantiate_free_cycles(fmu_dir, name, capsys):
    f = FmuInstance(fmu_dir / f"{name}.fmu", "cycle")  # loads the library once
    s, h = f.slave, PERIOD.get(name, 1e-3)
    f.initialize(parameters=PARAMETERS.get(name))
    reference = _steps(f, 0, 2, h)
    s.fmi2FreeInstance(s.component)
    rss0 = _rss_kib()
    for _ in range(100):
        s.instantiate(callbacks=f._callbacks, loggingOn=True)
        f.initialize(parameters=PARAMETERS.get(name))
        assert _steps(f, 0, 2, h) == reference  # every instance starts afresh
        s.fmi2Terminate(s.component)
        s.fmi2FreeInstance(s.component)
    growth = _rss_kib() - rss0
    with capsys.disabled():
        print(f"\n  {name}: 100 instantiate/free cycles, resident memory growth {growth} KiB")
    s.freeLibrary()
    assert growth < 50_000


def test_load_unload_cycles_threads_and_outputs_before_the_first_step(fmu_dir):
    import threading

    path = fmu_dir / "BallbotPlant.fmu"
    for _ in range(5):  # load, instantiate, free, unload
        f = FmuInstance(path, "plant")
        f.initialize(parameters={"theta0[1]": 0.3})
        assert f.get(["b3[2]"])[0] == pytest.approx(-math.sin(0.3))  # outputs before any doStep
        f.free()
    f = FmuInstance(path, "threaded")
    f.initialize(parameters={"theta0[1]": 0.3})
    done = []
    worker = threading.Thread(target=lambda: done.append(_steps(f, 0, 20, 1e-3)))
    worker.start()
    worker.join()
    main = FmuInstance(path, "main")
    main.initialize(parameters={"theta0[1]": 0.3})
    assert done and done[0] == _steps(main, 0, 20, 1e-3)  # doStep from another thread: same result
    f.free()
    main.free()
