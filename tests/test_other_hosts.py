"""The plant FMU outside the project: every FMU validates, and a C host (not a Python process) runs it."""
import math
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.validation import validate_fmu

from plant import BallbotPlant, InitialState

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "run_plant.c"


def test_every_fmu_validates_with_model_structure(fmu_dir):
    fmus = sorted(fmu_dir.glob("*.fmu"))
    assert len(fmus) >= 9
    for path in fmus:
        assert validate_fmu(str(path)) == [], path.name
        md = read_model_description(str(path))
        outputs = {v.name for v in md.modelVariables if v.causality == "output"}
        assert {u.variable.name for u in md.outputs} == outputs
        assert all(u.dependencies == [] for u in md.outputs), path.name
        expected = outputs | {v.name for v in md.modelVariables if v.causality == "calculatedParameter"}
        assert {u.variable.name for u in md.initialUnknowns} == expected, path.name


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
def test_a_c_host_runs_the_plant_fmu(fmu_dir, tmp_path):
    """docs/examples/run_plant.c loads the FMU with dlopen; Python comes in by LD_PRELOAD."""
    exe = tmp_path / "run_plant"
    subprocess.run(["cc", "-O1", "-o", str(exe), str(EXAMPLE), "-ldl"], check=True)
    fmu = fmu_dir / "BallbotPlant.fmu"
    unzipped = Path(extract(str(fmu), unzipdir=str(tmp_path / "plant")))
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    env = dict(os.environ, LD_PRELOAD=str(libpython), PYTHONHOME=sys.base_prefix,
               PYTHONPATH=sysconfig.get_paths()["purelib"] + os.pathsep + sysconfig.get_paths()["platlib"])
    out = subprocess.run([str(exe), str(unzipped), md.guid, str(vr["theta0[1]"]), str(vr["b3[3]"]), "0.3", "0.2"],
                         env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    b3z = float(out.stdout.split()[-1])
    lib = BallbotPlant(initial=InitialState(theta0=(0.3, 0.0, 0.0)), warn=lambda m: None)
    for _ in range(200):
        lib.advance(1e-3)
    assert b3z == lib.output("b3[3]")                          # the same numbers, bit for bit
    assert b3z < math.cos(0.3)                                 # and the body did fall further
