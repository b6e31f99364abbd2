"""Fault injection on the pythonfmu FMUs (behind fmus/shim): illegal calls, arguments, variables,
GUID, resources and FMU-state bytes give fmi2Error with a message naming the call or variable,
never fmi2OK, never a crash; no state bytes can run code; the instance keeps answering."""
import math
import pickle
import shutil
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from conftest import expect_error
from scenarios.fmu import FmuInstance

ERROR = 3


@pytest.fixture
def controller(fmu_dir):
    made = []

    def make(name="ctrl"):
        f = FmuInstance(fmu_dir / "GeometricController.fmu", name)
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


@pytest.mark.parametrize("t, h, says", [(0.0, 0.0, "step size must be > 0"), (0.0, -1e-3, "step size must be > 0"),
                                        (float("nan"), 1e-3, "must be finite"),
                                        (-1e-3, 1e-3, "does not continue from the FMU's time"),
                                        (3e-3, 1e-3, "does not continue from the FMU's time")])
def test_step_arguments_are_checked(controller, t, h, says):
    f = controller()
    f.initialize()
    expect_error(f, f.slave.doStep, t, h, says=says)
    f.slave.doStep(0.0, 1e-3)                                      # nothing moved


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
    assert f.get(["fmu_error"]) == [False]                          # none of it reached Python


def test_a_parameter_error_at_initialisation_and_the_calls_after_it(controller):
    f = controller()
    expect_error(f, f.initialize, 0.0, {"eta": -1.0}, says="'eta'")
    expect_error(f, f.slave.doStep, 0.0, 1e-3, says="not allowed in error (after an earlier error) mode")
    assert math.isfinite(f.get(["tau[1]"])[0])                      # getters still answer


def test_guid_and_resources_are_checked_at_instantiation(fmu_dir, tmp_path):
    path = fmu_dir / "GeometricController.fmu"
    md = read_model_description(str(path))
    d = extract(str(path), unzipdir=str(tmp_path / "ok"))
    f = FmuInstance(path, "probe")                                  # for its logger callbacks
    bad = FMU2Slave(guid="{wrong}", unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="wrong-guid")
    with pytest.raises(Exception, match="Failed to instantiate"):
        bad.instantiate(callbacks=f._callbacks)
    assert "is not this FMU's" in f.log[-1][1]
    d2 = extract(str(path), unzipdir=str(tmp_path / "noresources"))
    shutil.rmtree(f"{d2}/resources")
    bare = FMU2Slave(guid=md.guid, unzipDirectory=d2, modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName="no-resources")
    with pytest.raises(Exception, match="Failed to instantiate"):   # no segfault inside pythonfmu
        bare.instantiate(callbacks=f._callbacks)
    assert "resources are missing" in f.log[-1][1]
    d3 = extract(str(path), unzipdir=str(tmp_path / "noslave"))
    (Path(d3) / "resources" / "geometric_controller.py").unlink()   # pythonfmu would segfault here
    slave = FMU2Slave(guid=md.guid, unzipDirectory=d3, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="no-slave")
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate(callbacks=f._callbacks)
    assert "no slave module" in f.log[-1][1]
    d4 = extract(str(path), unzipdir=str(tmp_path / "nopackage"))
    shutil.rmtree(Path(d4) / "resources" / "controller")           # the host's copy would be used
    slave = FMU2Slave(guid=md.guid, unzipDirectory=d4, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="no-package")
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate(callbacks=f._callbacks)
    assert "the package 'controller' it ships is missing" in f.log[-1][1]
    f.free()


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
    expect_error(f, s.deSerializeFMUstate, blob[:100], says="")     # truncated
    # a valid shim header with a pickle body: refused by the Python side, reported at fmi2SetFMUstate
    forged = s.deSerializeFMUstate(blob[:148] + evil)
    expect_error(f, s.setFMUstate, forged, says="not a ballbot-fmi FMU state")
    assert not marker.exists()
    s.freeFMUstate(forged)
    restored = s.deSerializeFMUstate(blob)                           # the real bytes still work
    s.setFMUstate(restored)
    s.doStep(1e-3, 1e-3)
    for st in (state, restored):
        s.freeFMUstate(st)


def test_another_fmus_state_is_refused(fmu_dir, controller):
    f = controller()
    f.initialize()
    other = FmuInstance(fmu_dir / "PerfectObserver.fmu", "obs")
    other.initialize()
    blob = bytes(other.slave.serializeFMUstate(other.slave.getFMUstate()))
    expect_error(f, f.slave.deSerializeFMUstate, blob, says="belongs to another FMU")
    other.free()
