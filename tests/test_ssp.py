"""SSP export, run in importers that are not the project's master: fmpy's SSP simulator and
libcosim (libcosimpy from PyPI, in a venv without the project)."""

import copy
import json
import subprocess
import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import ParameterSet, read_ssd, read_ssv
from test_native_plant import isolated_venv  # noqa: F401  (the fixture: a venv with only the named packages)

from scenarios.command.cli import main
from scenarios.engine.fmu import FmuInstance
from scenarios.engine.master import run
from scenarios.export.ssp import NS, SspExportError, export_ssp, limitations
from scenarios.format.scenario import SCENARIO_DIR, load_scenario

pytestmark = pytest.mark.slow  # the full tier only: see README (fast tier: pytest -m "not slow")

#: the plant signals compared, and where each is in a row
PLANT = ["p[1]", "p[2]", "b3[1]", "b3[2]", "b3[3]", *(f"R_b[{i},{j}]" for i in (1, 2, 3) for j in (1, 2, 3))]
SIGNALS = {"p": slice(0, 2), "b3": slice(2, 5), "R_b": slice(5, 14)}

#: runs a package in libcosim: ``python -c LIBCOSIM_RUN package.ssp job.json out.json``; the job gives
#: the step to force (ns, or null for the package's own), the rows, the steps per row and the plant's
#: value references; out.json gets the plant's values after each row's steps
LIBCOSIM_RUN = """
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
package, job, out = sys.argv[1], json.load(open(sys.argv[2])), sys.argv[3]
ex = CosimExecution.from_ssp_file(package, *([job["step"]] if job["step"] else []))
values = CosimObserver.create_last_value()
ex.add_observer(values)
plant = ex.slave_index_from_instance_name("plant")
rows = []
for _ in range(job["rows"]):
    assert ex.step(job["every"])
    rows.append(values.last_real_values(plant, job["vrs"]))
json.dump(rows, open(out, "w"))
"""


def fmpy_parameter_set(path, sc):
    """The components' parameter bindings as one set that fmpy's SSP master can apply (it takes
    ``component.variable`` names and ignores the package's bindings): it cannot set String variables
    (we check each dropped string equals the FMU's start value, so nothing is lost) and reads
    Booleans as numbers."""
    kept = []
    for element in read_ssd(str(path)).system.elements:
        for p in (p for b in element.parameterBindings for s in b.parameterValues for p in s.parameters):
            v = sc.components[element.name].variables[p.name]
            if p.type == "String":
                assert p.value == v.start, f"{element.name}.{p.name} = {p.value!r}, the FMU's start is {v.start!r}"
                continue
            if p.type == "Boolean":
                p.value = 1.0 if p.value == "true" else 0.0
            p.name = f"{element.name}.{p.name}"
            kept.append(p)
    return ParameterSet(name=sc.name, parameters=kept)


def test_exported_package_is_valid_and_complete(tmp_path, fmu_dir):
    sc = load_scenario(SCENARIO_DIR / "linear-station.toml", fmu_dir)
    path = export_ssp(sc, tmp_path / "s.ssp")
    ssd = read_ssd(str(path))  # validates the .ssd and every .ssv it binds
    assert {e.name for e in ssd.system.elements} == set(sc.components)
    assert len(ssd.system.connections) == len(sc.connections)
    assert not ssd.system.parameterBindings  # each component binds its own (all that libcosim reads)
    for e in ssd.system.elements:
        comp = sc.components[e.name]
        [binding] = e.parameterBindings
        assert binding.source == f"resources/{e.name}.ssv"
        names = {p.name for p in read_ssv(str(path), resource=binding.source).parameters}
        assert names == set(comp.parameters) | set(comp.inputs), e.name
    assert "tau_dist[1]" in set(sc.components["plant"].inputs)  # a constant input, as a start value
    root = ElementTree.fromstring(zipfile.ZipFile(path).read("SystemStructure.ssd"))
    hints = {
        c.get("name"): float(c.find(".//osp:StepSizeHint", NS).get("value"))
        for c in root.iter(f"{{{NS['ssd']}}}Component")
        if c.find(".//osp:StepSizeHint", NS) is not None
    }
    assert hints == {"obs": 0.005, "ctrl": 0.005}  # the multirate periods, for libcosim
    assert float(root.find(".//osp:FixedStepAlgorithm", NS).get("baseStepSize")) == sc.step
    experiment = root.find("ssd:DefaultExperiment", NS)
    assert (float(experiment.get("startTime")), float(experiment.get("stopTime"))) == (sc.start, sc.stop)
    with zipfile.ZipFile(path) as z:
        assert {f"resources/{c.fmu.name}" for c in sc.components.values()} <= set(z.namelist())


def test_what_the_package_cannot_carry_is_warned_and_written_into_it(tmp_path, fmu_dir, capsys):
    out = tmp_path / "l.ssp"
    assert main(["--fmus", str(fmu_dir), "export-ssp", "linear-station", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    sc = load_scenario(SCENARIO_DIR / "linear-station.toml", fmu_dir)
    for key in (
        "step = 0.001 s",
        'algorithm = "gauss-seidel"',
        "components.obs.period = 0.005 s",
        "components.ctrl.period = 0.005 s",
        f"record ({len(sc.record)} signals",
        f"metrics ({len(sc.metrics)})",
        f"expect ({len(sc.expect)})",
        f"figures ({len(sc.figures)})",
    ):
        assert f"warning: linear-station.ssp: {key}" in err, key
    root = ElementTree.fromstring(zipfile.ZipFile(out).read("SystemStructure.ssd"))
    assert [e.text for e in root.iter("NotCarried")] == limitations(sc)
    fall = load_scenario(SCENARIO_DIR / "fall-open-loop.toml", fmu_dir)
    assert any(n.startswith('stop_when = "plant.fallen" is not carried') for n in limitations(fall))
    assert not any(n.startswith("algorithm") for n in limitations(fall))  # one component: no order to lose


def test_a_type_the_package_cannot_hold_is_refused_by_name(tmp_path, fmu_dir):
    sc = load_scenario(SCENARIO_DIR / "linear-station.toml", fmu_dir)
    plant = sc.components["plant"]
    plant.variables["seed"] = copy.copy(plant.variables["seed"])
    plant.variables["seed"].type = "Enumeration"
    with pytest.raises(SspExportError, match=r"plant\.seed is an Enumeration variable with a value"):
        export_ssp(sc, tmp_path / "x.ssp")
    assert not (tmp_path / "x.ssp").exists()


@pytest.mark.parametrize(
    "name, step, tol_master, tol_jacobi",
    [
        ("station-smc-s2", 0.001, 1e-4, 1e-5),
        ("linear-station", 0.005, 0.01, 1e-3),
    ],
)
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
    assert theirs[2] > 0.99  # and it really balanced there too


# --- libcosim ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def libcosim(isolated_venv):  # noqa: F811  (the imported fixture)
    """``libcosim(package, sc, tmp_path, rows, step=None)``: the plant signals (rows x PLANT) after
    every ``sc.record_steps`` steps (every step if ``step`` forces a step size, in s) of the package
    run in libcosim, in a venv with libcosimpy and what the pythonfmu FMUs import (numpy, scipy)."""
    py = isolated_venv("libcosimpy", "numpy", "scipy")

    def simulate(package, sc, tmp_path, rows, step=None):
        md = read_model_description(str(sc.components["plant"].fmu))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        job, out = tmp_path / f"{package.stem}-job.json", tmp_path / f"{package.stem}-rows.json"
        job.write_text(
            json.dumps(
                {
                    "step": round(step * 1e9) if step else None,
                    "rows": rows,
                    "every": 1 if step else sc.record_steps,
                    "vrs": [vr[n] for n in PLANT],
                }
            )
        )
        r = subprocess.run(
            [str(py), "-c", LIBCOSIM_RUN, str(package), str(job), str(out)],
            capture_output=True,
            text=True,
            timeout=600,
            cwd=tmp_path,
        )
        assert r.returncode == 0, r.stderr[-3000:]
        return np.array(json.loads(out.read_text()))

    return simulate


def libcosim_start(sc):
    """A copy of ``sc`` whose connected inputs start at their sources' outputs after initialisation.

    libcosim propagates the outputs into the inputs during initialisation, so that a pass-through
    component (the PerfectObserver) starts with its source's values; our master starts every
    connected input at its FMU's start value and sets it at the first step.
    """
    outputs = {}
    for name, comp in sc.components.items():
        inst = FmuInstance(comp.fmu, name)
        try:
            inst.initialize(sc.start, {**comp.parameters, **comp.inputs}, sc.stop)
            wanted = sorted({sv for s, sv, _, _ in sc.connections if s == name})
            outputs.update({(name, v): x for v, x in zip(wanted, inst.get(wanted), strict=False)})
        finally:
            inst.free()
    out = copy.deepcopy(sc)
    for s, sv, d, dv in sc.connections:
        out.components[d].inputs[dv] = outputs[(s, sv)]
    return out


def ours_in_jacobi(sc, step=None, periods=None):
    """The plant signals (rows x PLANT, one row per record step) of our master in Jacobi mode from
    libcosim's initial inputs; ``step`` runs every component at that step, ``periods`` sets
    components' periods (in steps)."""
    j = libcosim_start(sc)
    j.algorithm, j.record, j.stop_when = "jacobi", [("plant", n) for n in PLANT], None
    if step:
        j.step, j.record_steps = step, 1
        for c in j.components.values():
            c.period_steps = 1
    for name, m in (periods or {}).items():
        j.components[name].period_steps = m
    r = run(j)
    assert r.status == "ok", r.message
    return np.array([r.data[f"plant.{n}"] for n in PLANT]).T


def max_differences(ours, theirs):
    """``{signal: max |ours - theirs|}``; our row k+1 is at libcosim's row k (after its steps)."""
    d = np.abs(ours[1:] - theirs[: len(ours) - 1])
    return {s: float(d[:, cols].max()) for s, cols in SIGNALS.items()}


QUIET = {"gyro_noise": 0.0, "acc_noise": 0.0, "mag_noise": 0.0}


@pytest.mark.parametrize(
    "name, step, quiet, periods, bound",
    [
        # one rate: libcosim's fixed-step algorithm is our Jacobi step for step (measured p 7.8e-16 m,
        # b3 1.4e-15, R_b 6.8e-15)
        ("station-smc-s2", None, False, None, {"p": 1e-13, "b3": 1e-13, "R_b": 1e-13}),
        # the package forced to the filter's and LQR's 5 ms for all: p 2.0e-14 m, b3 4.6e-16, R_b 4.9e-16
        ("linear-station", 0.005, False, None, {"p": 1e-12, "b3": 1e-12, "R_b": 1e-12}),
        # multirate as exported: libcosim applies the osp:StepSizeHint periods (decimation) but passes
        # the LQR's torque to the 1 kHz plant only every 5 ms, when our master passes it at the next
        # 1 ms step: p 3.0e-4 m, b3 5.0e-4, R_b 5.0e-4
        ("linear-station", None, False, None, {"p": 5e-4, "b3": 8e-4, "R_b": 8e-4}),
        # ... which is all of the difference: with the torque held by giving our plant the 5 ms period
        # (the sensor noise off, since the plant draws it at each of its steps) p 2.6e-14 m, b3 6.5e-16
        ("linear-station", None, True, {"plant": 5}, {"p": 1e-12, "b3": 1e-12, "R_b": 1e-12}),
    ],
)
def test_exported_scenario_matches_the_master_in_libcosim(
    tmp_path, fmu_dir, libcosim, name, step, quiet, periods, bound
):
    """libcosim reads each component's parameter binding and the package's step and periods; it
    runs the exported package to the stop time as our master does in Jacobi mode."""
    sc = load_scenario(SCENARIO_DIR / f"{name}.toml", fmu_dir)
    if quiet:
        sc.components["plant"].parameters.update(QUIET)
    path = export_ssp(sc, tmp_path / f"{name}.ssp")
    record = step or sc.record_steps * sc.step
    theirs = libcosim(path, sc, tmp_path, round((sc.stop - sc.start) / record), step)
    ours = ours_in_jacobi(sc, step, periods)
    got = max_differences(ours, theirs)
    assert all(got[s] < bound[s] for s in SIGNALS), got
    assert theirs[0, 4] < 0.999 and np.abs(theirs[:, :2]).max() > 0.05  # the tilted start and the motion are there


def test_libcosim_runs_upright_without_the_bindings(tmp_path, fmu_dir, libcosim):
    """The check above fails if the parameter bindings are lost (what happened with a system-level
    binding, which libcosim ignores): without them the plant starts upright at rest and stays so."""
    sc = load_scenario(SCENARIO_DIR / "station-smc-s2.toml", fmu_dir)
    path = export_ssp(sc, tmp_path / "station-smc-s2.ssp")
    bare = tmp_path / "bare.ssp"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(bare, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            dst.writestr(item, _without_bindings(data) if item.filename == "SystemStructure.ssd" else data)
    theirs = libcosim(bare, sc, tmp_path, 40)  # 0.2 s
    assert np.all(theirs[:, SIGNALS["p"]] == 0.0) and np.all(theirs[:, 4] == 1.0)
    got = max_differences(ours_in_jacobi(sc)[:41], theirs)
    assert got["b3"] > 0.3 and got["R_b"] > 0.3  # far beyond the bound of 1e-13


def _without_bindings(ssd):
    for prefix, uri in NS.items():
        ElementTree.register_namespace(prefix, uri)
    root = ElementTree.fromstring(ssd)
    for c in root.iter(f"{{{NS['ssd']}}}Component"):
        for b in c.findall("ssd:ParameterBindings", NS):
            c.remove(b)
    return ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True)
