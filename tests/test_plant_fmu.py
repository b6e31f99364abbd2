"""The plant FMU: same trajectory as the library, valid model description, FMI error handling."""

import math

import numpy as np
import pytest
from conftest import HANGING, THESIS_551
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from plant import OUTPUTS, BallbotPlant
from scenarios.engine.fmu import FMICallException, FmuInstance

REAL_OUTPUTS = [n for n, _, _ in OUTPUTS.scalars()]


def initial_parameters(ini):
    d = {}
    for name in ("theta0", "omega_b0", "omega_s0", "p0"):
        for i, v in enumerate(getattr(ini, name)):
            d[f"{name}[{i + 1}]"] = v
    return d


def plant_fmu(fmu_dir, name, parameters=None):
    f = FmuInstance(fmu_dir / "BallbotPlant.fmu", name)
    f.initialize(parameters=parameters)
    return f


def test_validates_with_correct_model_structure(fmu_dir):
    path = fmu_dir / "BallbotPlant.fmu"
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert {u.variable.name for u in md.outputs} == {v.name for v in outputs}
    assert all(u.dependencies == [] for u in md.outputs)  # no direct feedthrough
    assert {u.variable.name for u in md.initialUnknowns} == {v.name for v in outputs}
    for u in md.initialUnknowns:
        assert all(d.causality == "parameter" for d in u.dependencies)
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.unit, f"{v.name} has no unit"


def test_fmu_reproduces_library_with_two_instances_and_another_fmu(fmu_dir):
    """Two plant instances (different states, one with torques) and a source FMU in one process."""
    a = plant_fmu(fmu_dir, "plantA", initial_parameters(THESIS_551))
    b = plant_fmu(fmu_dir, "plantB", initial_parameters(HANGING))
    src = FmuInstance(fmu_dir / "DisturbanceSchedule.fmu", "push")
    src.initialize(parameters={"shape": "pulse", "start": 0.05, "duration": 0.1, "amplitude[1]": -2.0})
    lib_a = BallbotPlant(initial=THESIS_551, warn=lambda m: None)
    lib_b = BallbotPlant(initial=HANGING, warn=lambda m: None)
    h = 1e-3
    for k in range(300):
        t = k * h
        tau = (0.3 * math.sin(7 * t), -0.2, 0.1 * math.cos(3 * t))
        dist = src.get(["tau_dist[1]", "tau_dist[2]", "tau_dist[3]"])
        a.set({"tau[1]": tau[0], "tau[2]": tau[1], "tau[3]": tau[2]})
        b.set({"tau_dist[1]": dist[0], "tau_dist[2]": dist[1], "tau_dist[3]": dist[2]})
        for f in (a, b, src):
            f.slave.doStep(t, h)
        lib_a.advance(h, tau)
        lib_b.advance(h, tau_dist=dist)
        if k % 30 == 29:
            np.testing.assert_allclose(a.get(REAL_OUTPUTS), lib_a.y, rtol=0, atol=1e-12)
            np.testing.assert_allclose(b.get(REAL_OUTPUTS), lib_b.y, rtol=0, atol=1e-12)
    assert b.get(["fallen"]) == [True] and a.get(["fallen"]) == [lib_a.fallen]
    for f in (a, b, src):
        f.free()


def test_outputs_are_valid_before_the_first_step(fmu_dir):
    f = plant_fmu(fmu_dir, "p0", initial_parameters(THESIS_551))
    np.testing.assert_allclose(f.get(REAL_OUTPUTS), BallbotPlant(initial=THESIS_551).y, atol=0)
    f.free()


@pytest.mark.parametrize(
    "name, value", [("m_b", -1.0), ("r_w", 0.0), ("j_b[3]", 5.0), ("h_int", 0.0), ("l", float("nan"))]
)
def test_bad_parameter_fails_initialisation_with_fmi2Error(fmu_dir, name, value):
    f = FmuInstance(fmu_dir / "BallbotPlant.fmu", "bad")
    with pytest.raises(FMICallException) as err:
        f.initialize(parameters={name: value})
    assert err.value.status == 3  # fmi2Error
    base = name.split("[")[0]
    assert f"'{base}'" in f.last_error()
    f.free()


def test_non_finite_input_is_refused_when_set_and_the_run_goes_on(fmu_dir):
    """A non-finite input is an fmi2Error at fmi2SetReal, the earliest point; nothing is stored."""
    f = plant_fmu(fmu_dir, "nan", initial_parameters(THESIS_551))
    f.slave.doStep(0.0, 1e-3)
    before = f.get(REAL_OUTPUTS)
    with pytest.raises(FMICallException) as err:
        f.set({"tau[2]": float("nan")})
    assert err.value.status == 3
    assert "'tau[2]' is not finite" in f.last_error()
    assert f.get(["tau[2]"]) == [0.0] and f.get(REAL_OUTPUTS) == before
    f.slave.doStep(1e-3, 1e-3)  # the instance works on
    assert np.all(np.isfinite(f.get(REAL_OUTPUTS)))
    f.free()


def test_fallen_turns_true_with_one_warning(fmu_dir):
    f = plant_fmu(fmu_dir, "fall", initial_parameters(THESIS_551))
    h = 1e-3
    for k in range(500):
        f.slave.doStep(k * h, h)
    assert f.get(["fallen"]) == [True]
    warnings = [m for s, m in f.log if s == "WARNING"]
    assert len(warnings) == 1 and "below horizontal" in warnings[0]
    f.free()


def test_custom_wheel_layout(fmu_dir):
    """wheel_layout = custom uses r_hat, u_hat. The omni layout turned by 120 deg about z is the
    same three wheels renumbered (wheel j takes wheel j+1's place), so torques (a, b, c) on it
    must give the default robot's motion under (c, a, b)."""
    from plant import omni_wheel_layout
    from plant.so3 import rot_z

    r, u = omni_wheel_layout(math.pi / 4)
    Rz = rot_z(2 * math.pi / 3)
    params = {"wheel_layout": "custom"}
    for name, vecs in (("r_hat", r @ Rz.T), ("u_hat", u @ Rz.T)):
        for j in range(3):
            for i in range(3):
                params[f"{name}[{j + 1},{i + 1}]"] = vecs[j, i]
    f = plant_fmu(fmu_dir, "custom", params)
    ref = BallbotPlant(warn=lambda m: None)
    for k in range(100):
        f.set({"tau[1]": 0.5, "tau[2]": -0.2, "tau[3]": 0.1})
        f.slave.doStep(k * 1e-3, 1e-3)
        ref.advance(1e-3, (0.1, 0.5, -0.2))
    got = dict(zip(REAL_OUTPUTS, f.get(REAL_OUTPUTS), strict=False))
    for name in ("omega_s[1]", "omega_s[2]", "omega_b[1]", "omega_b[2]", "p[1]", "p[2]", "b3[1]", "b3[2]"):
        assert got[name] == pytest.approx(ref.output(name), abs=1e-12), name
    f.free()
    bad = FmuInstance(fmu_dir / "BallbotPlant.fmu", "bad")
    with pytest.raises(FMICallException):
        bad.initialize(parameters={"wheel_layout": "custom", "r_hat[1,1]": 2.0})
    assert "'r_hat'" in bad.last_error()
    bad.free()
