"""SSP export, run in an importer that is not the project's master (fmpy's SSP simulator)."""
import copy
import zipfile

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd, read_ssv
from fmpy.ssp.simulation import simulate_ssp

from scenarios.master import run
from scenarios.scenario import SCENARIO_DIR, load_scenario
from scenarios.ssp import export_ssp


def fmpy_parameter_set(path, sc):
    """The package's parameter set as fmpy's SSP master can apply it: it cannot set String
    variables (we check each dropped string equals the FMU's start value, so nothing is lost) and
    reads Booleans as numbers."""
    ps = read_ssv(str(path), resource=f"resources/{sc.name}.ssv")
    kept = []
    for p in ps.parameters:
        comp, var = p.name.split(".", 1)
        v = sc.components[comp].variables[var]
        if p.type == "String":
            assert p.value == v.start, f"{p.name} = {p.value!r} differs from the FMU's start {v.start!r}"
            continue
        if p.type == "Boolean":
            p.value = 1.0 if p.value == "true" else 0.0
        kept.append(p)
    ps.parameters = kept
    return ps


def test_exported_package_is_valid_and_complete(tmp_path, fmu_dir):
    sc = load_scenario(SCENARIO_DIR / "station-smc-s2.toml", fmu_dir)
    path = export_ssp(sc, tmp_path / "s.ssp")
    ssd = read_ssd(str(path))                                  # validates against the SSP 1.0 schema
    assert {e.name for e in ssd.system.elements} == set(sc.components)
    assert len(ssd.system.connections) == len(sc.connections)
    names = {p.name for p in read_ssv(str(path), resource=f"resources/{sc.name}.ssv").parameters}
    assert {f"plant.{n}" for n in sc.components["plant"].parameters} <= names
    assert "plant.tau_dist[1]" in names                          # a constant input, as a start value
    with zipfile.ZipFile(path) as z:
        assert {f"resources/{c.fmu.name}" for c in sc.components.values()} <= set(z.namelist())


@pytest.mark.parametrize("name, step, tol_master, tol_jacobi", [
    ("station-smc-s2", 0.001, 1e-4, 1e-5),
    ("linear-station", 0.005, 0.01, 1e-3),
])
def test_exported_scenario_matches_the_master_in_fmpy_ssp(tmp_path, fmu_dir, name, step, tol_master, tol_jacobi):
    """fmpy's SSP master is Jacobi with every connection starting at 0 and one step for all
    components. station-smc-s2 (1 ms, 4 FMUs, 15 s) ends within 1e-4 m of our Gauss–Seidel run;
    linear-station, whose filter and LQR run at 200 Hz in our 1 kHz loop, has to run everything
    at 5 ms there, and ends within 1 cm. Our master in Jacobi mode at fmpy's step comes closer
    still: what remains is fmpy's zero initial connections."""
    sc = load_scenario(SCENARIO_DIR / f"{name}.toml", fmu_dir)
    path = export_ssp(sc, tmp_path / f"{name}.ssp")
    res = simulate_ssp(str(path), stop_time=sc.stop, step_size=step, parameter_set=fmpy_parameter_set(path, sc))
    final = lambda get: np.array([get("plant.p[1]"), get("plant.p[2]"), get("plant.b3[3]")])
    theirs = final(lambda n: res[n][-1])
    ours = run(sc)
    jacobi = copy.deepcopy(sc)
    jacobi.algorithm, jacobi.step = "jacobi", step
    for c in jacobi.components.values():
        c.period_steps = 1
    ours_j = run(jacobi)
    assert ours.status == ours_j.status == "ok"
    assert np.max(np.abs(final(lambda n: ours.data[n][-1]) - theirs)) < tol_master
    assert np.max(np.abs(final(lambda n: ours_j.data[n][-1]) - theirs)) < tol_jacobi
    assert theirs[2] > 0.99                                    # and it really balanced there too
