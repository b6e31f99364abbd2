"""Fault injection on the pythonfmu FMUs (behind fmus/shim): illegal calls, arguments, variables,
GUID, resources and FMU-state bytes give fmi2Error with a message naming the call or variable,
never fmi2OK, never a crash; no state bytes can run code; the instance keeps answering."""

import math
import pickle
import shutil
import struct
from pathlib import Path

import pytest
from conftest import expect_error
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from scenarios.engine.fmu import FmuInstance

ERROR = 3


@pytest.fixture
def controller(fmu_dir):
    made = []

    def make(name="ctrl"):
        f = FmuInstance(fmu_dir / "AdaptiveController.fmu", name)
        made.append(f)
        return f

    yield make
    for f in made:
        f.slave.freeInstance()


def test_call_sequence_is_enforced(controller):
    f = controller()
    s = f.slave
    expect_error(f, s.doStep, 0.0, 1e-3, says="fmi2DoStep is not allowed in instantiated mode")
    expect_error(f, s.getReal, [f.vr("tau[1]")], says="fmi2GetReal is not allowed in instantiated mode")
    expect_error(f, s.exitInitializationMode, says="fmi2ExitInitializationMode is not allowed in instantiated")
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    expect_error(f, s.enterInitializationMode, says="fmi2EnterInitializationMode is not allowed in initialization")
    s.exitInitializationMode()
    expect_error(f, lambda: s.setupExperiment(startTime=0.0), says="fmi2SetupExperiment is not allowed in step mode")
    s.doStep(0.0, 1e-3)
    s.terminate()
    expect_error(f, s.doStep, 1e-3, 1e-3, says="fmi2DoStep is not allowed in terminated mode")


@pytest.mark.parametrize(
    "t, h, says",
    [
        (0.0, 0.0, "step size must be > 0"),
        (0.0, -1e-3, "step size must be > 0"),
        (float("nan"), 1e-3, "must be finite"),
        (-1e-3, 1e-3, "does not continue from the FMU's time"),
        (3e-3, 1e-3, "does not continue from the FMU's time"),
    ],
)
def test_step_arguments_are_checked(controller, t, h, says):
    f = controller()
    f.initialize()
    expect_error(f, f.slave.doStep, t, h, says=says)
    f.slave.doStep(0.0, 1e-3)  # nothing moved


def test_variables_are_checked_before_python_sees_them(controller):
    f = controller()
    f.initialize()
    s = f.slave
    expect_error(f, s.getReal, [99999], says="unknown value reference 99999")
    expect_error(f, s.setReal, [f.vr("tau[1]")], [1.0], says="variable 'tau[1]' is an output")
    expect_error(f, s.setReal, [f.vr("omega_s_dot_max")], [1.0], says="'omega_s_dot_max' is a calculated parameter")
    expect_error(f, s.setReal, [f.vr("k_p")], [1.0], says="parameter 'k_p' is fixed")
    expect_error(f, s.setReal, [f.vr("law")], [1.0], says="variable 'law' (value reference")
    expect_error(f, s.setReal, [f.vr("R_b[1,1]")], [float("nan")], says="'R_b[1,1]' is not finite")
    s.doStep(0.0, 1e-3)
    assert f.get(["fmu_error"]) == [False]  # none of it reached Python


def test_a_parameter_error_at_initialisation_and_the_calls_after_it(controller):
    f = controller()
    expect_error(f, f.initialize, 0.0, {"eta": -1.0}, says="'eta'")
    expect_error(f, f.slave.doStep, 0.0, 1e-3, says="not allowed in error (after an earlier error) mode")
    assert math.isfinite(f.get(["tau[1]"])[0])  # getters still answer


def test_guid_and_resources_are_checked_at_instantiation(fmu_dir, tmp_path):
    path = fmu_dir / "AdaptiveController.fmu"
    md = read_model_description(str(path))
    d = extract(str(path), unzipdir=str(tmp_path / "ok"))
    f = FmuInstance(path, "probe")  # the raw instances below share its name, so their messages are filed here
    bad = FMU2Slave(
        guid="{wrong}", unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="probe"
    )
    with pytest.raises(Exception, match="Failed to instantiate"):
        bad.instantiate(callbacks=f._callbacks)
    assert "is not this FMU's" in f.log[-1][1]
    d2 = extract(str(path), unzipdir=str(tmp_path / "noresources"))
    shutil.rmtree(f"{d2}/resources")
    bare = FMU2Slave(
        guid=md.guid, unzipDirectory=d2, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="probe"
    )
    with pytest.raises(Exception, match="Failed to instantiate"):  # no segfault inside pythonfmu
        bare.instantiate(callbacks=f._callbacks)
    assert "resources are missing" in f.log[-1][1]
    d3 = extract(str(path), unzipdir=str(tmp_path / "noslave"))
    (Path(d3) / "resources" / "adaptive_controller.py").unlink()  # pythonfmu would segfault here
    slave = FMU2Slave(
        guid=md.guid, unzipDirectory=d3, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="probe"
    )
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate(callbacks=f._callbacks)
    assert "no slave module" in f.log[-1][1]
    d4 = extract(str(path), unzipdir=str(tmp_path / "nopackage"))
    shutil.rmtree(Path(d4) / "resources" / "controller")  # the host's copy would be used
    slave = FMU2Slave(
        guid=md.guid, unzipDirectory=d4, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="probe"
    )
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate(callbacks=f._callbacks)
    assert "the package 'controller' it ships is missing" in f.log[-1][1]
    f.free()


def _with_checksum(b):
    """Serialised guard state ``b`` with its FNV-1a 64 checksum recomputed (bytes 148..156 hold it,
    over bytes 8..148 and the body; written independently of fmus/shim)."""
    h = 0xCBF29CE484222325
    for x in b[8:148] + b[156:]:
        h = ((h ^ x) * 0x100000001B3) % 2**64
    return b[:148] + struct.pack("<Q", h) + b[156:]


def test_state_bytes_cannot_run_code_and_foreign_bytes_are_errors(controller, tmp_path):
    f = controller()
    f.initialize(parameters={"position_control": True})
    s = f.slave
    s.doStep(0.0, 1e-3)
    state = s.getFMUstate()
    blob = bytes(s.serializeFMUstate(state))
    marker = tmp_path / "pwned"

    class Exploit:
        def __reduce__(self):
            return (shutil.copy, (__file__, str(marker)))

    evil = pickle.dumps({"vals": [], "component": Exploit()})
    expect_error(f, s.deSerializeFMUstate, evil, says="not a ballbot-fmi FMU state")
    expect_error(f, s.deSerializeFMUstate, b"\0" * 300, says="not a ballbot-fmi FMU state")
    expect_error(f, s.deSerializeFMUstate, blob[:100], says="")  # truncated
    expect_error(f, s.deSerializeFMUstate, blob[:-1], says="altered or truncated (checksum)")
    expect_error(f, s.deSerializeFMUstate, blob[:8] + struct.pack("<d", 5.0) + blob[16:], says="checksum")  # time
    expect_error(f, s.deSerializeFMUstate, blob[:156] + evil, says="altered or truncated (checksum)")
    # a forger who recomputes the checksum: the Python side refuses the pickle body at fmi2SetFMUstate
    forged = s.deSerializeFMUstate(_with_checksum(blob[:156] + evil))
    expect_error(f, s.setFMUstate, forged, says="not a ballbot-fmi FMU state")
    assert not marker.exists()
    s.freeFMUstate(forged)
    restored = s.deSerializeFMUstate(blob)  # the real bytes still work
    s.setFMUstate(restored)
    s.doStep(1e-3, 1e-3)
    for st in (state, restored):
        s.freeFMUstate(st)


def test_another_fmus_state_is_refused(fmu_dir, controller):
    f = controller()
    f.initialize()
    other = FmuInstance(fmu_dir / "EkfObserver.fmu", "obs")
    other.initialize()
    blob = bytes(other.slave.serializeFMUstate(other.slave.getFMUstate()))
    expect_error(f, f.slave.deSerializeFMUstate, blob, says="belongs to another FMU")
    other.free()


def test_a_state_of_another_fmu_cannot_be_restored_or_freed_through_this_one(fmu_dir, controller):
    """Every FMU carries its own copy of the guard, which owns the states it made."""
    f = controller()
    f.initialize()
    other = FmuInstance(fmu_dir / "EkfObserver.fmu", "obs")
    other.initialize()
    theirs = other.slave.getFMUstate()
    expect_error(f, f.slave.setFMUstate, theirs, says="not made by this FMU")
    expect_error(f, f.slave.freeFMUstate, theirs, says="not made by this FMU")
    other.slave.setFMUstate(theirs)  # still theirs, still valid
    other.slave.freeFMUstate(theirs)
    other.free()


def test_illegal_boolean_and_string_values_are_errors(controller):
    f = controller()
    s = f.slave
    expect_error(f, s.setBoolean, [f.vr("position_control")], [2], says="neither fmi2True (1) nor fmi2False (0)")
    from ctypes import c_char_p, c_uint

    raw = (c_char_p * 1)(b"\xff\xfe")  # fmpy would encode a str first
    expect_error(
        f,
        s.fmi2SetString,
        s.component,
        (c_uint * 1)(f.vr("law")),
        1,
        raw,
        says="the value for 'law' is not valid UTF-8",
    )
    s.setString([f.vr("law")], ["computed-torque"])  # the instance keeps working
    f.initialize()


def test_a_state_taken_after_an_error_restores_into_error_mode(controller):
    f = controller()
    f.initialize()
    s = f.slave
    good = s.getFMUstate()
    s.setReal([f.vr("omega_b[1]")], [1e300])
    expect_error(f, s.doStep, 0.0, 1e-3, says="omega_b")
    broken = s.getFMUstate()
    s.setFMUstate(good)
    s.setReal([f.vr("omega_b[1]")], [0.0])
    s.doStep(0.0, 1e-3)  # back before the error
    s.setFMUstate(broken)  # legal: fmi2OK, this FMU's state
    expect_error(f, s.doStep, 1e-3, 1e-3, says="fmi2DoStep is not allowed in error")
    for st in (good, broken):
        s.freeFMUstate(st)


def test_a_non_finite_output_is_an_error_of_the_step_that_made_it(fmu_dir):
    """The EKF's NIS overflows for a gyro reading of 1e300 rad/s, which is finite
    on input: the step that computes it is refused, not the next one."""
    f = FmuInstance(fmu_dir / "EkfObserver.fmu", "obs")
    f.initialize()
    f.slave.setReal([f.vr("gyro[1]")], [1e300])
    expect_error(f, f.slave.doStep, 0.0, 1e-3, says="after the step: an input or parameter is beyond")
    f.free()


@pytest.mark.parametrize(
    "fmu, parameter, value",
    [
        ("LqrController", "theta_max", 1e-300),
        ("LqrController", "tau_rms", 1e300),
        ("KalmanObserver", "gyro_std", 1e300),
    ],
)
def test_design_parameters_whose_squares_overflow_are_named(fmu_dir, fmu, parameter, value):
    f = FmuInstance(fmu_dir / f"{fmu}.fmu", "lin")
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    f.set({parameter: value})
    expect_error(f, f.slave.exitInitializationMode, says=f"parameter '{parameter}' = {value!r}")
    f.free()


def test_a_truncated_variable_table_is_refused_at_instantiation(fmu_dir, tmp_path):
    import zipfile

    bad = tmp_path / "AdaptiveController.fmu"
    with zipfile.ZipFile(fmu_dir / "AdaptiveController.fmu") as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            dst.writestr(item, data[: len(data) // 2] if item.filename.endswith("fmi_variables.txt") else data)
    md = read_model_description(str(bad))
    s = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(str(bad)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="t",
    )
    messages = []
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: messages.append(msg.decode()))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    with pytest.raises(Exception, match="Failed to instantiate"):
        s.instantiate(callbacks=cb)
    assert any("fmi_variables.txt is truncated" in m for m in messages), messages


def test_a_forged_state_time_is_refused_when_restored(controller):
    """A forger who moves the guard header's time and recomputes the checksum: the time the
    Python side carries in its own state disagrees, and the restore is an error."""
    f = controller()
    f.initialize()
    s = f.slave
    s.doStep(0.0, 1e-3)
    blob = bytes(s.serializeFMUstate(s.getFMUstate()))
    forged = s.deSerializeFMUstate(_with_checksum(blob[:8] + struct.pack("<d", 5.001) + blob[16:]))
    expect_error(f, s.setFMUstate, forged, says="the state's time 5.001 s disagrees with its model's 0.001 s")
    expect_error(f, s.doStep, 5.001, 1e-3, says="not allowed in error")
    s.freeFMUstate(forged)
