"""Every scenario validation error names the file, line and key (issue: master, must-show 2)."""

import re

import pytest
from conftest import write_scenario

from scenarios.format.scenario import ScenarioError, load_scenario

PLANT = """
[components.plant]
fmu = "BallbotPlant"
inputs = { tau = [0.0, 0.0, 0.0], tau_dist = [0.0, 0.0, 0.0] }
"""
PUSH = """
[components.push]
fmu = "DisturbanceSchedule"
"""

CTRL = """
[components.ctrl]
fmu = "GeometricController"
"""

LQR = """
[components.ctrl]
fmu = "LqrController"
period = 0.005
"""

REF = """
[components.ref]
fmu = "ReferenceGenerator"
"""

CASES = {
    "metric of an unrecorded signal": (
        'step = 0.001\nstop = 1.0\nrecord = ["plant.p"]\n'
        + PLANT
        + '[metrics]\nm = { fn = "min", signal = "plant.b3[3]" }\n',
        r"\[metrics\] 'plant.b3\[3\]' is not recorded: add 'plant.b3\[3\]' to record",
    ),
    "expectation bound not a number": (
        "step = 0.001\nstop = 1.0\n" + PLANT + '[metrics]\nm = { fn = "min", signal = '
        '"plant.b3[3]" }\n[expect]\nm = { min = "zero" }\n',
        r"expectation 'm': min must be a number, got 'zero'",
    ),
    "expectation bound a Boolean": (
        "step = 0.001\nstop = 1.0\n" + PLANT + '[metrics]\nm = { fn = "min", signal = '
        '"plant.b3[3]" }\n[expect]\nm = { min = true }\n',
        r"min must be a number, got True",
    ),
    "parameters not a table": (
        "step = 0.001\nstop = 1.0\n" + PLANT + 'parameters = "m_b=20"\n',
        r":7: \[components.plant.parameters\] parameters is a table",
    ),
    "vertex rows off n_vertices": (
        "step = 0.001\nstop = 1.0\n" + REF + 'parameters = { kind = "segments", n_vertices = 4, '
        "vertices = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]] }\n",
        r"\[components.ref.parameters.n_vertices\] 'n_vertices' = 4 but 3 rows of 'vertices' are given",
    ),
    "LQR delay": (
        "step = 0.001\nstop = 1.0\n" + LQR + "parameters = { delay = 2 }\n",
        r":7: \[components.ctrl.parameters.delay\] parameter 'delay' must be 0 or 1 sample, got 2",
    ),
    "LQR torque limit": (
        "step = 0.001\nstop = 1.0\n" + LQR + "parameters = { tau_sat = -1.0 }\n",
        r":7: \[components.ctrl.parameters.tau_sat\] parameter 'tau_sat' must be > 0",
    ),
    "design period off the component's": (
        "step = 0.001\nstop = 1.0\n" + LQR + "parameters = { period = 0.01 }\n",
        r":7: \[components.ctrl.parameters.period\] parameter 'period' of FMU "
        r"'LqrController' is the period its design is made for and must be the "
        r"component's period, 0.005 s; got 0.01",
    ),
    "misspelt reference kind": (
        "step = 0.001\nstop = 1.0\n" + REF + 'parameters = { kind = "circel" }\n',
        r":6: \[components.ref.parameters.kind\] parameter 'kind' must be one of setpoint, circle",
    ),
    "too many vertices": (
        "step = 0.001\nstop = 1.0\n" + REF + 'parameters = { kind = "segments", n_vertices = 9 }\n',
        r":6: \[components.ref.parameters.n_vertices\] parameter 'n_vertices' must be 2..8, got 9",
    ),
    "connections not a list": (
        "step = 0.001\nstop = 1.0\nconnections = 5\n" + PLANT,
        r":3: \[connections\] connections is a list of",
    ),
    "record not a list": (
        'step = 0.001\nstop = 1.0\nrecord = "plant.b3"\n' + PLANT,
        r":3: \[record\] record is a list of",
    ),
    "record too large": ("step = 0.001\nstop = 1e9\n" + PLANT, r":2: \[stop\] recording 45 signals for .* GiB"),
    "too short a vector": (
        "step = 0.001\nstop = 1.0\n" + PLANT + "parameters = { theta0 = [0.1, 0.0] }\n",
        r":7: \[components.plant.parameters.theta0\] 'theta0' of FMU 'BallbotPlant' has 3 elements",
    ),
    "list for a scalar": (
        "step = 0.001\nstop = 1.0\n" + PLANT + "parameters = { m_b = [1.0, 2.0] }\n",
        r":7: \[components.plant.parameters.m_b\] 'm_b' of FMU 'BallbotPlant' is a scalar",
    ),
    "negative mass": (
        "step = 0.001\nstop = 1.0\n" + PLANT + "parameters = { m_b = -3.0 }\n",
        r":7: \[components.plant.parameters.m_b\] 'm_b' = -3.0 is beyond its min 0.0",
    ),
    "zero mass": (
        "step = 0.001\nstop = 1.0\n" + PLANT + "parameters = { m_b = 0.0 }\n",
        r":7: \[components.plant.parameters.m_b\] parameter 'm_b' must be > 0",
    ),
    "inertia triangle": (
        "step = 0.001\nstop = 1.0\n" + PLANT + "parameters = { j_b = [1.0, 1.0, 5.0] }\n",
        r":7: \[components.plant.parameters.j_b\] parameter 'j_b' violates the triangle inequality",
    ),
    "seed beyond 32 bits": (
        "step = 0.001\nstop = 1.0\n" + PLANT + "parameters = { seed = 99999999999 }\n",
        r":7: \[components.plant.parameters.seed\] 'seed' is a 32-bit Integer",
    ),
    "misspelt enum": (
        "step = 0.001\nstop = 1.0\n" + CTRL + 'parameters = { law = "pid" }\n',
        r":6: \[components.ctrl.parameters.law\] parameter 'law' must be one of computed-torque, sliding-mode",
    ),
    "non-positive step": (
        "step = 0.0\nstop = 1.0\n" + PLANT,
        r":1: \[step\] the communication step must be a positive number, got 0.0",
    ),
    "negative step": ("step = -0.001\nstop = 1.0\n" + PLANT, r":1: \[step\] .* got -0.001"),
    "stop before start": (
        "step = 0.001\nstart = 2.0\nstop = 1.0\n" + PLANT,
        r":3: \[stop\] the stop time must be .* greater than start",
    ),
    "stop not on grid": ("step = 0.003\nstop = 1.0\n" + PLANT, r"\[stop\] .* is not a multiple of step"),
    "unknown top-level key": (
        "step = 0.001\nstop = 1.0\nstpo_when = 1\n" + PLANT,
        r":3: \[stpo_when\] unknown key 'stpo_when'",
    ),
    "unknown FMU": (
        'step = 0.001\nstop = 1.0\n[components.plant]\nfmu = "BallbotPlnat"\n',
        r":4: \[components.plant.fmu\] unknown FMU 'BallbotPlnat'; did you mean 'BallbotPlant'\? \(in .*: (.*, )?BallbotPlant, ",
    ),
    "model name with a folder": (
        'step = 0.001\nstop = 1.0\n[components.plant]\nfmu = "../x/BallbotPlant"\n',
        r":4: \[components.plant.fmu\] '../x/BallbotPlant' is neither a model name of .* nor a path",
    ),
    "FMU file missing": (
        'step = 0.001\nstop = 1.0\n[components.plant]\nfmu = "mine/Nope.fmu"\n',
        r":4: \[components.plant.fmu\] no FMU file .*/mine/Nope.fmu",
    ),
    "unknown parameter": (
        "step = 0.001\nstop = 1.0\n" + PLANT + "parameters = { m_bb = 1.0 }\n",
        r":7: \[components.plant.parameters.m_bb\] FMU 'BallbotPlant' has no parameter 'm_bb'",
    ),
    "not a parameter": (
        "step = 0.001\nstop = 1.0\n" + PLANT + "parameters = { energy = 1.0 }\n",
        r"'energy' of FMU 'BallbotPlant' is not a parameter \(causality output\)",
    ),
    "unknown parameter set": (
        "step = 0.001\nstop = 1.0\n" + PLANT + 'parameter_set = "table9"\n',
        r"\[components.plant.parameter_set\] unknown parameter set 'table9'",
    ),
    "unknown variable in a connection": (
        'step = 0.001\nstop = 1.0\nconnections = [["push.tau_disturbance", "plant.tau_dist"]]\n'
        + PUSH
        + PLANT.replace(", tau_dist = [0.0, 0.0, 0.0]", ""),
        r":3: \[connections\[0\]\] component 'push' \(DisturbanceSchedule.fmu\) has no variable 'tau_disturbance'",
    ),
    "unknown component": (
        'step = 0.001\nstop = 1.0\nconnections = [["pusher.tau_dist", "plant.tau_dist"]]\n' + PLANT,
        r":3: \[connections\[0\]\] unknown component 'pusher'",
    ),
    "type mismatch": (
        'step = 0.001\nstop = 1.0\nconnections = [["plant.fallen", "plant.tau[1]"]]\n'
        + PLANT.replace("tau = [0.0, 0.0, 0.0]", '"tau[2]" = 0.0, "tau[3]" = 0.0'),
        r"type mismatch: 'plant.fallen' is Boolean but 'plant.tau\[1\]' is Real",
    ),
    "causality: input as source": (
        'step = 0.001\nstop = 1.0\nconnections = [["plant.tau", "push.amplitude"]]\n' + PLANT + PUSH,
        r"'plant.tau\[1\]' is not an output \(causality input\)",
    ),
    "causality: output as destination": (
        'step = 0.001\nstop = 1.0\nconnections = [["push.tau_dist", "plant.omega_b"]]\n' + PLANT + PUSH,
        r"'plant.omega_b\[1\]' is not an input \(causality output\)",
    ),
    "shape mismatch": (
        'step = 0.001\nstop = 1.0\nconnections = [["plant.R_b", "plant.tau"]]\n' + PLANT,
        r"'plant.R_b' has 9 elements but 'plant.tau' has 3",
    ),
    "unconnected input": (
        'step = 0.001\nstop = 1.0\n[components.plant]\nfmu = "BallbotPlant"\ninputs = { tau = [0.0, 0.0, 0.0] }\n',
        r":3: \[components.plant\] input 'plant.tau_dist\[1\]' is not connected and has no constant value",
    ),
    "duplicate connection": (
        'step = 0.001\nstop = 1.0\nconnections = [["push.tau_dist", "plant.tau_dist"], ["push.tau_dist", "plant.tau_dist"]]\n'
        + PUSH
        + PLANT.replace(", tau_dist = [0.0, 0.0, 0.0]", ""),
        r"\[connections\[1\]\] input 'plant.tau_dist\[1\]' is connected twice \(also from 'push.tau_dist\[1\]'\)",
    ),
    "connected and constant": (
        'step = 0.001\nstop = 1.0\nconnections = [["push.tau_dist", "plant.tau_dist"]]\n' + PUSH + PLANT,
        r"input 'plant.tau_dist\[1\]' is both connected and given a constant value",
    ),
    "period not a multiple": (
        "step = 0.001\nstop = 1.0\n" + PLANT + "period = 0.0025\n",
        r"\[components.plant.period\] period 0.0025 must be a positive multiple of step",
    ),
    "unknown component key": (
        "step = 0.001\nstop = 1.0\n" + PLANT + "parameter = { m_b = 1.0 }\n",
        r"\[components.plant.parameter\] unknown key 'parameter'",
    ),
    "unknown metric function": (
        "step = 0.001\nstop = 1.0\n" + PLANT + '[metrics]\nx = { fn = "maximum", signal = "plant.energy" }\n',
        r"metric 'x' needs fn = one of",
    ),
    "metric of an unknown signal": (
        "step = 0.001\nstop = 1.0\n" + PLANT + '[metrics]\nx = { fn = "max", signal = "plant.enrgy" }\n',
        r"component 'plant' \(BallbotPlant.fmu\) has no variable 'enrgy'",
    ),
    "expectation without metric": (
        "step = 0.001\nstop = 1.0\n" + PLANT + "[expect]\ny = { max = 1.0 }\n",
        r"expectation 'y' names no metric",
    ),
    "stop_when not Boolean": (
        'step = 0.001\nstop = 1.0\nstop_when = "plant.energy"\n' + PLANT,
        r":3: \[stop_when\] stop_when must name one Boolean output",
    ),
    "not TOML": ("step = = 1\n", r"not valid TOML"),
    "infinite stop": ("step = 0.001\nstop = inf\n" + PLANT, r"\[stop\] the stop time must be a finite number"),
    "text start": (
        'step = 0.001\nstart = "zero"\nstop = 1.0\n' + PLANT,
        r":2: \[start\] the start time must be a finite number",
    ),
    "wrong parameter type": (
        "step = 0.001\nstop = 1.0\n" + PLANT + 'parameters = { m_b = "heavy" }\n',
        r"\[components.plant.parameters.m_b\] 'm_b' is Real; the value 'heavy' is not",
    ),
    "wrong input type": (
        'step = 0.001\nstop = 1.0\n[components.plant]\nfmu = "BallbotPlant"\ninputs = { tau = [0.0, true, 0.0], tau_dist = [0.0, 0.0, 0.0] }\n',
        r"'tau\[2\]' is Real; the value True is not",
    ),
    "recording an input": (
        'step = 0.001\nstop = 1.0\nrecord = ["plant.tau"]\n' + PLANT,
        r":3: \[record\] 'plant.tau\[1\]' is a Real input: only Real and Boolean outputs are recorded",
    ),
    "stop off a component's period": (
        "step = 0.001\nstop = 1.002\n" + PLANT + "period = 0.005\n",
        r"\[components.plant.period\] stop - start = 1.002 is not a multiple of the period",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_validation_error(case, tmp_path, fmu_dir):
    text, pattern = CASES[case]
    path = write_scenario(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path, fmu_dir)
    msg = str(err.value)
    assert msg.startswith(str(path)), msg
    assert re.search(pattern, msg), msg


def test_a_valid_scenario_loads_and_expands_vectors(tmp_path, fmu_dir):
    path = write_scenario(
        tmp_path,
        'step = 0.001\nstop = 1.0\nconnections = [["push.tau_dist", "plant.tau_dist"]]\n'
        + PUSH
        + PLANT.replace(", tau_dist = [0.0, 0.0, 0.0]", "")
        + 'parameter_set = "table5-1-alternative"\nparameters = { theta0 = [0.1, 0.2, 0.3] }\n',
    )
    sc = load_scenario(path, fmu_dir)
    assert sc.connections == [("push", f"tau_dist[{i}]", "plant", f"tau_dist[{i}]") for i in (1, 2, 3)]
    plant = sc.components["plant"]
    assert plant.parameters["m_b"] == 20.0 and plant.parameters["j_b[3]"] == 1.0
    assert plant.parameters["theta0[2]"] == 0.2
    assert list(sc.components) == ["push", "plant"]  # stepping order = file order


def test_a_truncated_fmu_is_named(tmp_path, fmu_dir):
    d = tmp_path / "fmus"
    d.mkdir()
    (d / "BallbotPlant.fmu").write_bytes((fmu_dir / "BallbotPlant.fmu").read_bytes()[:5000])
    path = write_scenario(tmp_path, "step = 0.001\nstop = 1.0\n" + PLANT)
    with pytest.raises(
        ScenarioError,
        match=r":5: \[components.plant.fmu\] .*BallbotPlant.fmu is not a readable FMU "
        r"\(BadZipFile",
    ):
        load_scenario(path, d)


def test_the_line_is_the_assignment_in_the_components_table(tmp_path, fmu_dir):
    text = (
        'description = "l and m_b appear here first"\nstep = 0.001\nstop = 1.0\n'
        '[components.push]\nfmu = "DisturbanceSchedule"\n'
        '[components.plant]\n# m_b = 12.93 would be the nominal value\nfmu = "BallbotPlnat"\n'
        "parameters = { l = 0.0 }\n"
    )
    with pytest.raises(ScenarioError, match=r":8: \[components.plant.fmu\] unknown FMU 'BallbotPlnat'"):
        load_scenario(write_scenario(tmp_path, text), fmu_dir)
    text = (
        text.replace("BallbotPlnat", "BallbotPlant")
        + "inputs = { tau = [0.0, 0.0, 0.0], tau_dist = [0.0, 0.0, 0.0] }\n"
    )
    with pytest.raises(ScenarioError, match=r":9: \[components.plant.parameters.l\] parameter 'l' must be > 0"):
        load_scenario(write_scenario(tmp_path, text), fmu_dir)


def test_a_file_that_is_not_utf8_text_is_named(tmp_path, fmu_dir):
    path = tmp_path / "latin.toml"
    path.write_bytes('description = "caf\xe9"\n'.encode("latin-1"))
    with pytest.raises(ScenarioError, match=rf"{re.escape(str(path))}: not a UTF-8 text file"):
        load_scenario(path, fmu_dir)
