"""Every FMU of the project validates, with its model structure (the native plant in other hosts:
test_native_plant.py)."""

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

pytestmark = pytest.mark.slow  # the full tier only: see README (fast tier: pytest -m "not slow")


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
