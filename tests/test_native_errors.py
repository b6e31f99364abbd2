"""Fault injection on the native plant FMUs: every illegal call, argument, parameter, input and FMU
state is an error status with a log message naming the call or variable, never OK, never a crash,
and the instance keeps answering (FMI 2 and FMI 3)."""

import ctypes
import math

import pytest
from conftest import expect_error
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave

from plant import omni_wheel_layout
from scenarios.engine.fmu import FmuInstance

ERROR = 3
R_HAT = omni_wheel_layout(math.pi / 4)[0]


@pytest.fixture
def plant(fmu_dir):
    """A fresh BallbotPlant instance (FMI 2), not yet initialised; freed afterwards."""
    made = []

    def make(name="plant"):
        f = FmuInstance(fmu_dir / "BallbotPlant.fmu", name)
        made.append(f)
        return f

    yield make
    for f in made:
        f.slave.freeInstance()


def initialised(f, **parameters):
    f.initialize(parameters=parameters or None)
    return f


# --- call sequence -------------------------------------------------------------------------------
def test_calls_out_of_order_are_errors_and_the_instance_goes_on(plant):
    f = plant()
    s = f.slave
    expect_error(f, s.doStep, 0.0, 1e-3, says="fmi2DoStep is not allowed in instantiated mode")
    expect_error(f, s.getReal, [f.vr("energy")], says="fmi2GetReal is not allowed in instantiated mode")
    expect_error(f, s.exitInitializationMode, says="fmi2ExitInitializationMode is not allowed in instantiated")
    expect_error(f, s.terminate, says="fmi2Terminate is not allowed in instantiated mode")
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    expect_error(f, s.enterInitializationMode, says="fmi2EnterInitializationMode is not allowed in initialization")
    expect_error(
        f, lambda: s.setupExperiment(startTime=0.0), says="fmi2SetupExperiment is not allowed in initialization"
    )
    expect_error(f, s.doStep, 0.0, 1e-3, says="fmi2DoStep is not allowed in initialization mode")
    s.exitInitializationMode()
    expect_error(f, s.exitInitializationMode, says="fmi2ExitInitializationMode is not allowed in step mode")
    expect_error(f, lambda: s.setupExperiment(startTime=0.0), says="fmi2SetupExperiment is not allowed in step mode")
    s.doStep(0.0, 1e-3)  # still works after the refusals
    s.terminate()
    expect_error(f, s.doStep, 1e-3, 1e-3, says="fmi2DoStep is not allowed in terminated mode")
    assert f.get(["fmu_error"]) == [True]
    s.reset()  # reset leads back to a working instance
    initialised(f)
    s.doStep(0.0, 1e-3)
    assert math.isfinite(f.get(["energy"])[0])


@pytest.mark.parametrize(
    "t, h, says",
    [
        (0.0, 0.0, "step size must be > 0"),
        (0.0, -1e-3, "step size must be > 0"),
        (float("nan"), 1e-3, "must be finite"),
        (0.0, float("inf"), "must be finite"),
        (-1e-3, 1e-3, "does not continue from the FMU's time"),
        (5e-3, 1e-3, "does not continue from the FMU's time"),
    ],
)
def test_bad_step_arguments(plant, t, h, says):
    f = initialised(plant())
    expect_error(f, f.slave.doStep, t, h, says=says)
    f.slave.doStep(0.0, 1e-3)  # the time did not move


def test_steps_beyond_the_stop_time_and_going_back_through_a_state(plant):
    f = plant()
    f.initialize(stop_time=2e-3)
    s = f.slave
    s.doStep(0.0, 1e-3)
    state = s.getFMUstate()
    s.doStep(1e-3, 1e-3)
    expect_error(f, s.doStep, 2e-3, 1e-3, says="beyond the stop time")
    s.setFMUstate(state)  # back to t = 1 ms, legally
    s.doStep(1e-3, 1e-3)
    s.freeFMUstate(state)


# --- variables ------------------------------------------------------------------------------------
def test_variable_access_errors(plant):
    f = initialised(plant())
    s = f.slave
    expect_error(f, s.getReal, [99999], says="unknown value reference 99999")
    expect_error(f, s.setReal, [f.vr("energy")], [1.0], says="variable 'energy' is an output")
    expect_error(f, s.setBoolean, [f.vr("fmu_error")], [False], says="variable 'fmu_error' is a local variable")
    expect_error(f, s.setReal, [f.vr("m_b")], [20.0], says="parameter 'm_b' is fixed")
    expect_error(f, s.setReal, [f.vr("seed")], [1.0], says="variable 'seed' (value reference")
    expect_error(f, s.getInteger, [f.vr("energy")], says="is of type Real, not Integer")
    expect_error(f, s.setReal, [f.vr("tau[1]")], [float("inf")], says="'tau[1]' is not finite")
    expect_error(f, s.setString, [f.vr("wheel_layout")], ["x" * 100], says="'wheel_layout' is fixed")
    assert f.get(["m_b"]) == [12.93]  # nothing was stored
    s.doStep(0.0, 1e-3)


def test_a_set_call_with_one_bad_value_changes_nothing(plant):
    f = plant()
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    expect_error(f, f.slave.setReal, [f.vr("m_b"), f.vr("l")], [20.0, float("nan")], says="'l' is not finite")
    assert f.get(["m_b", "l"]) == [12.93, 0.4]


@pytest.mark.parametrize(
    "parameters, says",
    [
        ({"m_b": -1.0}, "parameter 'm_b' must be > 0"),
        ({"j_b[3]": 5.0}, "'j_b' violates the triangle inequality"),
        ({"D_v2[2]": -0.1}, "parameter 'D_v2' must be >= 0"),
        ({"alpha": 2.0}, "parameter 'alpha' must lie in (0, pi/2)"),
        ({"coulomb_width": 0.0}, "parameter 'coulomb_width' must be > 0"),
        ({"tau_max": -1.0}, "parameter 'tau_max' must be >= 0"),
        ({"gyro_noise": -0.1}, "parameter 'gyro_noise' must be >= 0"),
        ({"mag_field[1]": 0.0, "mag_field[3]": 0.0}, "parameter 'mag_field' must be a non-zero vector"),
        ({"seed": -1}, "parameter 'seed' must be >= 0"),
        ({"h_int": 0.0}, "parameter 'h_int' must be > 0"),
        ({"wheel_layout": "omni4"}, "parameter 'wheel_layout' must be omni3 or custom"),
        ({"wheel_layout": "custom", "r_hat[1,1]": 2.0}, "wheel vectors 'r_hat' must be unit vectors"),
        (
            {"wheel_layout": "custom", **{f"u_hat[{j + 1},{i + 1}]": R_HAT[j][i] for j in range(3) for i in range(3)}},
            "rank < 3",
        ),  # u_hat = r_hat: W = 0
        ({"omega_b0[1]": 1e200}, "non-finite energy"),
    ],
)
def test_invalid_parameters_fail_initialisation_naming_them(plant, parameters, says):
    f = plant()
    expect_error(f, f.initialize, 0.0, parameters, says=says)
    expect_error(f, f.slave.doStep, 0.0, 1e-3, says="not allowed in error (after an earlier error) mode")
    assert math.isfinite(f.slave.getReal([f.vr("energy")])[0])  # getters still answer
    f.slave.reset()
    initialised(f).slave.doStep(0.0, 1e-3)  # and reset recovers


def test_outputs_in_initialization_mode_follow_the_parameters_or_fail(plant):
    f = plant()
    s = f.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    f.set({"theta0[1]": 0.3})
    assert f.get(["b3[2]"])[0] == pytest.approx(-math.sin(0.3), abs=1e-15)
    f.set({"m_b": -1.0})
    expect_error(f, s.getReal, [f.vr("b3[2]")], says="parameter 'm_b' must be > 0")
    f.set({"m_b": 12.93})
    s.exitInitializationMode()


def test_an_h_int_too_small_for_the_step_is_an_error_not_a_hang(plant):
    f = initialised(plant(), h_int=1e-9)
    expect_error(f, f.slave.doStep, 0.0, 1e-3, says="parameter 'h_int' = 1e-09 s would take more than 100000")


# --- FMU state bytes -------------------------------------------------------------------------------
def test_fmu_state_bytes_are_checked(plant, fmu_dir):
    f = initialised(plant(), gyro_noise=0.01)
    s = f.slave
    s.doStep(0.0, 1e-3)
    state = s.getFMUstate()
    blob = bytes(s.serializeFMUstate(state))
    cases = {
        "garbage": (b"\x00" * len(blob), "not a ballbot-fmi FMU state"),
        "truncated": (blob[:-8], f"a serialized state of this FMU has {len(blob)} bytes"),
        "pickle": (b"\x80\x04\x95" + blob[3:], "not a ballbot-fmi FMU state"),
        "other format": (blob[:8] + (99).to_bytes(4, "little") + blob[12:], "the state has format 99"),
        "other token": (blob[:40] + b"{0" + blob[42:], "belongs to another FMU"),
        "NaN value": (blob[:-200] + b"\xff" * 8 + blob[-192:], "holds"),
        "R_b not a rotation": (_patched_rotation(blob, fmu_dir / "BallbotPlant.fmu"), "an R_b that is not a rotation"),
    }
    for data, says in cases.values():
        expect_error(f, s.deSerializeFMUstate, data, says=says)
    restored = s.deSerializeFMUstate(blob)  # the real bytes still restore
    s.setFMUstate(restored)
    s.doStep(1e-3, 1e-3)
    other = FmuInstance(fmu_dir / "Pendulum3D.fmu", "pendulum")  # another model's state is refused
    other.initialize()
    expect_error(other, other.slave.deSerializeFMUstate, blob, says="a serialized state of this FMU has")
    expect_error(other, other.slave.setFMUstate, state, says="was not made by this FMU")
    other.free()
    s.freeFMUstate(state)
    s.freeFMUstate(restored)


def _patched_rotation(blob, fmu):
    """The state bytes with R_b(1,1) of the model state set to 0 (finite, but not a rotation).

    Layout (fmus/native/fmu.c): a 96-byte header, the numeric variable values (8 bytes each),
    one 64-byte String slot, then the model state x = [R_s (9), R_b (9), ...]."""
    import struct

    md = read_model_description(str(fmu))
    n_store = sum(1 for v in md.modelVariables if v.type != "String")
    rb = 96 + 8 * n_store + 64 + 8 * 9
    assert struct.unpack_from("<d", blob, rb - 72)[0] == 1.0  # R_s(1,1) of the upright start
    return blob[:rb] + struct.pack("<d", 0.0) + blob[rb + 8 :]


def test_a_state_from_initialization_mode_restores_its_parameters(fmu_dir):
    """A state taken in initialization mode (parameters set, not yet initialised) and restored into
    another instance gives that instance the state's physics, not its own earlier model."""
    a = FmuInstance(fmu_dir / "BallbotPlant.fmu", "a")
    a.slave.setupExperiment(startTime=0.0)
    a.slave.enterInitializationMode()
    a.set({"m_b": 20.0, "theta0[1]": 0.3})
    a.get(["energy"])
    blob = bytes(a.slave.serializeFMUstate(a.slave.getFMUstate()))
    b = initialised(FmuInstance(fmu_dir / "BallbotPlant.fmu", "b"))
    for k in range(5):
        b.slave.doStep(k * 1e-3, 1e-3)
    b.slave.setFMUstate(b.slave.deSerializeFMUstate(blob))
    b.slave.exitInitializationMode()
    a.slave.exitInitializationMode()
    for k in range(50):
        a.slave.doStep(k * 1e-3, 1e-3)
        b.slave.doStep(k * 1e-3, 1e-3)
    assert b.get(["m_b"]) == [20.0] and b.get(["b3[2]", "energy"]) == a.get(["b3[2]", "energy"])
    a.free()
    b.free()


# --- instantiation ------------------------------------------------------------------------------------
def _raw_instantiate(fmu_dir, tmp_path, guid=None, fmu_type=1):
    """fmi2Instantiate called directly: returns (component or None, log messages)."""
    path = fmu_dir / "BallbotPlant.fmu"
    md = read_model_description(str(path))
    d = extract(str(path), unzipdir=str(tmp_path / f"x{guid}{fmu_type}"))  # never over a loaded library
    slave = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="BallbotPlant", instanceName="raw")
    log = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: log.append(msg.decode()))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    comp = slave.fmi2Instantiate(b"raw", fmu_type, (guid or md.guid).encode(), b"", ctypes.byref(cb), 0, 1)
    return slave, comp, log, cb


def test_a_wrong_guid_or_model_exchange_is_refused_at_instantiation(fmu_dir, tmp_path):
    slave, comp, log, _ = _raw_instantiate(fmu_dir, tmp_path, guid="{00000000-0000-0000-0000-000000000000}")
    assert not comp and "is not this FMU's" in log[-1]
    slave.freeLibrary()
    slave, comp, log, _ = _raw_instantiate(fmu_dir, tmp_path, fmu_type=0)
    assert not comp and "co-simulation only" in log[-1]
    slave.freeLibrary()
    slave, comp, log, cb = _raw_instantiate(fmu_dir, tmp_path)
    assert comp  # no resources needed
    slave.fmi2FreeInstance(comp)
    slave.freeLibrary()


# --- FMI 3 ------------------------------------------------------------------------------------------
def fmi3_instance(fmu_dir, tmp_path, name):
    """``(model description, FMU3Slave instantiated, error)`` for the FMI 3 build of ``name``;
    ``error(call, *args, says=...)`` asserts an error status and a log message containing ``says``."""
    path = fmu_dir / "fmi3" / f"{name}.fmu"
    md = read_model_description(str(path))
    log = []
    s = FMU3Slave(
        guid=md.guid,
        unzipDirectory=extract(str(path), unzipdir=str(tmp_path / "x")),
        modelIdentifier=name,
        instanceName="fmi3",
    )
    s.instantiate(logMessage=lambda env, status, cat, msg: log.append(msg.decode()))

    def error(call, *args, says):
        n = len(log)
        with pytest.raises(FMICallException) as err:
            call(*args)
        assert err.value.status == ERROR and says in " | ".join(log[n:]), log[n:]

    return md, s, error


def test_fmi3_errors_name_the_call_and_arrays_are_checked(fmu_dir, tmp_path):
    md, s, error = fmi3_instance(fmu_dir, tmp_path, "BallbotPlant")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    error(s.doStep, 0.0, 1e-3, says="fmi3DoStep is not allowed in instantiated mode")
    s.enterInitializationMode(startTime=0.0)
    error(s.setFloat64, [vr["theta0"]], [0.1, 0.2], says="2 values for variables holding 3")
    error(s.getFloat32, [vr["energy"]], says="no variables of that type")
    error(s.setFloat64, [vr["R_b"]], [1.0] * 9, says="variable 'R_b' is an output")
    s.setFloat64([vr["theta0"]], [0.3, 0.0, 0.0])
    s.exitInitializationMode()
    assert s.getFloat64([vr["b3"]], 3)[1] == pytest.approx(-math.sin(0.3), abs=1e-15)
    error(s.setFloat64, [vr["m_b"]], [1.0], says="parameter 'm_b' is fixed")
    error(s.enterEventMode, says="no event mode")
    s.doStep(0.0, 1e-3)
    s.terminate()
    s.freeInstance()
    s.freeLibrary()


# --- every other native FMU: the same layer, its own model part ---------------------------------------
#: the native FMUs over the geometric kernels and the sources, with what makes a first step legal
COMPONENTS = {
    "GeometricController": {},
    "GeometricController4": {},
    "GeometricObserver": {},
    "PerfectObserver": {},
    "ReferenceGenerator": {"kind": "circle"},
    "DisturbanceSchedule": {"shape": "noise", "amplitude[1]": 0.5, "start": 0.0},
    "TrajectoryController": {"horizon": 0.05, "max_iter": 2},
    "RippleCanceller": {},
    "RippleCanceller4": {},
}
#: an invalid parameter value per FMU and the message naming it
INVALID = [
    ("GeometricController", {"eta": -1.0}, "parameter 'eta' must be > 0"),
    ("GeometricController", {"K_d[2]": 0.0}, "parameter 'K_d' must be > 0, got element 2"),
    ("GeometricController", {"law": "pid"}, "parameter 'law' must be one of computed-torque, sliding-mode"),
    ("GeometricController", {"max_tilt": 2.0}, "parameter 'max_tilt' must lie in (0, pi/2)"),
    ("GeometricController", {"n_iter": 0}, "parameter 'n_iter' must be >= 1"),
    ("GeometricController", {"C_i": -1.0}, "parameter 'C_i' must be >= 0"),
    ("GeometricController", {"heading[1]": 0.0}, "parameter 'heading' must have a horizontal component"),
    ("GeometricController4", {"m_b": -1.0}, "parameter 'm_b' must be > 0"),
    ("GeometricObserver", {"L1[3]": -1.0}, "parameter 'L1' must be > 0, got element 3"),
    ("GeometricObserver", {"kind": "so2"}, "parameter 'kind' must be one of ballbot, so3"),
    ("GeometricObserver", {"acc_cal[3]": 0.0}, "parameters 'acc_cal' and 'mag_cal' must be non-zero and not parallel"),
    ("GeometricObserver", {"h_int": 0.0}, "parameter 'h_int' must be > 0"),
    ("GeometricObserver", {"j_b[3]": 5.0}, "'j_b' violates the triangle inequality"),
    ("ReferenceGenerator", {"kind": "spiral"}, "parameter 'kind' must be one of setpoint, circle, segments, figure8"),
    ("ReferenceGenerator", {"kind": "circle", "radius": 0.0}, "parameter 'radius' must be > 0"),
    ("ReferenceGenerator", {"n_vertices": 9}, "parameter 'n_vertices' must be 2..8"),
    ("ReferenceGenerator", {"kind": "segments", "t_delta": -1.0}, "parameter 't_delta' must be > 0"),
    ("DisturbanceSchedule", {"shape": "pulse", "duration": 0.0}, "parameter 'duration' must be > 0 for a pulse"),
    ("DisturbanceSchedule", {"period": 0.0}, "parameter 'period' must be > 0"),
    ("DisturbanceSchedule", {"seed": -1}, "parameter 'seed' must be an integer >= 0"),
    ("RippleCanceller", {"harmonics": 3}, "parameter 'harmonics' must be 1 or 2"),
    ("RippleCanceller", {"span": 17}, "parameter 'span' must be an integer in [1, 16]"),
    ("RippleCanceller", {"switches": 0.0}, "parameter 'switches' must be > 0 and finite"),
    ("RippleCanceller", {"residual_noise": -1.0}, "parameter 'residual_noise' must be > 0 and finite"),
    ("RippleCanceller4", {"tau_max": -1.0}, "parameter 'tau_max' must be >= 0 and finite"),
    ("RippleCanceller", {"m_b": -1.0}, "parameter 'm_b' must be > 0"),
    ("DisturbanceSchedule", {"shape": "noise", "amplitude[2]": -1.0}, "'amplitude' is a standard deviation"),
    ("TrajectoryController", {"kind": "figure8", "radius": -1.0}, "parameter 'radius' must be > 0"),
    ("TrajectoryController", {"max_tilt": 1.6}, "parameter 'max_tilt' must lie in (0, pi/2) rad"),
    ("TrajectoryController", {"horizon": 0.0}, "parameter 'horizon' must give 1 to 10000000 samples"),
    ("TrajectoryController", {"jacobian_stride": 0}, "parameter 'jacobian_stride' must be >= 1"),
    ("TrajectoryController", {"k_u": 0.0}, "parameter 'k_u' must be > 0"),
    ("TrajectoryController", {"tau_sat": 1.0}, "parameter 'tau_sat' must be finite and >= max_torque (10 N.m)"),
    ("TrajectoryController", {"sample_period": -1e-3}, "parameter 'sample_period' (the plan's step) must be > 0"),
    ("TrajectoryController", {"l": 0.0}, "parameter 'l' must be > 0"),
    ("TrajectoryController", {"h_int": 1e-9}, "parameter 'h_int' (1e-09 s) needs more than 100000 steps per sample"),
]


@pytest.fixture
def component(fmu_dir):
    """``component(name)``: a fresh instance of a native FMU (FMI 2), freed afterwards."""
    made = []

    def make(name):
        f = FmuInstance(fmu_dir / f"{name}.fmu", name.lower())
        made.append(f)
        return f

    yield make
    for f in made:
        f.slave.freeInstance()


def _first(f, kind):
    """The first Real variable of a causality, or None."""
    return next((n for n, v in f.variables.items() if v.causality == kind and v.type == "Real"), None)


@pytest.mark.parametrize("name", COMPONENTS)
def test_every_native_fmu_refuses_calls_out_of_order_and_bad_steps(component, name):
    f = component(name)
    s = f.slave
    out = _first(f, "output")
    expect_error(f, s.doStep, 0.0, 1e-3, says="fmi2DoStep is not allowed in instantiated mode")
    expect_error(f, s.getReal, [f.vr(out)], says="fmi2GetReal is not allowed in instantiated mode")
    expect_error(f, s.exitInitializationMode, says="fmi2ExitInitializationMode is not allowed in instantiated")
    initialised(f, **COMPONENTS[name])
    for t, h, says in (
        (0.0, 0.0, "step size must be > 0"),
        (float("nan"), 1e-3, "must be finite"),
        (2e-3, 1e-3, "does not continue"),
    ):
        expect_error(f, s.doStep, t, h, says=says)
    s.doStep(0.0, 1e-3)  # nothing moved
    s.terminate()
    expect_error(f, s.doStep, 1e-3, 1e-3, says="fmi2DoStep is not allowed in terminated mode")


@pytest.mark.parametrize("name", COMPONENTS)
def test_every_native_fmu_checks_value_references_types_and_causality(component, name):
    f = initialised(component(name), **COMPONENTS[name])
    s = f.slave
    out, par = _first(f, "output"), _first(f, "parameter")
    expect_error(f, s.getReal, [99999], says="unknown value reference 99999")
    expect_error(f, s.setReal, [f.vr(out)], [1.0], says=f"variable '{out}' is an output")
    if par:  # the PerfectObserver has none
        expect_error(f, s.setReal, [f.vr(par)], [1.0], says=f"parameter '{par}' is fixed")
    expect_error(f, s.getInteger, [f.vr(out)], says="is of type Real, not Integer")
    expect_error(f, s.setBoolean, [f.vr("fmu_error")], [False], says="variable 'fmu_error' is a local variable")
    inp = _first(f, "input")
    if inp:
        expect_error(f, s.setReal, [f.vr(inp)], [float("inf")], says=f"'{inp}' is not finite")
    s.doStep(0.0, 1e-3)  # the instance goes on; its flag tells that it reported errors
    assert f.get(["fmu_error"]) == [True]


@pytest.mark.parametrize("name, parameters, says", INVALID)
def test_invalid_parameters_of_every_native_fmu_are_named(component, name, parameters, says):
    f = component(name)
    expect_error(f, f.initialize, 0.0, {**COMPONENTS[name], **parameters}, says=says)
    expect_error(f, f.slave.doStep, 0.0, 1e-3, says="not allowed in error (after an earlier error) mode")
    f.slave.reset()
    initialised(f, **COMPONENTS[name]).slave.doStep(0.0, 1e-3)  # and reset recovers


def test_a_controller_calculated_parameter_is_not_settable_and_follows_max_tilt(component):
    f = component("GeometricController")
    s = f.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    expect_error(f, s.setReal, [f.vr("omega_s_dot_max")], [1.0], says="'omega_s_dot_max' is a calculated parameter")
    assert round(f.get(["omega_s_dot_max"])[0], 4) == 54.5510  # (5-76) at pi/4, section 5-5-6
    f.set({"max_tilt": 0.3})
    assert f.get(["omega_s_dot_max"])[0] < 54.0
    s.exitInitializationMode()


def test_a_non_finite_output_of_a_native_fmu_is_an_error_of_its_step(component):
    """The observer's Lyapunov value overflows for a finite gyro reading of 1e300 rad/s: that step
    is refused, and the outputs keep their last valid values."""
    f = initialised(component("GeometricObserver"))
    s = f.slave
    s.doStep(0.0, 1e-3)
    before = f.get(["V", "R_b[1,1]"])
    s.setReal([f.vr("gyro[1]")], [1e300])
    expect_error(f, s.doStep, 1e-3, 1e-3, says="output 'V' is inf after the step")
    assert f.get(["V", "R_b[1,1]"]) == before and f.get(["fmu_error"]) == [True]


def test_the_trajectory_controller_plans_at_its_first_rotation_and_refuses_a_wrong_step(component):
    """R_b = 0 before the host's first exchange: no torque, one warning, no plan; the plan is made
    at the first sample with a rotation. A communication step that is not the plan's sample
    period is an error naming the parameter."""
    f = initialised(component("TrajectoryController"), horizon=0.05, max_iter=2)
    f.set({f"R_b[{i},{i}]": 0.0 for i in (1, 2, 3)})
    for k in range(3):
        f.slave.doStep(k * 1e-3, 1e-3)
    assert f.get(["tau[1]", "tau[2]", "tau[3]", "R_b_plan[3,3]"]) == [0.0, 0.0, 0.0, 1.0]
    assert len([m for s, m in f.log if s == "WARNING" and "not a rotation" in m]) == 1, f.log
    f.set({f"R_b[{i},{i}]": 1.0 for i in (1, 2, 3)} | {"p[1]": 0.25})
    f.slave.doStep(3e-3, 1e-3)
    assert f.get(["p_plan[1]", "e_p[1]"]) == [0.25, 0.0]  # planned from the state at t = 3 ms
    expect_error(f, f.slave.doStep, 4e-3, 2e-3, says="the communication step 0.002 s is not the plan's sample period")


def test_a_controller_input_that_is_no_rotation_gives_no_torque_and_one_warning(component):
    """R_b = 0 (what a host feeds before its first exchange): torque 0, b_d = e3, out_of_domain,
    and a single warning however long it lasts."""
    f = initialised(component("GeometricController"))
    f.set({f"R_b[{i},{i}]": 0.0 for i in (1, 2, 3)})
    for k in range(3):
        f.slave.doStep(k * 1e-3, 1e-3)
    assert f.get(["tau[1]", "tau[2]", "tau[3]", "b_d[3]", "out_of_domain"]) == [0.0, 0.0, 0.0, 1.0, True]
    warnings = [m for s, m in f.log if s == "WARNING" and "not a rotation" in m]
    assert len(warnings) == 1, f.log


@pytest.mark.parametrize("name", COMPONENTS)
def test_the_state_bytes_of_every_native_fmu_are_checked(component, name):
    f = initialised(component(name), **COMPONENTS[name])
    s = f.slave
    s.doStep(0.0, 1e-3)
    state = s.getFMUstate()
    blob = bytes(s.serializeFMUstate(state))
    for data, says in (
        (b"\x00" * len(blob), "not a ballbot-fmi FMU state"),
        (blob[:-8], f"a serialized state of this FMU has {len(blob)} bytes"),
        (blob[:8] + (99).to_bytes(4, "little") + blob[12:], "the state has format 99"),
        (blob[:40] + b"{0" + blob[42:], "belongs to another FMU"),
        (blob[:96] + b"\xff" * 8 + blob[104:], "holds"),  # the first variable (fmu_error) NaN
    ):
        expect_error(f, s.deSerializeFMUstate, data, says=says)
    restored = s.deSerializeFMUstate(blob)
    s.setFMUstate(restored)
    s.doStep(1e-3, 1e-3)
    for st in (state, restored):
        s.freeFMUstate(st)


@pytest.mark.parametrize("name", COMPONENTS)
def test_every_native_fmu_checks_fmi3_calls_and_array_sizes(fmu_dir, tmp_path, name):
    md, s, error = fmi3_instance(fmu_dir, tmp_path, name)
    arrays = [v for v in md.modelVariables if v.causality == "input" and v.type == "Float64" and v.dimensions]
    params = [v for v in md.modelVariables if v.causality == "parameter" and v.type == "Float64"]
    error(s.doStep, 0.0, 1e-3, says="fmi3DoStep is not allowed in instantiated mode")
    s.enterInitializationMode(startTime=0.0)
    if arrays:
        error(s.setFloat64, [arrays[0].valueReference], [0.0], says="1 values for variables holding")
    s.exitInitializationMode()
    if params:
        error(s.setFloat64, [params[0].valueReference], [1.0], says="is fixed")
    s.doStep(0.0, 1e-3)
    s.terminate()
    s.freeInstance()
    s.freeLibrary()
